"""The economic MPC: limits on every step, fallbacks, shooting variants, configuration."""

from datetime import datetime

import numpy as np
import pytest

from greenhouse_ros.closed_loop import run_closed_loop
from greenhouse_ros.control import (BoundTightening, EconomicMPC, Measurement, MPCConfig,
                                    OutputBounds, VanHentenPrediction)
from greenhouse_ros.control.mpc_config import RTI_METHODS, SOLVERS
from greenhouse_ros.errors import ConfigError
from greenhouse_ros.plant import VanHentenPlant, X0
from greenhouse_ros.weather import NIGHT_RADIATION, synthetic_weather

WEATHER = synthetic_weather(start=datetime(2014, 3, 20), days=1.5)


def assert_limits_hold_on_every_step(trajectory, limits):
    u_prev = np.zeros(3)
    for k in range(trajectory.steps):
        night = trajectory.d[k, 0] < NIGHT_RADIATION
        assert limits.admissible(trajectory.u[k], u_prev, night), (
            f'step {k}: u={trajectory.u[k]} after {u_prev} (night={night})')
        u_prev = trajectory.u[k]


def test_closed_loop_respects_bounds_rate_limits_and_night_rule():
    mpc = EconomicMPC(VanHentenPrediction(), MPCConfig(horizon=12))
    trajectory = run_closed_loop(mpc, WEATHER, forecast_steps=12)
    assert all(trajectory.ok[:-1]), set(trajectory.status)
    assert_limits_hold_on_every_step(trajectory, mpc.config.limits)
    # It does something: doses CO2 by day and heats at night.
    day = trajectory.d[:-1, 0] >= NIGHT_RADIATION
    assert trajectory.u[:-1][day, 0].max() > 0.5
    assert trajectory.u[:-1][~day, 2].max() > 10


def test_first_move_is_rate_limited_against_the_applied_input():
    mpc = EconomicMPC(VanHentenPrediction(), MPCConfig(horizon=8))
    y = VanHentenPlant().output(X0)
    applied = np.array([0.0, 7.5, 0.0])   # fully open vents, no heating
    u, status = mpc.act(Measurement(0, y, applied), WEATHER.forecast(0, 8))
    assert status.ok
    assert u[1] >= 7.5 - 0.75 - 1e-9 and u[2] <= 15.0 + 1e-9


def test_forced_solver_failure_falls_back_and_the_loop_continues():
    mpc = EconomicMPC(VanHentenPrediction(), MPCConfig(horizon=8, max_iter=0))
    trajectory = run_closed_loop(mpc, WEATHER, steps=20, forecast_steps=8)
    assert not any(trajectory.ok[:-1])
    assert set(trajectory.status[:-1]) == {'Maximum_Iterations_Exceeded'}
    assert_limits_hold_on_every_step(trajectory, mpc.config.limits)


def test_solver_exception_uses_the_previous_plan(monkeypatch):
    mpc = EconomicMPC(VanHentenPrediction(), MPCConfig(horizon=8))
    y = VanHentenPlant().output(X0)
    u0, status0 = mpc.act(Measurement(0, y, np.zeros(3)), WEATHER.forecast(0, 8))
    assert status0.ok
    planned_next = mpc._plan[:, 1].copy()

    def broken(**_):
        raise RuntimeError('solver crashed')

    monkeypatch.setattr(mpc.solver, 'function', broken)
    u1, status1 = mpc.act(Measurement(1, y, u0), WEATHER.forecast(1, 8))
    assert not status1.ok and status1.fallback == 'previous_plan'
    assert 'solver crashed' in status1.reason
    night = WEATHER.d[1, 0] < NIGHT_RADIATION
    np.testing.assert_allclose(u1, mpc.config.limits.project(planned_next, u0, night))


