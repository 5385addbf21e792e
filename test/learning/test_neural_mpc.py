"""The neural MPC: back-ends agree, limits hold on every step, failures fall back."""

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from greenhouse_ros.closed_loop import run_closed_loop
from greenhouse_ros.control import economic_mpc, EconomicMPC, MPCConfig, nlp_solvers
from greenhouse_ros.control.base import ControlStatus, Measurement
from greenhouse_ros.control.constraints import InputLimits
from greenhouse_ros.control.prediction import History
from greenhouse_ros.errors import ConfigError
from greenhouse_ros.learning.default_models import load_default
from greenhouse_ros.learning.neural_prediction import NeuralPrediction
from greenhouse_ros.weather.weather import NIGHT_RADIATION
from greenhouse_ros.wiring import make_controller, make_weather, NEURAL_MPC

SHORT = 6   # horizon of the quick problems [steps]


@pytest.fixture(scope='module')
def weather():
    return make_weather('synthetic', days=1.0)


@pytest.fixture(scope='module')
def recorded(weather):
    """Twelve steps of the van Henten MPC: a realistic history for a fixed problem."""
    return run_closed_loop(make_controller('mpc', horizon=SHORT), weather, steps=12,
                           forecast_steps=SHORT)


def fixed_problem_first_move(prediction, recorded, weather, config):
    """Feed the recorded history, then solve step 12 once; returns u(12)."""
    mpc = EconomicMPC(prediction, config)
    for k in range(12):
        mpc._remember(Measurement(k, recorded.y[k], _applied(recorded, k)),
                      weather.forecast(k, 1)[0])
    u, status = mpc.act(Measurement(12, recorded.y[12], recorded.u[11]),
                        weather.forecast(12, SHORT))
    assert status.ok, status
    return u


def _applied(trajectory, k):
    return np.zeros(3) if k == 0 else trajectory.u[k - 1]


@pytest.mark.slow
@pytest.mark.parametrize('arch', ['gru', 'lstm'])
def test_casadi_and_l4casadi_backends_give_the_same_first_move(arch, recorded, weather):
    pytest.importorskip('l4casadi', reason='tools/install.sh installs l4casadi')
    # The production solver from a cold start (COLD_RTI_CALLS real-time iterations).
    config = replace(NEURAL_MPC, horizon=SHORT, max_wall_time_s=60.0)
    predictor = load_default(arch)
    moves = [fixed_problem_first_move(NeuralPrediction(predictor, backend=backend), recorded,
                                      weather, config) for backend in ('casadi', 'l4casadi')]
    assert np.max(np.abs(moves[0] - moves[1]) / InputLimits().upper) < 1e-4
    # A move, not a trivial answer at a bound for both.
    assert 0 < np.max(moves[0] / InputLimits().upper) < 1


def test_the_batched_jacobian_sparsity_is_l4casadis_own():
    l4casadi = pytest.importorskip('l4casadi', reason='tools/install.sh installs l4casadi')
    from greenhouse_ros.learning.l4casadi_network import block_diagonal_jacobian_ccs
    for batch, n_in, n_out in [(1, 3, 2), (3, 5, 2), (2, 2, 7), (SHORT, 264, 4)]:
        expected, _ = l4casadi.L4CasADi.generate_block_diagonal_ccs(batch, n_in, n_out)
        assert block_diagonal_jacobian_ccs(batch, n_in, n_out) == expected
    # And it is block-diagonal: output row (b, o) depends on input (b, i) only.
    ccs = block_diagonal_jacobian_ccs(3, 5, 2)
    pattern = np.array(ca.Sparsity(ccs[0], ccs[1], ccs[2:2 + 3 * 5 + 1],
                                   ccs[2 + 3 * 5 + 1:])).astype(bool)
    batch_of_row, batch_of_column = np.arange(6) % 3, np.arange(15) % 3
    assert np.array_equal(pattern, batch_of_row[:, None] == batch_of_column[None, :])


