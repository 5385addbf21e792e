"""The plant's one-step Jacobians as labels, and the training term built on them."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from greenhouse_ros.learning.checkpoints import Predictor
from greenhouse_ros.learning.dataset import (plan_scenarios, run_episode, step_responses,
                                             StepResponseConfig)
from greenhouse_ros.learning.jacobians import one_step_jacobians, scaled_jacobians
from greenhouse_ros.learning.networks import Architecture, RecurrentPredictor
from greenhouse_ros.learning.rollout_training import (jacobian_error, jacobian_scales,
                                                      loss_scales, network_jacobian, pair_losses,
                                                      PairIndex, PairTensors, RolloutConfig,
                                                      train_rollout)
from greenhouse_ros.learning.scaling import MinMaxScaler
from greenhouse_ros.plant.plant import VanHentenPlant
from greenhouse_ros.plant.van_henten import state_from_output


@pytest.fixture(scope='module')
def episode():
    """Two days of the MPC's closed loop on synthetic weather."""
    scenario = replace(plan_scenarios(['synthetic'], days=40, seed=3)[1], days=2.0, horizon=6)
    return run_episode(scenario)


def test_labels_are_the_plants_step_and_its_finite_differences(episode):
    rows = np.array([5, 40, 100, 150])   # night and day
    y, u, d = episode.y[rows], episode.u[rows], episode.d[rows]
    y_next, jac = one_step_jacobians(y, u, d)
    # The episode's own next rows: the labels describe the plant that made the data.
    np.testing.assert_allclose(y_next, episode.y[rows + 1], rtol=1e-10, atol=1e-9)
    plant = VanHentenPlant()

    def step(y_row, u_row, d_row):
        x_next, _ = plant.step(state_from_output(y_row), u_row, d_row)
        return plant.output(x_next)
    for i in range(len(rows)):
        for c in range(7):
            h = 1e-6 * max(1.0, abs(np.r_[u[i], y[i]][c]))
            plus, minus = np.r_[u[i], y[i]].copy(), np.r_[u[i], y[i]].copy()
            plus[c] += h
            minus[c] -= h
            central = (step(plus[3:], plus[:3], d[i]) - step(minus[3:], minus[:3], d[i])) / (2 * h)
            np.testing.assert_allclose(jac[i, :, c], central, rtol=1e-4,
                                       atol=1e-7 * np.abs(jac[i]).max())
    # CO2 dosing does not heat the air; heating moves the temperature up.
    assert np.all(jac[:, 2, 0] == 0) and np.all(jac[:, 2, 2] > 0)


def test_scaled_labels_use_the_scalers_spans():
    jac = np.ones((2, 4, 7))
    features = np.arange(1.0, 12.0)
    targets = np.array([2.0, 4.0, 5.0, 10.0])
    got = scaled_jacobians(jac, features, targets)
    assert got[1, 3, 6] == pytest.approx(7.0 / 10.0)
    assert got[0, 0, 2] == pytest.approx(3.0 / 2.0)


def test_scales_floor_the_entries_that_the_physics_makes_zero():
    rng = np.random.default_rng(0)
    jac = np.zeros((50, 4, 7))
    jac[:, 0, 3] = 1.0 + 0.01 * rng.standard_normal(50)       # dry weight by itself
    jac[:, 0, 4] = 1e-4 * rng.standard_normal(50)              # dry weight by CO2
    jac[:, 0, 5] = 3e-4 * rng.standard_normal(50)              # dry weight by temperature
    jac[:, 2, 2] = 0.1 * rng.standard_normal(50)               # temperature by heating
    jac[:, 2, 5] = 0.8 + 0.01 * rng.standard_normal(50)        # temperature by itself
    scales = jacobian_scales(jac)
    rms = np.sqrt(np.mean(jac ** 2, axis=0))
    # A moving entry is measured against its own size.
    for o, c in ((0, 4), (0, 5), (2, 2), (2, 5), (0, 3)):
        assert scales[o, c] == pytest.approx(rms[o, c])
    # A zero entry against a tenth of its neighbours', the output's own derivative left out.
    assert scales[0, 6] == pytest.approx(0.1 * np.median(rms[0, 4:6]))
    assert scales[2, 3] == pytest.approx(0.1 * rms[2, 5])      # only the own one moves
    assert scales[2, 0] == pytest.approx(0.1 * rms[2, 2])
    assert np.all(scales > 0)


