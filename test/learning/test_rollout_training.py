"""Roll-out training: the MPC's own roll-out in torch, the loss over it, step-response data."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from greenhouse_ros.errors import ConfigError
from greenhouse_ros.learning.checkpoints import Predictor
from greenhouse_ros.learning.dataset import (Episode, plan_scenarios, run_episode,
                                             step_responses, StepResponseConfig, StepResponses)
from greenhouse_ros.learning.networks import Architecture, RecurrentPredictor
from greenhouse_ros.learning.rollout_training import (correction_bias, loss_scales,
                                                      one_step_errors, pair_losses, pair_split,
                                                      PairIndex, PairTensors, rollout,
                                                      RolloutConfig, train_rollout)
from greenhouse_ros.learning.scaling import MinMaxScaler
from greenhouse_ros.plant.plant import ACTUATOR_MAX


@pytest.fixture(scope='module')
def episode():
    """Two days of the MPC's closed loop on synthetic weather (a real plant record)."""
    scenario = replace(plan_scenarios(['synthetic'], days=40, seed=3)[1], days=2.0, horizon=6)
    return run_episode(scenario)


def tiny_predictor(episode, window=3, seed=0):
    torch.manual_seed(seed)
    architecture = Architecture(arch='gru', window=window, hidden=3, layers=1, head=4,
                                residual=True, change_scale=(0.01, 0.05, 0.02, 0.03))
    model = RecurrentPredictor(architecture).eval()
    scaler = MinMaxScaler.fit(episode.features())
    return Predictor(model, scaler, MinMaxScaler(scaler.low[3:7], scaler.high[3:7]))


def test_step_responses_replay_the_episode_and_step_one_input_within_the_range(episode):
    config = StepResponseConfig(count=40, horizon=8, first_row=4)
    branches = step_responses(episode, config, seed=5)
    assert 35 <= len(branches) <= 40 and branches.horizon == 8
    for b in range(len(branches)):
        t0, which = int(branches.start[b]), int(branches.input[b])
        recorded = episode.u[t0:t0 + 8]
        changed = np.flatnonzero(np.any(branches.u[b] != recorded, axis=0))
        assert changed.tolist() == [which]   # one input, the one named
        assert np.all(branches.u[b] >= 0) and np.all(branches.u[b] <= ACTUATOR_MAX)
        np.testing.assert_array_equal(branches.y[b, 0], episode.y[t0])
    # The same draw with the input left alone is the episode itself: the state a row's
    # outputs determine reproduces the recorded rows.
    same = step_responses(episode, replace(config, size=(1e-12, 1e-12)), seed=5)
    for b in range(len(same)):
        t0 = int(same.start[b])
        np.testing.assert_allclose(same.y[b], episode.y[t0:t0 + 9], rtol=1e-9, atol=1e-9)


def test_night_branches_start_at_night_and_leave_the_others_as_they_were(episode):
    from greenhouse_ros.weather import NIGHT_RADIATION
    config = StepResponseConfig(count=30, horizon=8, first_row=4)
    plain = step_responses(episode, config, seed=7)
    both = step_responses(episode, replace(config, night_count=50), seed=7)
    # The first branches are the ones drawn without night_count, bit for bit.
    for field in ('start', 'u', 'y', 'input'):
        np.testing.assert_array_equal(getattr(both, field)[:len(plain)], getattr(plain, field))
    night = both.start[len(plain):]
    assert 45 <= len(night) <= 50   # a few dropped where the plant clamped a state
    assert np.all(episode.d[night, 0] < NIGHT_RADIATION)
    assert set(both.input[len(plain):].tolist()) == {0, 1, 2}
    # Half the episode's rows are nights, so the plain draw is no night-only sample.
    assert np.any(episode.d[plain.start, 0] >= NIGHT_RADIATION)
    with pytest.raises(ConfigError, match='night_count=-1'):
        StepResponseConfig(night_count=-1)
    daylight = Episode(d=np.full((60, 4), 300.0), u=episode.u[:60], y=episode.y[:60])
    with pytest.raises(ConfigError, match='night_count=5: the episode has no night row'):
        step_responses(daylight, replace(config, night_count=5), seed=0)


def test_torch_rollout_is_the_mpcs_rollout_computed_by_hand(episode):
    predictor = tiny_predictor(episode)
    features = episode.features()
    t0, horizon, window = 10, 5, 3
    scale = predictor.feature_scaler
    start = torch.as_tensor(scale.transform(features[t0 - window + 1:t0 + 1])[None],
                            dtype=torch.float32)
    rows = torch.as_tensor(scale.transform(features[t0 + 1:t0 + horizon + 1])[None],
                           dtype=torch.float32)
    with torch.no_grad():
        got = predictor.target_scaler.inverse(
            rollout(predictor.model, start, rows, horizon)[0].double().numpy())
    # By hand: window of stage j = recorded columns up to t0, then rows t0+1..t0+j with the
    # recorded u and d and the predicted y.
    columns = features[t0 - window + 1:t0 + 1].copy()
    expected = []
    for j in range(horizon):
        y_next = predictor.predict(columns[None])[0]
        expected.append(y_next)
        column = features[t0 + j + 1].copy()
        column[3:7] = y_next
        columns = np.vstack([columns[1:], column])
    np.testing.assert_allclose(got, np.array(expected), rtol=1e-5, atol=1e-5)