def test_non_finite_measurement_holds_the_applied_input():
    mpc = EconomicMPC(VanHentenPrediction(), MPCConfig(horizon=8))
    applied = np.array([0.0, 1.0, 20.0])
    y = np.array([3.5, np.nan, 15.0, 70.0])
    u, status = mpc.act(Measurement(0, y, applied), WEATHER.forecast(0, 8))
    assert not status.ok and status.fallback == 'hold'
    np.testing.assert_allclose(u, applied)


def test_single_and_multiple_shooting_agree_on_the_first_move():
    y = VanHentenPlant().output(np.array([0.05, 1e-3, 14.0, 0.009]))
    measurement = Measurement(0, y, np.array([0.3, 1.0, 40.0]))
    forecast = WEATHER.forecast(40, 12)   # a daytime window
    moves = []
    for shooting in ('multiple', 'single'):
        mpc = EconomicMPC(VanHentenPrediction(), MPCConfig(horizon=12, shooting=shooting))
        u, status = mpc.act(measurement, forecast)
        assert status.ok, status.reason
        moves.append(u / mpc.config.limits.upper)
    assert np.abs(moves[0] - moves[1]).max() < 1e-4, moves


def test_a_flat_tightening_plans_as_the_raised_bounds_do():
    # A cold night with a humid start: both the temperature minimum and the RH maximum bind.
    y = VanHentenPlant().output(np.array([0.05, 1e-3, 10.2, 0.0095]))
    measurement = Measurement(0, y, np.array([0.0, 0.5, 60.0]))
    forecast = WEATHER.forecast(0, 12)
    raised = OutputBounds(night_temp_c=(10.5, 15.0), day_temp_c=(15.5, 20.0), rh_max_pct=84.0)
    flat = BoundTightening(temp_c=(0.5, 0.5), rh_pct=(1.0, 1.0))
    moves = []
    for config in (MPCConfig(horizon=12, bounds=raised), MPCConfig(horizon=12, tightening=flat),
                   MPCConfig(horizon=12)):
        mpc = EconomicMPC(VanHentenPrediction(), config)
        u, status = mpc.act(measurement, forecast)
        assert status.ok, status.reason
        moves.append(mpc._plan.copy())
    np.testing.assert_allclose(moves[0], moves[1], atol=1e-6)
    assert np.abs(moves[0] - moves[2]).max() > 1.0   # and the margin does change the plan


@pytest.mark.parametrize('x, lowered, margins, change', [
    # A warm sunny noon: the plan rides Tmax, so its margin moves the plan by a lot.
    (np.array([0.1, 1.6e-3, 19.5, 0.009]),
     OutputBounds(day_temp_c=(15.0, 19.6), co2_max_ppm=980.0),
     BoundTightening(temp_high_c=(0.4, 0.4), co2_ppm=(20.0, 20.0)), 1.0),
    # CO2 near its maximum at a cooler noon: the CO2 margin alone opens the vents a little.
    (np.array([0.1, 1.8e-3, 17.0, 0.009]), OutputBounds(co2_max_ppm=850.0),
     BoundTightening(co2_ppm=(150.0, 150.0)), 0.01),
])
def test_upper_margins_plan_as_the_lowered_bounds_do(x, lowered, margins, change):
    measurement = Measurement(52, VanHentenPlant().output(x), np.array([1.0, 2.0, 20.0]))
    forecast = WEATHER.forecast(52, 12)
    plans = []
    for config in (MPCConfig(horizon=12, bounds=lowered),
                   MPCConfig(horizon=12, tightening=margins), MPCConfig(horizon=12)):
        mpc = EconomicMPC(VanHentenPrediction(), config)
        _, status = mpc.act(measurement, forecast)
        assert status.ok, status.reason
        plans.append(mpc._plan.copy())
    np.testing.assert_allclose(plans[0], plans[1], atol=1e-6)
    assert np.abs(plans[0] - plans[2]).max() > change