def tiny_predictor(episode, seed=0, window=3):
    torch.manual_seed(seed)
    architecture = Architecture(arch='gru', window=window, hidden=4, layers=1, head=6,
                                residual=True, change_scale=(0.01, 0.05, 0.02, 0.03))
    model = RecurrentPredictor(architecture).eval()
    scaler = MinMaxScaler.fit(episode.features())
    return Predictor(model, scaler, MinMaxScaler(scaler.low[3:7], scaler.high[3:7]))


def test_network_jacobian_is_the_networks_derivative_by_each_window_entry(episode):
    predictor = tiny_predictor(episode, seed=1)
    model = predictor.model.double()
    window = torch.as_tensor(predictor.feature_scaler.transform(episode.features()[10:13]))[None]
    window = torch.cat([window, window.flip(1)])
    got = network_jacobian(model, window)
    assert got.shape == (2, 4, 3, 7)
    h = 1e-6
    for b in range(2):
        for row in range(3):
            for c in range(7):
                plus, minus = window[b:b + 1].clone(), window[b:b + 1].clone()
                plus[0, row, c] += h
                minus[0, row, c] -= h
                with torch.no_grad():
                    central = (model(plus) - model(minus))[0] / (2 * h)
                np.testing.assert_allclose(got[b, :, row, c].detach().numpy(), central.numpy(),
                                           rtol=1e-5, atol=1e-8)


def test_jacobian_error_is_zero_for_the_plants_own_derivative():
    truth = torch.randn(5, 4, 7)
    net = torch.zeros(5, 4, 6, 7)
    net[:, :, -1] = truth
    scale = torch.rand(4, 7) + 0.5
    assert torch.all(jacobian_error(net, truth, scale) == 0)
    net[:, 1, 2, 3] = 2.0    # a dependence on an older row
    error = jacobian_error(net, truth, scale)
    assert torch.allclose(error[:, 1, 2, 3], 2.0 / scale[1, 3])
    assert torch.count_nonzero(error) == 5


def test_training_on_the_labels_makes_the_networks_derivative_the_plants(episode):
    predictor = tiny_predictor(episode, seed=2)
    branches = step_responses(episode, StepResponseConfig(count=80, horizon=4, first_row=3),
                              seed=6)
    index = PairIndex(np.array([(0, b) for b in range(len(branches))]))
    data = PairTensors(predictor, [episode], [branches], index, 4, jacobians=True)
    config = RolloutConfig(horizons=(4,) * 6, batch=8, lr=2e-2, pairs_per_epoch=60,
                           validation_fraction=0.25, jacobian_weight=10.0)
    scales = loss_scales(data, 4, predictor, config)
    scale = torch.as_tensor(scales.jacobian, dtype=torch.float32)

    def term(p):
        net = network_jacobian(p.model, data.window)
        return float(torch.mean(jacobian_error(net, data.jacobian, scale).pow(2).sum(dim=2)))
    without = train_rollout(predictor, [episode], [branches], index,
                            replace(config, jacobian_weight=0.0))[0]
    with_labels = train_rollout(predictor, [episode], [branches], index, config)[0]
    # The roll-out loss alone makes the derivative worse (as it did the shipped networks');
    # with the labels it comes closer to the plant's than where it started.
    assert term(without) > term(predictor)
    assert term(with_labels) < 0.6 * term(predictor)
    assert term(with_labels) < 0.2 * term(without)
    # The term is part of the loss pair_losses reports, with its weight.
    batch = torch.arange(len(data))
    with torch.no_grad():
        on = float(pair_losses(with_labels.model, data, batch, 4, scales, config,
                               torch.device('cpu')))
        off = float(pair_losses(with_labels.model, data, batch, 4, scales,
                                replace(config, jacobian_weight=0.0), torch.device('cpu')))
    assert on - off == pytest.approx(10.0 * term(with_labels), rel=1e-4)