def test_the_loss_is_the_three_terms_computed_by_hand(episode):
    """With a weight per output and per stepped input."""
    predictor = tiny_predictor(episode, seed=1)
    branches = step_responses(episode, StepResponseConfig(count=12, horizon=4, first_row=3),
                              seed=2)
    index = PairIndex(np.array([(0, b) for b in range(len(branches))]))
    data = PairTensors(predictor, [episode], [branches], index, 4)
    config = RolloutConfig(horizons=(4,), response_weight=0.7, dw_sum_weight=0.4,
                           output_weights=(2.0, 1.0, 0.5, 1.0), input_weights=(1.5, 0.5, 2.0),
                           level_tolerance=(0.1, 10.0, 0.3, 1.0))
    assert len(set(branches.input.tolist())) == 3   # every input's weight is used
    scales = loss_scales(data, 4, predictor, config)
    with torch.no_grad():
        got = float(pair_losses(predictor.model, data, torch.arange(len(data)), 4, scales,
                                config, torch.device('cpu')))
    # By hand, in the target scaler's units, with the predictor's own numpy roll-out.
    features = episode.features()
    to_scaled = predictor.target_scaler.transform
    total, sums = [], []
    for b in range(len(branches)):
        t0 = int(branches.start[b])
        trajectories = {}
        for name, u in (('base', episode.u[t0:t0 + 4]), ('branch', branches.u[b])):
            columns = features[t0 - 2:t0 + 1].copy()
            columns[-1, :3] = u[0]
            predicted = []
            for j in range(4):
                y_next = predictor.predict(columns[None])[0]
                predicted.append(y_next)
                column = features[t0 + j + 1].copy()
                column[3:7] = y_next
                if j + 1 < 4:
                    column[:3] = u[j + 1]
                columns = np.vstack([columns[1:], column])
            trajectories[name] = to_scaled(np.array(predicted))
        truth_base = to_scaled(episode.y[t0 + 1:t0 + 5])
        truth_branch = to_scaled(branches.y[b, 1:])
        span = predictor.target_scaler.high - predictor.target_scaler.low
        tolerance = np.array([0.1, 10.0, 0.3, 1.0]) / span
        level = (((trajectories['base'] - truth_base) / tolerance) ** 2
                 + ((trajectories['branch'] - truth_branch) / tolerance) ** 2) / 2
        response = (((trajectories['branch'] - trajectories['base'])
                     - (truth_branch - truth_base)) / scales.response[branches.input[b]]) ** 2
        by_input = (1.5, 0.5, 2.0)[branches.input[b]]
        total.append((level + 0.7 * by_input * response) * np.array([2.0, 1.0, 0.5, 1.0]))
        dw_error = ((trajectories['branch'] - trajectories['base'])
                    - (truth_branch - truth_base))[:, 0].sum()
        sums.append(by_input * (dw_error / scales.dw_sum[branches.input[b], -1]) ** 2)
    expected = float(np.mean(total)) + 0.4 * 2.0 * float(np.mean(sums))
    assert got == pytest.approx(expected, rel=1e-4)


