"""The shipped predictors: the paper's architecture, and better than persistence on new data."""

import functools

import numpy as np
import pytest

from greenhouse_ros.learning.checkpoints import load_checkpoint
from greenhouse_ros.learning.default_models import (default_checkpoint, DEFAULTS, load_default,
                                                    MODELS)
from greenhouse_ros.learning.networks import Architecture, parameter_count, RecurrentPredictor
from greenhouse_ros.learning.train import windows


@functools.cache
def shipped_response_gates(name: str, arch: str) -> tuple:
    """The response gates of shipped checkpoint `name` (about 10 s each), once per session:
    three tests read the GRU default's."""
    from greenhouse_ros.learning.acceptance import response_gates
    return tuple(response_gates(load_checkpoint(MODELS / name), arch))


@pytest.fixture(scope='module')
def unseen_episode():
    # Two days of the MPC on the synthetic weather: neither the data nor the weather source
    # the shipped models were trained on.
    from greenhouse_ros.learning.acceptance import unseen_episode
    return unseen_episode()


@pytest.mark.parametrize('arch', ['gru', 'lstm'])
def test_shipped_model_is_the_papers_network_and_small(arch):
    predictor = load_default(arch)
    paper = RecurrentPredictor(Architecture(arch=arch, window=predictor.architecture.window))
    assert parameter_count(predictor.model) == parameter_count(paper)
    assert default_checkpoint(arch).with_suffix('.pt').stat().st_size < 100_000


@pytest.mark.parametrize('arch', ['gru', 'lstm'])
def test_shipped_model_beats_persistence_one_step_ahead_on_records_it_never_saw(arch):
    """On the unseen record the scaled error of all outputs below persistence's / 1.5 and the
    climate the controller keeps (temperature, RH) below persistence's; under an outdoor CO2
    that varies as measured, every output, dry weight included (the economic objective),
    below persistence's and the climate by a wide margin (`learning.acceptance`)."""
    from greenhouse_ros.learning.acceptance import (all_passed, gates_markdown,
                                                    measured_co2_episode, one_step_gates)
    assert np.ptp(measured_co2_episode().d[:, 1]) > 5e-5   # the outdoor CO2 does vary
    gates = one_step_gates(load_default(arch))
    assert [g.limit for g in gates] == pytest.approx([1 / 1.5, float('inf'), 1, 1, 1, 0.4,
                                                      0.4, 0.4])
    assert all_passed(gates), gates_markdown({arch: gates})


@pytest.mark.parametrize('arch', ['gru', 'lstm'])
def test_shipped_model_answers_the_inputs_as_the_plant_does_where_measured(arch):
    """What the input-response benchmark holds the shipped models to (README, "Shipped
    models"; `acceptance.response_gates`): the climate's answer to heating, ventilation and
    CO2 dosing right in sign at every benchmark state, dry weight's answer to heating at night
    within 30 % of van Henten's, and the signs of at least 80 % of all checks. Dry weight's
    answer to CO2 by day is not held here: it is not right yet (README)."""
    from greenhouse_ros.learning.acceptance import all_passed, gates_markdown
    gates = list(shipped_response_gates(DEFAULTS[arch], arch))
    assert len(gates) == 2 * 3 + 2 + 1 + 1
    assert all_passed(gates), gates_markdown({arch: gates})


ROLLOUT_ONLY = MODELS / 'gru_rollout'
"""The GRU default before the derivative training (roll-outs alone), shipped for comparison."""


def _dry_weight_derivative(path, episode):
    from greenhouse_ros.learning.rollout_training import jacobian_fidelity
    fidelity = jacobian_fidelity(load_checkpoint(path), [episode], windows([episode], 24)[::5])
    return {key: fidelity[key][0][:3] for key in ('last_row_error', 'older_rows_effect')}


def test_the_derivative_trained_grus_have_the_plants_derivative_where_roll_outs_alone_not(
        unseen_episode):
    """Dry weight's one-step derivative by each input on this young winter crop (a small true
    derivative): the roll-out-only GRU errs by 5-80 times its size, most of it an effect of
    the window's older rows that the plant does not have. `gru_jacobian` (the derivative
    without the young crop's weight) errs by less than half of that on every input, last row
    and older rows; the default, which keeps the young crop one step ahead, by less than half
    through the older rows and less on the last row. Both answer CO2 by day far better."""
    from greenhouse_ros.learning.acceptance import gates_markdown
    old = _dry_weight_derivative(ROLLOUT_ONLY, unseen_episode)
    jacobian = _dry_weight_derivative(MODELS / 'gru_jacobian', unseen_episode)
    default = _dry_weight_derivative(default_checkpoint('gru'), unseen_episode)
    for c in range(3):
        for key in ('last_row_error', 'older_rows_effect'):
            assert jacobian[key][c] < 0.5 * old[key][c], (key, c, jacobian, old)
        assert default['older_rows_effect'][c] < 0.5 * old['older_rows_effect'][c], (
            c, default, old)
        assert default['last_row_error'][c] < old['last_row_error'][c], (c, default, old)
    for name in ('gru_jacobian', DEFAULTS['gru']):
        predictor = load_checkpoint(MODELS / name)
        assert parameter_count(predictor.model) == parameter_count(
            load_checkpoint(ROLLOUT_ONLY).model)
        gates = {g.what: g for g in shipped_response_gates(name, 'gru')}
        assert all(g.passed for g in gates.values()), gates_markdown({name: list(gates.values())})
        # The roll-out-only GRU: 1.46.
        assert gates['dw_co2_day_3h (reported)'].value < 0.6, (name, gates)


def test_the_default_lstm_has_the_plants_derivative_where_the_roll_out_lstm_has_not(
        unseen_episode):
    """The same on the LSTM: `lstm_rollout` errs by 8-123 times the size of dry weight's
    derivative by the inputs on this young crop; the default, trained on the plant's
    derivative with the young crop weighted, by less than half of that through the older rows
    and less on the last row."""
    old = _dry_weight_derivative(MODELS / 'lstm_rollout', unseen_episode)
    default = _dry_weight_derivative(default_checkpoint('lstm'), unseen_episode)
    for c in range(3):
        assert default['older_rows_effect'][c] < 0.5 * old['older_rows_effect'][c], (
            c, default, old)
        assert default['last_row_error'][c] < old['last_row_error'][c], (c, default, old)


def test_the_dry_weight_sum_gru_answers_co2_by_day_where_the_default_does_not():
    """`gru_dw_sum` (the default's recipe with the dry-weight-sum term six times heavier;
    models/MODEL_CARD.md): dry weight's answer to CO2 by day within 30 % of van Henten's,
    where the default errs by more; the climate's signs as right as the default's. Its price
    (why it is not the default): dry weight's answer to heating at night, within 30 % for the
    default, is 33-38 % off; held here within 50 %."""
    from greenhouse_ros.learning.acceptance import gates_markdown
    gates = {name: {g.what: g for g in shipped_response_gates(name, 'gru')}
             for name in ('gru_dw_sum', DEFAULTS['gru'])}
    table = gates_markdown({name: list(g.values()) for name, g in gates.items()})
    dw_sum, default = gates['gru_dw_sum'], gates[DEFAULTS['gru']]
    assert dw_sum['dw_co2_day_3h (reported)'].value < 0.3 < default[
        'dw_co2_day_3h (reported)'].value, table
    assert all(g.passed for what, g in dw_sum.items() if 'sign' in what), table
    for key in ('dw_heat_night_3h', 'dw_heat_night_6h'):
        assert default[key].passed and dw_sum[key].value < 0.5, table