def test_fidelity_is_zero_on_older_rows_for_a_one_row_window_and_matches_its_parts(episode):
    from greenhouse_ros.learning.rollout_training import jacobian_fidelity
    index = np.array([(0, t) for t in range(5, 150, 7)])
    one_row = jacobian_fidelity(tiny_predictor(episode, seed=3, window=1), [episode], index)
    assert np.all(np.asarray(one_row['older_rows_effect']) == 0)
    predictor = tiny_predictor(episode, seed=3, window=3)
    got = jacobian_fidelity(predictor, [episode], index)
    features = episode.features()
    windows = np.stack([features[t - 2:t + 1] for _, t in index])
    _, physical = one_step_jacobians(windows[:, -1, 3:7], windows[:, -1, :3], windows[:, -1, 7:])
    fs, ts = predictor.feature_scaler, predictor.target_scaler
    truth = scaled_jacobians(physical, fs.high - fs.low, ts.high - ts.low)
    net = network_jacobian(predictor.model, torch.as_tensor(fs.transform(windows),
                                                            dtype=torch.float32)).double().numpy()
    scales = jacobian_scales(truth)
    np.testing.assert_allclose(got['last_row_error'],
                               np.sqrt(np.mean((net[:, :, -1] - truth) ** 2, 0)) / scales,
                               rtol=1e-6)
    np.testing.assert_allclose(got['older_rows_effect'],
                               np.sqrt(np.mean(net[:, :, :2].sum(2) ** 2, 0)) / scales,
                               rtol=1e-6)
    assert got['windows'] == len(index) and got['columns'][0] == 'u_co2'
    # The rarer sign of each entry, by hand.
    significant = np.abs(truth) > 0.01 * scales
    for o in range(4):
        for c in range(7):
            positive, negative = (significant[:, o, c] & (np.sign(truth[:, o, c]) == v)
                                  for v in (1, -1))
            rarer = positive if positive.sum() <= negative.sum() else negative
            assert got['rarer_sign_share'][o][c] == pytest.approx(rarer.mean())
            right = np.sign(net[:, o, -1, c]) == np.sign(truth[:, o, c])
            expected = right[rarer].mean() if rarer.any() else None
            assert got['rarer_sign_agreement'][o][c] == pytest.approx(expected)
    assert got['rarer_sign_agreement'][2][0] is None   # CO2 dosing does not heat the air
    assert any(v is not None and 0 < v < 1 for row in got['rarer_sign_agreement'] for v in row)


def _phase_inputs(predictor, data):
    """phase_terms' change scale, Jacobian scales and every window's index for `data`."""
    change = torch.tensor(predictor.architecture.change_scale, dtype=torch.float32)
    scale = torch.as_tensor(jacobian_scales(data.jacobian.double().numpy()), dtype=torch.float32)
    return change, scale, torch.arange(len(data))