def test_the_corrected_rollout_loss_is_the_mpcs_filtered_correction_computed_by_hand(episode):
    """RolloutConfig.correction_gain: the one-step errors of the windows before the pair's
    start filtered from zero as EconomicMPC._correct does, added to every stage of the base's
    and the branch's roll-out alike; the anchor adds those plain errors themselves."""
    predictor = tiny_predictor(episode, seed=3)
    history, gain, horizon = 5, 0.3, 4
    branches = step_responses(episode, StepResponseConfig(count=12, horizon=horizon,
                                                          first_row=2 + history), seed=2)
    index = PairIndex(np.array([(0, b) for b in range(len(branches))]))
    data = PairTensors(predictor, [episode], [branches], index, horizon, history=history)
    config = RolloutConfig(horizons=(horizon,), response_weight=0.0, correction_gain=gain,
                           correction_history=history, level_tolerance=(0.1, 10.0, 0.3, 1.0))
    assert config.history == history and replace(config, correction_gain=0.0).history == 0
    scales = loss_scales(data, horizon, predictor, config)
    with torch.no_grad():
        got = float(pair_losses(predictor.model, data, torch.arange(len(data)), horizon,
                                scales, config, torch.device('cpu')))
        plain = float(pair_losses(predictor.model, data, torch.arange(len(data)), horizon,
                                  scales, replace(config, correction_gain=0.0),
                                  torch.device('cpu')))
    features = episode.features()
    span = predictor.target_scaler.high - predictor.target_scaler.low
    tolerance = np.array([0.1, 10.0, 0.3, 1.0]) / span
    total, anchor = [], []
    for b in range(len(branches)):
        t0 = int(branches.start[b])
        bias = np.zeros(4)   # physical units, as the controller filters it
        for t in range(t0 - history + 1, t0 + 1):   # the measurements y(t), oldest first
            predicted = predictor.predict(features[t - 3:t][None])[0]
            bias = (1 - gain) * bias + gain * (episode.y[t] - predicted)
            anchor.append(((episode.y[t] - predicted) / span / tolerance) ** 2)
        with torch.no_grad():
            filtered = correction_bias(one_step_errors(predictor.model, data.past[b:b + 1], 3),
                                       gain)[0]
        np.testing.assert_allclose(filtered.double().numpy(), bias / span, rtol=1e-4,
                                   atol=1e-6)
        level = 0.0
        for u, truth in ((episode.u[t0:t0 + horizon], episode.y[t0 + 1:t0 + horizon + 1]),
                         (branches.u[b], branches.y[b, 1:])):
            columns = features[t0 - 2:t0 + 1].copy()
            columns[-1, :3] = u[0]
            predicted = []
            for j in range(horizon):
                y_next = predictor.predict(columns[None])[0] + bias
                predicted.append(y_next)
                column = features[t0 + j + 1].copy()
                column[3:7] = y_next
                if j + 1 < horizon:
                    column[:3] = u[j + 1]
                columns = np.vstack([columns[1:], column])
            level = level + ((np.array(predicted) - truth) / span / tolerance) ** 2 / 2
        total.append(level)
    assert got == pytest.approx(float(np.mean(total)), rel=1e-4)
    assert abs(got - plain) > 1e-3 * plain   # the correction changed the loss
    with torch.no_grad():
        anchored = float(pair_losses(predictor.model, data, torch.arange(len(data)), horizon,
                                     scales, replace(config, correction_anchor_weight=0.6),
                                     torch.device('cpu')))
    assert anchored - got == pytest.approx(0.6 * float(np.mean(anchor)), rel=1e-3)
    with pytest.raises(ValueError, match='history=5'):
        pair_losses(predictor.model, PairTensors(predictor, [episode], [branches], index,
                                                 horizon), torch.arange(2), horizon, scales,
                    config, torch.device('cpu'))
    with pytest.raises(ConfigError, match='pairs'):   # too little history before a start
        PairTensors(predictor, [episode], [branches], index, horizon,
                    history=int(branches.start.min()))


def test_the_young_crop_weight_multiplies_the_terms_of_young_pairs_alone(episode):
    predictor = tiny_predictor(episode, seed=1)
    branches = step_responses(episode, StepResponseConfig(count=12, horizon=4, first_row=3),
                              seed=2)
    index = PairIndex(np.array([(0, b) for b in range(len(branches))]))
    data = PairTensors(predictor, [episode], [branches], index, 4, jacobians=True)
    np.testing.assert_allclose(data.dry_weight.numpy(), episode.y[branches.start, 0],
                               rtol=1e-6)
    below = float(np.median(data.dry_weight.numpy()))
    plain = RolloutConfig(horizons=(4,), response_weight=0.7, dw_sum_weight=0.4,
                          jacobian_weight=100.0)
    weighted = replace(plain, young_crop_weight=5.0, young_crop_below=below)
    scales = loss_scales(data, 4, predictor, plain)

    def loss(config, pairs, scales=scales):
        with torch.no_grad():
            return float(pair_losses(predictor.model, data, torch.as_tensor(pairs), 4, scales,
                                     config, torch.device('cpu')))
    young = data.dry_weight.numpy() < below
    assert 0 < young.sum() < len(data)
    for b in range(len(data)):
        jacobian = loss(replace(plain, response_weight=0.0, dw_sum_weight=0.0), [b],
                        replace(scales, level=scales.level * 1e9))   # the Jacobian term alone
        assert jacobian > 0.01 * loss(plain, [b])   # large enough to tell
        factor = 5.0 if young[b] else 1.0
        assert loss(weighted, [b]) == pytest.approx(
            factor * (loss(plain, [b]) - jacobian) + jacobian, rel=1e-5)
    every = list(range(len(data)))
    assert loss(weighted, every) == pytest.approx(
        np.mean([loss(weighted, [b]) for b in every]), rel=1e-5)
    with pytest.raises(ConfigError, match='young_crop_weight=0'):
        RolloutConfig(young_crop_weight=0)