def _batched_against_mapped(prediction, threads=1):
    """(outputs, Jacobian) of the batched network and of the one-window network mapped over
    SHORT stages, on random windows inside the training range; checks that the batched one
    is made once per horizon and that stage j's outputs depend on window j alone."""
    batched = prediction.batched_network(SHORT, threads)
    assert batched is prediction.batched_network(SHORT, threads)   # made once
    low, high = prediction.feature_low, prediction.feature_high
    windows = low[:, None] + (high - low)[:, None] * np.random.default_rng(3).uniform(
        0.1, 0.9, (11, prediction.window * SHORT))
    w = ca.MX.sym('w', *windows.shape)
    results = [[np.array(r) for r in ca.Function(
        'f', [w], [f(w), ca.jacobian(ca.vec(f(w)), ca.vec(w))])(windows)]
        for f in (batched, prediction.network.map(SHORT))]
    assert results[0][0].shape == (4, SHORT)
    stage_of_row = np.arange(4 * SHORT) // 4
    stage_of_column = np.arange(windows.size) // (11 * prediction.window)
    assert not np.any(results[0][1][stage_of_row[:, None] != stage_of_column[None, :]])
    return results


@pytest.mark.parametrize('arch', ['gru', 'lstm'])
def test_the_batched_casadi_network_equals_the_mapped_one(arch):
    # The MPC's N stages as one graph with N columns per state give what N evaluations of
    # the one-window network give, to rounding, values and Jacobian.
    for threads in (1, 2, 4):   # one batch; two or (SHORT not divisible) one
        (y_batched, j_batched), (y_mapped, j_mapped) = _batched_against_mapped(
            NeuralPrediction(load_default(arch)), threads)
        assert np.allclose(y_batched, y_mapped, rtol=1e-12, atol=0)
        assert np.abs(j_batched - j_mapped).max() <= 1e-12 * np.abs(j_mapped).max()
    # batched=False: the MPC maps the one-window network, as before.
    assert NeuralPrediction(load_default(arch), batched=False).batched_network(SHORT) is None


def test_the_mpc_moves_alike_with_the_batched_and_the_mapped_network(recorded, weather):
    config = replace(NEURAL_MPC, horizon=SHORT, max_wall_time_s=60.0)
    moves = [fixed_problem_first_move(NeuralPrediction(load_default('gru'), batched=batched),
                                      recorded, weather, config) for batched in (True, False)]
    assert np.max(np.abs(moves[0] - moves[1]) / InputLimits().upper) < 1e-9
    assert 0 < np.max(moves[0] / InputLimits().upper) < 1


@pytest.mark.slow
@pytest.mark.parametrize('arch', ['gru', 'lstm'])
def test_the_batched_l4casadi_network_equals_the_mapped_one(arch):
    # The same through L4CasADi: one libtorch call for the N stages (float32 inside).
    pytest.importorskip('l4casadi', reason='tools/install.sh installs l4casadi')
    prediction = NeuralPrediction(load_default(arch), backend='l4casadi')
    (y_batched, j_batched), (y_mapped, j_mapped) = _batched_against_mapped(prediction)
    assert np.allclose(y_batched, y_mapped, rtol=1e-5, atol=1e-6 * prediction.y_scale.max())
    assert np.abs(j_batched - j_mapped).max() < 1e-5 * np.abs(j_mapped).max()


@pytest.mark.slow
@pytest.mark.parametrize('head', ['dry_weight_relative', 'vapour_head'])
def test_both_back_ends_give_a_head_alike(head):
    """Architecture.dry_weight_relative and vapour_head inside the NLP: the CasADi graph and
    the PyTorch module through L4CasADi give the same outputs, and not those of the network
    without the head in the output it changes."""
    pytest.importorskip('l4casadi', reason='tools/install.sh installs l4casadi')
    from greenhouse_ros.learning.checkpoints import Predictor
    from greenhouse_ros.learning.networks import RecurrentPredictor
    from greenhouse_ros.learning.train import vapour_head
    shipped = load_default('gru')
    setting = {'dry_weight_relative': (0.3, 2.0),
               'vapour_head': vapour_head(shipped.target_scaler)}[head]
    column = {'dry_weight_relative': 0, 'vapour_head': 3}[head]
    model = RecurrentPredictor(replace(shipped.architecture, **{head: setting}))
    model.load_state_dict(shipped.model.state_dict())
    changed = Predictor(model.eval(), shipped.feature_scaler, shipped.target_scaler)
    low, high = shipped.feature_scaler.low, shipped.feature_scaler.high
    window = low[:, None] + (high - low)[:, None] * np.random.default_rng(5).uniform(
        0.1, 0.9, (11, shipped.architecture.window))
    casadi_y, l4casadi_y, plain_y = (
        np.array(NeuralPrediction(p, backend=b).network(window)).ravel()
        for p, b in ((changed, 'casadi'), (changed, 'l4casadi'), (shipped, 'casadi')))
    np.testing.assert_allclose(l4casadi_y, casadi_y, rtol=1e-5)
    assert abs(casadi_y[column] - plain_y[column]) > 1e-3 * abs(plain_y[column]
                                                                - window[3 + column, -1])
    others = [c for c in range(4) if c != column]
    np.testing.assert_allclose(casadi_y[others], plain_y[others], rtol=1e-12)