def test_the_jacobian_phase_brings_the_derivative_to_the_plants_and_keeps_one_step(episode):
    from greenhouse_ros.errors import ConfigError
    from greenhouse_ros.learning.jacobian_training import (JacobianConfig, LabelledWindows,
                                                           phase_terms, train_jacobian)
    from greenhouse_ros.learning.train import windows
    predictor = tiny_predictor(episode, seed=4)
    index = windows([episode], 3)
    config = JacobianConfig(steps=150, batch=32, lr=1e-2, weight=1.0, windows=len(index))
    trained, history = train_jacobian(predictor, [episode], index, config)
    assert history.step == list(range(0, 151, 15))
    assert history.validation_jacobian[-1] < 0.5 * history.validation_jacobian[0]
    assert history.validation_one_step[-1] < history.validation_one_step[0]
    # The terms as defined, on every window, before and after.
    data = LabelledWindows(predictor, [episode], index)
    change, scale, everything = _phase_inputs(predictor, data)
    with torch.no_grad():
        before = phase_terms(predictor.model, data, everything, change, scale,
                             create_graph=False)
        after = phase_terms(trained.model, data, everything, change, scale, create_graph=False)
    assert float(after[1]) < 0.5 * float(before[1])
    with torch.no_grad():
        by_hand = torch.mean(((predictor.model(data.x) - data.y) / change) ** 2)
    assert float(before[0]) == pytest.approx(float(by_hand), rel=1e-6)
    # Output weights scale each output's one-step error and leave the Jacobian term alone.
    weights = torch.tensor([3.0, 0.0, 1.0, 0.5])
    with torch.no_grad():
        weighted = phase_terms(predictor.model, data, everything, change, scale,
                               create_graph=False, output_weights=weights)
        by_output = torch.mean(((predictor.model(data.x) - data.y) / change) ** 2, dim=0)
    assert float(weighted[0]) == pytest.approx(float(torch.mean(by_output * weights)), rel=1e-6)
    assert float(weighted[1]) == pytest.approx(float(before[1]), rel=1e-6)
    with pytest.raises(ConfigError, match=r'output_weights=\(0, 0, 0, 0\)'):
        JacobianConfig(output_weights=(0, 0, 0, 0))
    assert trained.feature_scaler is predictor.feature_scaler and not trained.model.training
    with pytest.raises(ConfigError, match='steps'):
        JacobianConfig(steps=0)
    # Without a change scale the one-step change's own size in the windows takes its place.
    plain = Predictor(RecurrentPredictor(Architecture(arch='gru', window=3, hidden=2,
                                                      layers=1, head=2)),
                      predictor.feature_scaler, predictor.target_scaler)
    _, plain_history = train_jacobian(plain, [episode], index, replace(config, steps=20))
    assert all(np.isfinite(plain_history.validation_one_step))


def test_the_young_crop_weight_scales_the_one_step_error_of_young_windows_alone(episode):
    from greenhouse_ros.errors import ConfigError
    from greenhouse_ros.learning.jacobian_training import (JacobianConfig, LabelledWindows,
                                                           phase_terms, train_jacobian)
    from greenhouse_ros.learning.rollout_training import young_crop_weights
    from greenhouse_ros.learning.train import windows
    predictor = tiny_predictor(episode, seed=4)
    index = windows([episode], 3)
    data = LabelledWindows(predictor, [episode], index)
    np.testing.assert_allclose(data.dry_weight.numpy(), episode.y[index[:, 1], 0], rtol=1e-6)
    below = float(np.median(data.dry_weight.numpy()))   # half the windows young
    young = young_crop_weights(data.dry_weight, below, 4.0)
    assert set(young.tolist()) == {1.0, 4.0}
    assert torch.equal(young == 4.0, data.dry_weight < below)
    change, scale, everything = _phase_inputs(predictor, data)
    with torch.no_grad():
        plain = phase_terms(predictor.model, data, everything, change, scale,
                            create_graph=False)
        weighted = phase_terms(predictor.model, data, everything, change, scale,
                               create_graph=False, window_weights=young)
        by_window = torch.mean(((predictor.model(data.x) - data.y) / change) ** 2, dim=1)
    assert float(weighted[0]) == pytest.approx(float(torch.mean(by_window * young)), rel=1e-6)
    assert float(weighted[1]) == pytest.approx(float(plain[1]), rel=1e-6)
    # The phase's own loss carries it: with every window young, its held-out one-step term
    # before the first step is the factor times the plain one.
    config = JacobianConfig(steps=10, batch=16, windows=len(index))
    _, unweighted = train_jacobian(predictor, [episode], index, config)
    _, all_young = train_jacobian(predictor, [episode], index,
                                  replace(config, young_crop_weight=3.0, young_crop_below=1e6))
    assert all_young.validation_one_step[0] == pytest.approx(
        3.0 * unweighted.validation_one_step[0], rel=1e-6)
    assert all_young.validation_jacobian[0] == pytest.approx(
        unweighted.validation_jacobian[0], rel=1e-6)
    with pytest.raises(ConfigError, match='young_crop_weight=0'):
        JacobianConfig(young_crop_weight=0)
    with pytest.raises(ConfigError, match='young_crop_below=-1'):
        JacobianConfig(young_crop_below=-1)