def test_training_pairs_never_touch_the_held_out_fold(episode):
    episodes = [episode, episode, episode]
    branches = step_responses(episode, StepResponseConfig(count=60, horizon=6, first_row=5),
                              seed=4)
    steps: list[StepResponses | None] = [branches, None, branches]
    lengths = [len(e.y) for e in episodes]
    offsets = np.cumsum([0] + lengths)
    for fold in (0, 5, 9):
        train, test = pair_split(episodes, steps, 4, 6, fold)
        first, last = fold * offsets[-1] // 10, (fold + 1) * offsets[-1] // 10
        for e, b in train.rows:
            assert e != 1
            t0 = offsets[e] + branches.start[b]
            assert t0 + 6 < first or t0 - 3 >= last
        for e, b in test.rows:
            t0 = offsets[e] + branches.start[b]
            assert first <= t0 - 3 and t0 + 6 < last
        assert len(train.rows) + len(test.rows) <= 2 * len(branches)
        # With history rows before each window (the roll-out's correction): inside the
        # episode and, for a training pair, clear of the test block as well; the earliest
        # start has one row too few.
        history = int(branches.start.min()) - 2
        train, test = pair_split(episodes, steps, 4, 6, fold, history=history)
        for e, b in train.rows:
            assert branches.start[b] - 3 - history >= 0
            t0 = offsets[e] + branches.start[b]
            assert t0 + 6 < first or t0 - 3 - history >= last
        for e, b in test.rows:
            t0 = offsets[e] + branches.start[b]
            assert first <= t0 - 3 - history and t0 + 6 < last
        earliest = int(np.argmin(branches.start))
        assert [e for e, b in train.rows if b == earliest] == []
    with pytest.raises(ConfigError, match='steps'):
        pair_split(episodes, steps[:2], 4, 6, 0)


def test_rollout_training_lowers_the_loss_and_keeps_the_scalers(episode):
    predictor = tiny_predictor(episode, seed=2)
    before = {k: v.clone() for k, v in predictor.model.state_dict().items()}
    branches = step_responses(episode, StepResponseConfig(count=80, horizon=6, first_row=3),
                              seed=6)
    index = PairIndex(np.array([(0, b) for b in range(len(branches))]))
    config = RolloutConfig(horizons=(2, 6, 6, 6, 6, 6, 6, 6), batch=8, lr=3e-2,
                           pairs_per_epoch=60,
                           validation_fraction=0.25)
    trained, history = train_rollout(predictor, [episode], [branches], index, config)
    assert history.horizon == [2, 6, 6, 6, 6, 6, 6, 6]
    assert history.best_epoch >= 1   # only full-horizon epochs compete
    data = PairTensors(predictor, [episode], [branches], index, 6)
    scales = loss_scales(data, 6, predictor, config)
    with torch.no_grad():
        losses = [float(pair_losses(p.model, data, torch.arange(len(data)), 6, scales, config,
                                    torch.device('cpu'))) for p in (predictor, trained)]
    assert losses[1] < 0.85 * losses[0]
    assert history.validation_loss[-1] < history.validation_loss[1]
    assert trained.feature_scaler is predictor.feature_scaler
    assert trained.architecture == predictor.architecture
    # A new model: the one it started from is left as it was.
    assert all(torch.equal(v, before[k]) for k, v in predictor.model.state_dict().items())
    assert trained.model is not predictor.model


def test_rollout_config_names_the_bad_field():
    with pytest.raises(ConfigError, match='horizons'):
        RolloutConfig(horizons=(4, 0))
    with pytest.raises(ConfigError, match='response_weight'):
        RolloutConfig(response_weight=-1.0)
    with pytest.raises(ConfigError, match=r'input_weights=\(1.0, 0.0, 1.0\)'):
        RolloutConfig(input_weights=(1.0, 0.0, 1.0))
    with pytest.raises(ConfigError, match='correction_gain=1.5'):
        RolloutConfig(correction_gain=1.5)
    with pytest.raises(ConfigError, match='correction_history=0'):
        RolloutConfig(correction_history=0)
    with pytest.raises(ConfigError,
                       match='correction_anchor_weight=1.0: 0 without correction_gain'):
        RolloutConfig(correction_anchor_weight=1.0)
    with pytest.raises(ConfigError, match='size'):
        StepResponseConfig(size=(0.5, 0.1))


def test_short_episodes_are_refused_for_step_responses():
    tiny = Episode(d=np.ones((10, 4)), u=np.zeros((10, 3)), y=np.ones((10, 4)))
    with pytest.raises(ConfigError, match='too short'):
        step_responses(tiny, StepResponseConfig(horizon=24), seed=0)