@pytest.mark.slow
def test_both_back_ends_compute_the_vapour_input_alike():
    """Architecture.vapour_input inside the NLP: the CasADi graph and the PyTorch module
    through L4CasADi give the same outputs, and, once the new input has weights, not those of
    the network without it (converted, with zero weights, it gives those exactly)."""
    pytest.importorskip('l4casadi', reason='tools/install.sh installs l4casadi')
    import torch
    from greenhouse_ros.learning.train import with_vapour_input
    shipped = load_default('gru')
    converted = with_vapour_input(shipped)
    low, high = shipped.feature_scaler.low, shipped.feature_scaler.high
    window = low[:, None] + (high - low)[:, None] * np.random.default_rng(5).uniform(
        0.1, 0.9, (11, shipped.architecture.window))

    def outputs(predictor, backend):
        return np.array(NeuralPrediction(predictor, backend=backend).network(window)).ravel()
    plain_y = outputs(shipped, 'casadi')
    np.testing.assert_allclose(outputs(converted, 'casadi'), plain_y, rtol=1e-12)
    with torch.no_grad():
        for name in ('weight_ih_l0', 'weight_ih_l0_reverse'):
            getattr(converted.model.gru, name)[:, 11] = 0.5
    casadi_y, l4casadi_y = outputs(converted, 'casadi'), outputs(converted, 'l4casadi')
    np.testing.assert_allclose(l4casadi_y, casadi_y, rtol=1e-5)
    assert np.all(np.abs(casadi_y - plain_y) > 1e-6 * np.abs(plain_y))


@pytest.mark.parametrize('name', ['gru', 'lstm'])
def test_neural_controllers_respect_bounds_and_rate_limits_on_every_step(name, weather):
    controller = make_controller(name, horizon=SHORT)
    trajectory = run_closed_loop(controller, weather, steps=16, forecast_steps=SHORT)
    limits = InputLimits()
    for k in range(16):
        night = weather.d[k, 0] < NIGHT_RADIATION
        assert limits.admissible(trajectory.u[k], _applied(trajectory, k), bool(night)), k
    # The neural MPC itself decided every move: each real-time iteration took a step.
    assert np.all(trajectory.ok[:-1]), [trajectory.status[k] for k in range(16)]


def test_a_real_time_iteration_that_takes_no_step_is_a_failure(weather, monkeypatch):
    # When its QP fails (found with HiGHS at its own 1e-7 tolerance: a 'Solve error'),
    # sqpmethod returns its starting point and reports only its iteration limit, which alone
    # would read as a normal outcome. Forced here whatever the model: qrqp with no iterations
    # fails every QP (HiGHS at 1e-10 failed with the models shipped before, not with these).
    # The default 'direct' iteration names a failed QP itself (test/control/test_rti.py).
    monkeypatch.setitem(nlp_solvers._QUIET_QP, 'qrqp',
                        {**nlp_solvers._QUIET_QP['qrqp'], 'max_iter': 0})
    mpc = EconomicMPC(NeuralPrediction(load_default('gru')),
                      replace(NEURAL_MPC, horizon=SHORT, max_wall_time_s=60.0, qp_solver='qrqp',
                              rti_method='sqpmethod'))
    measurement = Measurement(0, np.array([15.0, 700.0, 15.0, 70.0]), np.zeros(3))
    u, status = mpc.act(measurement, weather.forecast(0, SHORT))
    assert not status.ok and status.reason == economic_mpc.RTI_NO_STEP, status
    assert status.fallback == 'hold' and np.allclose(u, 0.0)