def test_the_rarer_sign_weight_multiplies_the_jacobian_error_where_the_plant_has_that_sign(
        episode):
    """rarer_sign marks, per entry, the windows where the plant's derivative has the sign it
    has less often (none for an entry with one sign); phase_terms' entry_weights multiply
    those entries' squared errors, and a phase with JacobianConfig.rarer_sign_weight runs."""
    from greenhouse_ros.errors import ConfigError
    from greenhouse_ros.learning.jacobian_training import (JacobianConfig, LabelledWindows,
                                                           phase_terms, train_jacobian)
    from greenhouse_ros.learning.rollout_training import rarer_sign
    from greenhouse_ros.learning.train import windows
    truth = np.zeros((5, 4, 7))
    truth[:, 0, 0] = [1.0, 2.0, -1.0, 3.0, 0.0]     # one negative of four signed
    truth[:, 1, 1] = [-1.0, -2.0, -1.0, -3.0, -1.0]   # one sign throughout
    truth[:, 2, 2] = [1.0, -1.0, 1.0, -1.0, 0.0]    # a tie: positive counts as rarer
    rarer = rarer_sign(truth, np.ones((4, 7)))
    assert rarer[:, 0, 0].tolist() == [False, False, True, False, False]
    assert not rarer[:, 1, 1].any()
    assert rarer[:, 2, 2].tolist() == [True, False, True, False, False]
    assert rarer.sum() == 3
    # Which sign is rarer may come from other windows: the first alone, judged by all five.
    first = rarer_sign(truth[:1], np.ones((4, 7)), reference=truth)
    assert not first[0, 0, 0] and first[0, 2, 2] and first.sum() == 1
    assert not rarer_sign(truth[:1], np.ones((4, 7))).any()   # by itself: one sign each
    predictor = tiny_predictor(episode, seed=4)
    index = windows([episode], 3)
    data = LabelledWindows(predictor, [episode], index)
    change, scale, everything = _phase_inputs(predictor, data)
    mask = rarer_sign(data.jacobian.double().numpy(), scale.double().numpy())
    assert 0 < mask.mean() < 0.5
    weights = torch.as_tensor(np.where(mask, 4.0, 1.0), dtype=torch.float32)
    with torch.no_grad():
        plain = phase_terms(predictor.model, data, everything, change, scale,
                            create_graph=False)
        weighted = phase_terms(predictor.model, data, everything, change, scale,
                               create_graph=False, entry_weights=weights)
    with torch.enable_grad():
        net = network_jacobian(predictor.model, data.x)
    squared = jacobian_error(net, data.jacobian, scale).pow(2).sum(dim=2).detach()
    assert float(weighted[1]) == pytest.approx(float(torch.mean(squared * weights)), rel=1e-5)
    assert float(weighted[1]) > float(plain[1])
    assert float(weighted[0]) == float(plain[0])   # the one-step error untouched
    config = JacobianConfig(steps=20, batch=32, lr=1e-2, windows=len(index),
                            rarer_sign_weight=5.0)
    _, history = train_jacobian(predictor, [episode], index, config)
    assert all(np.isfinite(history.validation_jacobian))
    with pytest.raises(ConfigError, match='rarer_sign_weight=0.0'):
        JacobianConfig(rarer_sign_weight=0.0)