def test_move_weight_smooths_the_plan():
    y = VanHentenPlant().output(np.array([0.05, 1e-3, 14.0, 0.009]))
    measurement = Measurement(0, y, np.array([0.3, 1.0, 40.0]))
    forecast = WEATHER.forecast(40, 12)
    roughness = []
    for weight in (0.0, 10.0):
        config = MPCConfig(horizon=12, move_weight=weight)
        mpc = EconomicMPC(VanHentenPrediction(), config)
        u, status = mpc.act(measurement, forecast)
        assert status.ok, status.reason
        roughness.append(float(np.sum(np.diff(mpc._plan / config.limits.upper[:, None]) ** 2)))
    assert roughness[1] < 0.5 * roughness[0], roughness


def test_warm_start_needs_fewer_iterations():
    mpc = EconomicMPC(VanHentenPrediction(), MPCConfig(horizon=24))
    trajectory = run_closed_loop(mpc, WEATHER, steps=12)
    assert trajectory.iterations[0] > np.median(trajectory.iterations[1:12])


@pytest.mark.parametrize('field, value', [
    ('horizon', 0), ('horizon', 2.5), ('q_y', -1.0), ('shooting', 'triple'),
    ('hessian', 'approximate'), ('max_wall_time_s', 0.0), ('tol', 0.0), ('move_weight', -1.0),
    ('qp_feasibility_tolerance', 0.0), ('rti_method', 'fast'),
    ('mu_init', 0.0), ('warm_start_push', -1.0), ('output_correction', 1.5),
    ('correction_mode', 'state'),
])
def test_bad_configuration_names_the_field(field, value):
    with pytest.raises(ConfigError, match=f'{field}={value!r}'):
        MPCConfig(**{field: value})


@pytest.mark.parametrize('tightening, message', [
    (BoundTightening(temp_c=(0.1, 5.0)),
     r'tightening.temp_c=\(0.1, 5.0\): margins below the narrowest temperature band \(5 °C\)'),
    (BoundTightening(rh_pct=(0.0, 40.0)), r'tightening.rh_pct=\(0.0, 40.0\)'),
    (BoundTightening(temp_c=(0.5, 3.0), temp_high_c=(2.0, 0.0)),
     r'tightening.temp_high_c=\(2.0, 0.0\): margins that with tightening.temp_c=\(0.5, 3.0\)'),
    (BoundTightening(co2_ppm=(0.0, 1000.0)), r'tightening.co2_ppm=\(0.0, 1000.0\)'),
])
def test_a_margin_as_wide_as_its_band_is_refused(tightening, message):
    with pytest.raises(ConfigError, match=message):
        MPCConfig(tightening=tightening)


@pytest.mark.parametrize('solver', ['rti', 'fatrop'])
def test_generated_code_is_refused_where_no_back_end_compiles(solver):
    with pytest.raises(ConfigError, match='generated_code=True'):
        MPCConfig(solver=solver, generated_code=True)   # sqpmethod, fatrop: their own


def test_the_direct_real_time_iteration_needs_the_gauss_newton_hessian():
    with pytest.raises(ConfigError, match="hessian='exact'"):
        MPCConfig(solver='rti', rti_method='direct', hessian='exact')
    MPCConfig(solver='ipopt', rti_method='direct', hessian='exact')   # IPOPT: no matter