@pytest.mark.slow
def test_every_real_time_iteration_moves_on_a_warm_day_of_season_40(shared_weather):
    # 2014-03-04 on the WUR trace: at HiGHS's default feasibility tolerance most of these QPs
    # ended in 'Solve error' and GRU24 held its previous plan on 84 of 96 steps.
    from datetime import datetime
    weather = make_weather(str(shared_weather / 'WurGlas2014' / 'outdoorWeatherWurGlas2014.csv'),
                           start=datetime(2014, 3, 4, 8), days=0.25)
    trajectory = run_closed_loop(make_controller('gru', horizon=24), weather, steps=24)
    assert np.all(trajectory.ok[:-1]), [trajectory.status[k] for k in range(24)]


def test_failed_neural_solve_falls_back_to_the_van_henten_mpc_then_the_rule(weather):
    chain = make_controller('gru', horizon=SHORT, max_wall_time_s=60.0)
    neural = chain.primary
    measurement = Measurement(0, np.array([15.0, 700.0, 15.0, 70.0]), np.zeros(3))
    forecast = weather.forecast(0, SHORT)

    neural.config = replace(neural.config, max_wall_time_s=1e-9)   # forced: over budget
    u, status = chain.act(measurement, forecast)
    assert not status.ok and status.fallback == 'van_henten_mpc', status
    assert 'time budget' in status.reason
    u_mpc, _ = make_controller('mpc', horizon=SHORT).act(measurement, forecast)
    assert np.allclose(u, u_mpc, atol=1e-6)

    _, backup_mpc = chain.backups[0]
    backup_mpc.act = lambda m, f: (np.full(3, np.nan), ControlStatus(False, 0.0, 0, 'forced'))
    u, status = chain.act(measurement, forecast)
    assert status.fallback == 'rule' and np.all(np.isfinite(u)), status


def test_non_finite_network_output_is_a_failure_not_a_move(weather):
    prediction = NeuralPrediction(load_default('gru'))
    broken = MPCConfig(horizon=SHORT, solver='rti', hessian='gauss-newton', expand=False)
    mpc = EconomicMPC(prediction, broken)
    bad_history = Measurement(0, np.array([15.0, np.inf, 15.0, 70.0]), np.zeros(3))
    u, status = mpc.act(bad_history, weather.forecast(0, SHORT))
    assert not status.ok and np.all(np.isfinite(u)), status


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_a_qp_that_never_returned_now_ends_within_its_iteration_limit(shared_weather):
    # Step 301 of GRU18 on paper-week (shipped GRU of this commit): HiGHS never returned from
    # that QP (13 minutes at full CPU) before HIGHS_QP_ITERATIONS; the step must now end, its
    # QP failing into the fallback chain or solving, and the loop must go on.
    from datetime import datetime
    weather = make_weather(str(shared_weather / 'WurGlas2014' / 'outdoorWeatherWurGlas2014.csv'),
                           start=datetime(2014, 1, 10), days=7)
    trajectory = run_closed_loop(make_controller('gru', horizon=18), weather, steps=305,
                                 forecast_steps=18)
    assert trajectory.steps == 305 and np.all(np.isfinite(trajectory.u[:305]))


