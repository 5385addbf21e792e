"""Seed averaging (learning/averaging.py): the mean of the weights, and what it refuses."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from greenhouse_ros.errors import ConfigError
from greenhouse_ros.learning.averaging import average_weights, largest_weight_spread
from greenhouse_ros.learning.checkpoints import BACK_OFF, Predictor
from greenhouse_ros.learning.networks import Architecture, RecurrentPredictor
from greenhouse_ros.learning.scaling import MinMaxScaler

START = {'checkpoint': 'models/start', 'data': ['data/d']}


def member(seed, *, window=4, init=START, back_off=None, target_high=2.0, fold=9):
    torch.manual_seed(seed)
    info = {'fold': fold, 'rollout': {'config': {'seed': seed}}, 'test': {'rmse': seed}}
    if init is not None:
        info['init'] = init
    if back_off is not None:
        info[BACK_OFF] = back_off
    return Predictor(model=RecurrentPredictor(Architecture(arch='gru', window=window)),
                     feature_scaler=MinMaxScaler(np.zeros(11), np.ones(11)),
                     target_scaler=MinMaxScaler(np.zeros(4), np.full(4, target_high)),
                     info=info)


def test_every_weight_is_the_members_mean_and_the_records_are_kept():
    back_off = {'temp_c': [0.12, 0.5], 'output_correction': 0.25}
    members = [(f'm{s}', member(s, back_off=back_off)) for s in (1, 2, 3)]
    average = average_weights(members)
    states = [m.model.state_dict() for _, m in members]
    for key, value in average.model.state_dict().items():
        by_hand = (states[0][key].double() + states[1][key].double()
                   + states[2][key].double()) / 3
        assert value.dtype == states[0][key].dtype
        torch.testing.assert_close(value.double(), by_hand, rtol=0, atol=1e-7)
    assert average.info['init'] == START and average.info[BACK_OFF] == back_off
    assert [(r['checkpoint'], r['rollout']['config']['seed'], r['test'])
            for r in average.info['average_of']] == [
        ('m1', 1, {'rmse': 1}), ('m2', 2, {'rmse': 2}), ('m3', 3, {'rmse': 3})]
    # The members are left as they were; a network averaged with itself predicts as before.
    torch.testing.assert_close(members[0][1].model.state_dict(), states[0])
    same = average_weights([('a', members[0][1]), ('b', members[0][1])])
    x = np.random.default_rng(0).uniform(0, 1, (5, 4, 11))
    np.testing.assert_allclose(same.predict(x), members[0][1].predict(x), rtol=1e-6)
    assert largest_weight_spread([m for _, m in members]) > 0
    assert largest_weight_spread([members[0][1]] * 2) == 0


@pytest.mark.parametrize('other, field', [
    (member(2, init={'checkpoint': 'models/other', 'data': ['data/d']}), 'init='),
    (member(2, window=6), 'architecture='),
    (member(2, back_off={'temp_c': [0.3, 0.5]}), f'{BACK_OFF}='),
    (member(2, target_high=3.0), 'target_scaler.high='),
    (member(2, fold=0), 'fold='),
])
def test_members_that_differ_are_refused_naming_the_member_and_the_field(other, field):
    with pytest.raises(ConfigError) as error:
        average_weights([('first', member(1)), ('second', other)])
    assert str(error.value).startswith(f'second: {field}') and "first's" in str(error.value)


def test_fewer_than_two_members_or_a_network_trained_from_scratch_are_refused():
    with pytest.raises(ConfigError, match='at least two'):
        average_weights([('only', member(1))])
    with pytest.raises(ConfigError, match='scratch: no --init'):
        average_weights([('scratch', member(1, init=None)), ('b', member(2, init=None))])
    features = member(2)
    features = replace(features, features=features.features[::-1])
    with pytest.raises(ConfigError, match='second: features='):
        average_weights([('first', member(1)), ('second', features)])