def test_every_configuration_names_a_back_end_and_one_can_be_plugged_in():
    """The solvers are back-ends beside one formulation: each (solver, rti_method) has a
    builder, and a builder from outside drives the same MPC (here IPOPT with its calls
    counted, and a real-time iteration that never moves, which must fall back)."""
    from greenhouse_ros.control import nlp_solvers
    names = {nlp_solvers.backend_name(MPCConfig(
                 solver=solver, rti_method=method,
                 hessian='exact' if solver == 'fatrop' else 'gauss-newton'))
             for solver in SOLVERS for method in RTI_METHODS}
    assert names == set(nlp_solvers.BACKENDS)
    calls = []

    def counted_ipopt(ocp, config):
        solver = nlp_solvers.ipopt(ocp, config)
        inner = solver.function
        solver.function = type('Counted', (), {
            '__call__': lambda self, **a: calls.append(a) or inner(**a),
            'stats': lambda self: inner.stats()})()
        return solver

    y = VanHentenPlant().output(X0)
    forecast = WEATHER.forecast(0, 8)
    reference = EconomicMPC(VanHentenPrediction(), MPCConfig(horizon=8))
    plugged = EconomicMPC(VanHentenPrediction(), MPCConfig(horizon=8), backend=counted_ipopt)
    u_ref, _ = reference.act(Measurement(0, y, np.zeros(3)), forecast)
    u, status = plugged.act(Measurement(0, y, np.zeros(3)), forecast)
    assert status.ok and len(calls) == 1
    np.testing.assert_array_equal(u, u_ref)

    def standing_still(ocp, config):
        still = type('Still', (), {
            '__call__': lambda self, **a: {'x': a['x0'], 'lam_x': a['x0'] * 0,
                                           'lam_g': np.zeros(ocp.g.numel())},
            'stats': lambda self: {'return_status': 'Maximum_Iterations_Exceeded',
                                   'iter_count': 1}})()
        return nlp_solvers.NLPSolver('still', still, nlp_solvers.RTI_SUCCESS, real_time=True)

    mpc = EconomicMPC(VanHentenPrediction(), MPCConfig(horizon=8), backend=standing_still)
    u, status = mpc.act(Measurement(0, y, np.zeros(3)), forecast)
    assert not status.ok and status.reason == nlp_solvers.RTI_NO_STEP
    assert status.fallback == 'hold' and np.array_equal(u, np.zeros(3))


@pytest.mark.parametrize('objective', ['sum', 'terminal'])
def test_the_dry_weight_objective_is_the_sum_or_the_weighted_end(objective):
    """f of the OCP by hand: the paper's sum over the stages, or (N + 1) / 2 times the end."""
    import casadi as ca

    from greenhouse_ros.control.ocp import EconomicOCP, NS
    n = 4
    config = MPCConfig(horizon=n, shooting='single', dry_weight_objective=objective)
    ocp = EconomicOCP(VanHentenPrediction(), config)
    z0 = np.asarray(X0, dtype=float)
    w = np.full((3, n), 0.5)
    d = WEATHER.forecast(0, n)
    y1_now = VanHentenPlant().output(X0)[0]
    x = np.r_[w.T.ravel(), np.zeros(NS * n)]
    p = np.r_[z0, d.ravel(), y1_now]
    f = float(ca.Function('f', [ocp.x, ocp.p], [ocp.f])(x, p))
    u = w * ocp.u_max[:, None]
    _, y = ocp.rollout(z0, u, d.T)
    y1 = np.asarray(y)[0]
    growth = np.sum(y1 - y1_now) if objective == 'sum' else (n + 1) / 2 * (y1[-1] - y1_now)
    costs = np.dot(config.q_u, u.sum(axis=1))
    scale = n * float(np.dot(config.q_u, ocp.u_max))
    assert f == pytest.approx((-config.q_y * growth + costs) / scale, rel=1e-12)


class _HumidityLow(VanHentenPrediction):
    """The plant's model with RH predicted `offset` % too low: a known, constant error."""

    def __init__(self, offset: float):
        super().__init__()
        import casadi as ca
        z, u, d = ca.SX.sym('z', 4), ca.SX.sym('u', 3), ca.SX.sym('d', 4)
        z_next, y_next = super().transition(z, u, d)
        self._low = ca.Function('humidity_low', [z, u, d],
                                [z_next, y_next - ca.DM([0, 0, 0, offset])])

    @property
    def transition(self):
        return self._low


def test_the_output_correction_of_the_exact_model_stays_zero():
    mpc = EconomicMPC(VanHentenPrediction(), MPCConfig(horizon=8, output_correction=1.0))
    trajectory = run_closed_loop(mpc, WEATHER, steps=12, forecast_steps=8)
    assert all(trajectory.ok[:-1])
    assert np.abs(mpc.output_bias).max() < 1e-8, mpc.output_bias