def test_single_and_multiple_shooting_pose_the_same_neural_nlp(recorded, weather):
    # A converged comparison of first moves is out of reach (the neural NLP is non-convex
    # and neither IPOPT nor the SQP converge tightly in test time), so compare the NLPs
    # themselves: the same plan gives the same objective and soft constraints, the lifted
    # outputs of the roll-out close every defect, and the hand-composed Jacobian of the
    # lifted constraints is the derivative of those constraints.
    prediction, n = NeuralPrediction(load_default('gru')), SHORT
    history = History(y=recorded.y[1:13], u=recorded.u[:12], d=recorded.d[1:13])
    z0 = prediction.initial_condition(history)
    forecast = weather.forecast(12, n)
    rng = np.random.default_rng(3)
    w = rng.uniform(0.2, 0.8, (3, n))
    slacks = rng.uniform(0.0, 0.1, (5, n))
    values = {}
    for shooting in ('multiple', 'single'):
        mpc = EconomicMPC(prediction, replace(NEURAL_MPC, horizon=n, shooting=shooting))
        p = mpc.ocp.arguments(z0, forecast, recorded.y[12], recorded.u[11],
                              forecast[:, 0] < NIGHT_RADIATION, None)['p']
        _, y = mpc.ocp.rollout(z0, w * mpc.ocp.u_max[:, None], forecast.T)
        lifted = [] if shooting == 'single' else [
            (np.asarray(y) / prediction.y_scale[:, None]).T.ravel()]
        x = np.concatenate([w.T.ravel(), *lifted, slacks.T.ravel()])
        f, g = (np.asarray(v, dtype=float).ravel()
                for v in mpc.solver.get_function('nlp_fg')(x, p))
        values[shooting] = (f, g, x, p, mpc)
    (f_ms, g_ms, x_ms, p_ms, ms), (f_ss, g_ss, _, _, _) = values['multiple'], values['single']
    np.testing.assert_allclose(f_ms, f_ss, rtol=1e-10)
    np.testing.assert_allclose(g_ms[:3 * n], g_ss[:3 * n], atol=1e-12)           # moves
    np.testing.assert_allclose(g_ms[3 * n:7 * n], 0.0, atol=1e-9)                 # defects
    np.testing.assert_allclose(g_ms[7 * n:], g_ss[3 * n:], rtol=1e-9, atol=1e-12)  # soft
    outputs = ms.solver.get_function('nlp_jac_fg')(x_ms, p_ms)
    jacobian = next(np.asarray(ca.DM(v)) for v in outputs
                    if ca.DM(v).shape == (g_ms.size, x_ms.size))
    nlp_fg, step = ms.solver.get_function('nlp_fg'), 1e-6
    for column in (0, 3 * n - 1, 3 * n + 2, 7 * n - 3):   # inputs and lifted outputs
        e = np.zeros_like(x_ms)
        e[column] = step
        difference = (np.asarray(nlp_fg(x_ms + e, p_ms)[1]) -
                      np.asarray(nlp_fg(x_ms - e, p_ms)[1])).ravel() / (2 * step)
        np.testing.assert_allclose(jacobian[:, column], difference, atol=1e-6)


def test_the_window_correction_adds_the_bias_to_every_stage_and_leaves_the_bounds(
        recorded, weather):
    """correction_mode 'window': each stage's defect is f(window) + b - y, so the plain
    roll-out misses every defect by exactly b and the corrected one closes them; the soft
    bounds stay where they are, where the 'bounds' mode moves them by -b."""
    prediction, n = NeuralPrediction(load_default('gru')), SHORT
    history = History(y=recorded.y[1:13], u=recorded.u[:12], d=recorded.d[1:13])
    z0, forecast = prediction.initial_condition(history), weather.forecast(12, n)
    night = forecast[:, 0] < NIGHT_RADIATION
    u = np.random.default_rng(5).uniform(0.2, 0.8, (3, n)) * InputLimits().upper[:, None]
    bias = np.array([0.02, -6.0, 0.15, 0.8])
    window = EconomicMPC(prediction, replace(NEURAL_MPC, horizon=n, output_correction=0.5,
                                             correction_mode='window'))
    ocp = window.ocp
    _, plain = ocp.rollout(z0, u, forecast.T)
    plain = np.asarray(plain)
    np.testing.assert_array_equal(ocp._corrected_rollout(z0, u, forecast.T, np.zeros(4)), plain)
    corrected = ocp._corrected_rollout(z0, u, forecast.T, bias)
    np.testing.assert_allclose(corrected[:, 0], plain[:, 0] + bias, rtol=1e-12)
    assert np.abs(corrected[1, -1] - plain[1, -1]) > 2 * abs(bias[1])   # the drift grows
    arguments = ocp.arguments(z0, forecast, recorded.y[12], recorded.u[11], night, None, bias)
    nlp_fg = window.solver.get_function('nlp_fg')
    for lifted, defect in ((plain, bias), (corrected, np.zeros(4))):
        x = np.concatenate([(u / ocp.u_max[:, None]).T.ravel(),
                            (lifted / prediction.y_scale[:, None]).T.ravel(), np.zeros(5 * n)])
        g = np.asarray(nlp_fg(x, arguments['p'])[1]).ravel()
        np.testing.assert_allclose(g[3 * n:7 * n].reshape(n, 4),
                                   np.tile(defect / prediction.y_scale, (n, 1)), atol=1e-9)
    cold = np.asarray(nlp_fg(arguments['x0'], arguments['p'])[1]).ravel()   # no warm start:
    np.testing.assert_allclose(cold[3 * n:7 * n], 0.0, atol=1e-9)   # it starts on the defects
    per_stage = bias[:, None] * np.arange(1, n + 1)   # a column a stage ('window_day_night')
    arguments = ocp.arguments(z0, forecast, recorded.y[12], recorded.u[11], night, None,
                              per_stage)
    x = np.concatenate([(u / ocp.u_max[:, None]).T.ravel(),
                        (plain / prediction.y_scale[:, None]).T.ravel(), np.zeros(5 * n)])
    g = np.asarray(nlp_fg(x, arguments['p'])[1]).ravel()
    np.testing.assert_allclose(g[3 * n:7 * n].reshape(n, 4),
                               (per_stage / prediction.y_scale[:, None]).T, atol=1e-9)
    bounds = EconomicMPC(prediction, replace(NEURAL_MPC, horizon=n, output_correction=0.5))
    moved = bounds.ocp.arguments(z0, forecast, recorded.y[12], recorded.u[11], night, None,
                                 bias)
    unmoved = bounds.ocp.arguments(z0, forecast, recorded.y[12], recorded.u[11], night, None)
    np.testing.assert_array_equal(arguments['ubg'], unmoved['ubg'])
    assert not np.array_equal(moved['ubg'], unmoved['ubg'])
    with pytest.raises(ConfigError, match="correction_mode='window': a window model with "
                                          'multiple shooting, not NeuralPrediction'):
        EconomicMPC(prediction, replace(NEURAL_MPC, horizon=n, shooting='single',
                                        output_correction=0.5, correction_mode='window'))


def test_the_day_night_correction_keeps_a_bias_for_each_part_of_the_day(recorded, weather):
    """correction_mode 'window_day_night': an error of a step predicted with night weather
    moves only the night's bias, one predicted by day only the day's; each stage of the plan
    takes the bias of its own part of the day by the forecast."""
    prediction = NeuralPrediction(load_default('gru'))
    mpc = EconomicMPC(prediction, replace(NEURAL_MPC, horizon=SHORT, output_correction=0.5,
                                          correction_mode='window_day_night'))
    history = History(y=recorded.y[1:13], u=recorded.u[:12], d=recorded.d[1:13])
    z0, u = prediction.initial_condition(history), recorded.u[11]
    dark, light = np.array([0.0, 7e-4, 5.0, 6e-3]), np.array([200.0, 7e-4, 5.0, 6e-3])
    _, y_dark = prediction.transition(z0, u, dark)
    error = np.array([0.01, 8.0, -0.1, 0.4])
    mpc._correct((z0, dark), Measurement(13, np.asarray(y_dark).ravel() + error, u), u)
    np.testing.assert_allclose(mpc.night_bias, 0.5 * error, atol=1e-12)
    assert not mpc.output_bias.any()
    _, y_light = prediction.transition(z0, u, light)
    mpc._correct((z0, light), Measurement(13, np.asarray(y_light).ravel() - error, u), u)
    np.testing.assert_allclose(mpc.output_bias, -0.5 * error, atol=1e-12)
    np.testing.assert_allclose(mpc.night_bias, 0.5 * error, atol=1e-12)   # untouched
    night = np.array([True, True, False, False, True, False])
    stages = mpc._stage_bias(night)
    np.testing.assert_array_equal(stages[:, night], np.tile(mpc.night_bias[:, None], (1, 3)))
    np.testing.assert_array_equal(stages[:, ~night], np.tile(mpc.output_bias[:, None], (1, 3)))
    single = EconomicMPC(prediction, replace(NEURAL_MPC, horizon=SHORT, output_correction=0.5,
                                             correction_mode='window'))
    single._correct((z0, dark), Measurement(13, np.asarray(y_dark).ravel() + error, u), u)
    np.testing.assert_allclose(single.output_bias, 0.5 * error, atol=1e-12)   # one filter
    assert not single.night_bias.any()