def test_the_output_correction_learns_a_constant_error_and_plans_as_the_moved_bound_does():
    """A model 2 % RH low: gain 0.5 halves the unlearned error each step; once learned, its
    plan from a humid night is the exact model's, where uncorrected it plans as the exact
    model would with an RH maximum 2 % higher."""
    offset, humid = 2.0, np.array([0.05, 1e-3, 10.2, 0.0095])
    corrected = EconomicMPC(_HumidityLow(offset), MPCConfig(horizon=12, output_correction=0.5))
    plant = VanHentenPlant()
    u, x = np.array([0.0, 0.5, 60.0]), humid
    for k in range(12):   # the corrector learns from the plant's answers
        u, status = corrected.act(Measurement(k, plant.output(x), u), WEATHER.forecast(k, 12))
        assert status.ok, status.reason
        np.testing.assert_allclose(corrected.output_bias[3], offset * (1 - 0.5 ** k),
                                   atol=1e-9)
        x, _ = plant.step(x, u, WEATHER.d[k])
    np.testing.assert_allclose(corrected.output_bias[:3], 0.0, atol=1e-9)
    corrected.reset()   # a new season forgets the error ...
    assert not corrected.output_bias.any()
    corrected.output_bias[3] = offset   # ... here set as if exactly learned, to compare plans
    measurement = Measurement(0, plant.output(humid), np.array([0.0, 0.5, 60.0]))
    forecast = WEATHER.forecast(0, 12)
    plans = []
    for mpc in (corrected, EconomicMPC(VanHentenPrediction(), MPCConfig(horizon=12)),
                EconomicMPC(_HumidityLow(offset), MPCConfig(horizon=12)),
                EconomicMPC(VanHentenPrediction(),
                            MPCConfig(horizon=12, bounds=OutputBounds(rh_max_pct=87.0)))):
        mpc._last_start = None   # a plan from this start, with the bias as it is
        _, status = mpc.act(measurement, forecast)
        assert status.ok, status.reason
        plans.append(mpc._plan.copy())
    np.testing.assert_allclose(plans[0], plans[1], atol=1e-4)   # to IPOPT's tolerance
    np.testing.assert_allclose(plans[2], plans[3], atol=1e-4)
    assert np.abs(plans[0] - plans[2]).max() > 1.0   # and the correction does change the plan


@pytest.mark.parametrize('at_night', [True, False])
def test_the_tmax_margin_can_spare_the_night(at_night):
    """Stage j's planned Tmax is the SPEC's minus the margin, by day always and by night
    only with temp_high_at_night (by the forecast radiation at y(k+j))."""
    from greenhouse_ros.control.ocp import EconomicOCP, SOFT_ROWS
    n = 6
    tightening = BoundTightening(temp_high_c=(0.3, 0.3), temp_high_at_night=at_night)
    ocp = EconomicOCP(VanHentenPrediction(), MPCConfig(horizon=n, tightening=tightening))
    d_fc = WEATHER.forecast(0, n).copy()
    # radiation of d(k..k+5): y(k+1..k+6) falls in night, night, day, day, night, night
    d_fc[:, 0] = [0.0, 0.0, 0.0, 200.0, 200.0, 0.0]
    arguments = ocp.arguments(np.asarray(X0, float), d_fc, VanHentenPlant().output(X0),
                              np.zeros(3), d_fc[:, 0] < NIGHT_RADIATION, None)
    offset, rows = ocp.g_blocks['soft']
    soft = arguments['ubg'][offset:offset + rows * n].reshape(n, rows)
    row = [name for name, *_ in SOFT_ROWS].index('temp_high')
    planned_tmax = soft[:, row] * 5.0   # the row's normalising range
    night_margin = 0.3 if at_night else 0.0
    np.testing.assert_allclose(planned_tmax, [15 - night_margin, 15 - night_margin, 20 - 0.3,
                                              20 - 0.3, 15 - night_margin, 15 - night_margin])