def test_a_controllers_identity_names_the_settings_it_is_built_from():
    # bench table reuses a kept run only when its identity is this one: what the identity
    # names must be what make_controller builds, primary and fallback alike.
    from dataclasses import replace

    from greenhouse_ros.control.constraints import OutputBounds
    from greenhouse_ros.wiring import controller_identity
    custom = replace(NEURAL_MPC, q_y=2 * NEURAL_MPC.q_y, bounds=OutputBounds(rh_max_pct=80.0))
    for config in (None, custom):
        chain = make_controller('gru', horizon=SHORT, max_wall_time_s=3.0, mpc_config=config)
        identity = controller_identity('gru', horizon=SHORT, max_wall_time_s=3.0,
                                       mpc_config=config)
        assert identity['settings'] == repr(chain.primary.config)
        assert identity['fallback'] == repr(chain.backups[0][1].config)
        assert chain.backups[0][1].config.bounds == chain.primary.config.bounds
    mpc = make_controller('mpc', horizon=SHORT, max_wall_time_s=3.0)
    assert controller_identity('mpc', horizon=SHORT, max_wall_time_s=3.0)['settings'] == repr(
        mpc.config)
    assert controller_identity('gru', horizon=SHORT)['settings'] != controller_identity(
        'gru', horizon=SHORT, mpc_config=custom)['settings']


def test_a_checkpoint_carries_its_own_back_off_into_the_neural_mpc(tmp_path):
    """A margin for a model's errors travels with the model: the neural MPC plans with the
    back-off its checkpoint carries (NEURAL_MPC's where it carries none), the identity of
    bench table names it, an explicit config is taken as given, and a bad one is refused
    naming the file and the field."""
    import shutil

    from greenhouse_ros.control.constraints import BoundTightening
    from greenhouse_ros.learning.checkpoints import checkpoint_files, write_back_off
    from greenhouse_ros.learning.default_models import default_checkpoint
    from greenhouse_ros.wiring import controller_identity
    model = tmp_path / 'gru_copy'
    for source, copy in zip(checkpoint_files(default_checkpoint('gru')),
                            checkpoint_files(model)):
        shutil.copyfile(source, copy)
    write_back_off(model, None)   # a model of its own, measured for nothing yet
    plain = make_controller('gru', horizon=SHORT, checkpoint=str(model))
    assert plain.primary.config.tightening == NEURAL_MPC.tightening
    before = controller_identity('gru', horizon=SHORT, checkpoint=str(model))
    write_back_off(model, {'temp_c': [0.15, 0.5], 'co2_ppm': [5.0, 10.0]})
    chain = make_controller('gru', horizon=SHORT, checkpoint=str(model))
    expected = replace(NEURAL_MPC.tightening, temp_c=(0.15, 0.5), co2_ppm=(5.0, 10.0))
    assert chain.primary.config.tightening == expected
    assert chain.primary.ocp.margins['temp_low'][0] == 0.15   # what the NLP plans against
    assert chain.primary.ocp.margins['co2_high'][-1] == 10.0
    assert chain.backups[0][1].config.tightening == BoundTightening()   # the true model's
    identity = controller_identity('gru', horizon=SHORT, checkpoint=str(model))
    assert identity['settings'] == repr(chain.primary.config)
    assert identity['settings'] != before['settings']
    assert identity['checkpoint'] != before['checkpoint']   # the JSON's digest moved with it
    given = make_controller('gru', horizon=SHORT, checkpoint=str(model), mpc_config=NEURAL_MPC)
    assert given.primary.config.tightening == NEURAL_MPC.tightening
    write_back_off(model, None)
    assert make_controller('gru', horizon=SHORT, checkpoint=str(model)).primary.config == (
        plain.primary.config)
    write_back_off(model, {'temp_c': [3.0, 9.0]})   # no room left inside the 5 °C band
    with pytest.raises(ConfigError,
                       match=r'gru_copy\.json: mpc_back_off: .*temp_c=\(3\.0, 9\.0\)'):
        make_controller('gru', horizon=SHORT, checkpoint=str(model))
    # The correction's gain answers the model's errors as a margin does: it travels too.
    write_back_off(model, {'output_correction': 0.25})
    corrected = make_controller('gru', horizon=SHORT, checkpoint=str(model)).primary.config
    assert corrected == replace(plain.primary.config, output_correction=0.25)
    assert controller_identity('gru', horizon=SHORT, checkpoint=str(model))['settings'] == (
        repr(corrected))
    write_back_off(model, {'output_correction': 0.25, 'correction_mode': 'window'})
    window = make_controller('gru', horizon=SHORT, checkpoint=str(model)).primary
    assert window.config == replace(corrected, correction_mode='window')
    assert window.ocp.window_correction   # the bias is a parameter of every stage
    write_back_off(model, {'output_corection': 0.25})
    with pytest.raises(ConfigError, match=r'gru_copy\.json: mpc_back_off.output_corection=0.25: '
                                          r'not a back-off field; expected one of temp_c, .*'
                                          r'output_correction, correction_mode'):
        make_controller('gru', horizon=SHORT, checkpoint=str(model))
    write_back_off(model, {'correction_mode': 'state'})
    with pytest.raises(ConfigError, match="mpc_back_off.correction_mode='state': one of "
                                          'bounds, window'):
        make_controller('gru', horizon=SHORT, checkpoint=str(model))


def test_generated_code_compiles_the_primarys_functions_and_is_in_its_identity(monkeypatch):
    """make_controller(generated_code=True) compiles the neural MPC's NLP functions (the
    direct real-time iteration's two) and not its van Henten fallback's, and the identity of
    bench table tells the two apart. The build itself is recorded, not run (test_codegen
    builds and compares)."""
    from greenhouse_ros.wiring import controller_identity
    built: list[str] = []

    def record(function):
        built.append(function.name())
        return function
    monkeypatch.setattr(nlp_solvers, 'compiled', record)
    chain = make_controller('gru', horizon=SHORT, generated_code=True)
    assert chain.primary.config.generated_code
    assert not chain.backups[0][1].config.generated_code
    assert sorted(built) == ['nlp_fg', 'nlp_jac_fg']
    identity = controller_identity('gru', horizon=SHORT, generated_code=True)
    assert identity['settings'] == repr(chain.primary.config)
    assert identity['fallback'] == repr(chain.backups[0][1].config)
    assert identity != controller_identity('gru', horizon=SHORT)
    built.clear()
    mpc = make_controller('mpc', horizon=SHORT, generated_code=True)
    assert mpc.config.generated_code and sorted(built) == ['nlp_grad_f', 'nlp_hess_l',
                                                           'nlp_jac_g']
    assert controller_identity('mpc', horizon=SHORT, generated_code=True)['settings'] == repr(
        mpc.config) != controller_identity('mpc', horizon=SHORT)['settings']
    built.clear()
    make_controller('rule', generated_code=True)   # nothing to compile
    assert built == []


def test_fatrop_refuses_a_network_model():
    """A network's window spans the horizon's stages, so no stage-wise order exists."""
    with pytest.raises(ConfigError, match="model 'gru'.*window spans 4 stages"):
        EconomicMPC(NeuralPrediction(load_default('gru')), MPCConfig(horizon=4, solver='fatrop'))


def test_the_roll_out_trainings_correction_is_the_controllers_own(weather):
    """`train --rollout-correction-gain` trains on the bias the controller will add: the
    filter of learning.rollout_training over a recorded stretch equals EconomicMPC's
    output_bias after _correct has seen the same measurements, from zero, step by step."""
    import copy

    import torch

    from greenhouse_ros.learning.rollout_training import correction_bias, one_step_errors
    predictor = load_default('gru')
    prediction = NeuralPrediction(predictor)
    window, steps, gain = predictor.architecture.window, 5, 0.25
    run = run_closed_loop(make_controller('mpc', horizon=SHORT), weather,
                          steps=window + steps + 1, forecast_steps=SHORT)
    mpc = EconomicMPC(prediction, replace(NEURAL_MPC, horizon=SHORT, output_correction=gain,
                                          correction_mode='window'))
    first = window + 1   # the first measurement whose window (rows t-L..t-1) has a u before it
    for t in range(first, first + steps):
        history = History(y=run.y[t - window:t], u=run.u[t - window - 1:t - 1],
                          d=run.d[t - window:t])
        z = prediction.initial_condition(history)
        mpc._correct((z, run.d[t - 1]), Measurement(t, run.y[t], run.u[t - 1]), run.u[t - 1])
    # rollout_training's past: the M windows before the last measurement, and the y after each
    features = np.hstack([run.u, run.y, run.d])[first - window:first + steps]
    past = torch.as_tensor(predictor.feature_scaler.transform(features)[None],
                           dtype=torch.float64)
    model = copy.deepcopy(predictor.model).double()   # float64, as the controller's CasADi
    with torch.no_grad():
        bias = correction_bias(one_step_errors(model, past, window), gain)[0]
    span = predictor.target_scaler.high - predictor.target_scaler.low
    assert np.all(mpc.output_bias != 0)   # the network does err there, on every output
    np.testing.assert_allclose(bias.numpy() * span, mpc.output_bias, rtol=1e-6, atol=1e-12)
