"""The OCP reordered stage by stage, and fatrop on it, against the OCP and IPOPT."""

from datetime import datetime

import casadi as ca
import numpy as np
import pytest

from greenhouse_ros.closed_loop import run_closed_loop
from greenhouse_ros.control import EconomicMPC, Measurement, MPCConfig, VanHentenPrediction
from greenhouse_ros.control.ocp import EconomicOCP
from greenhouse_ros.control.prediction import History
from greenhouse_ros.control.stage_wise import StageWiseProblem
from greenhouse_ros.errors import ConfigError
from greenhouse_ros.plant import VanHentenPlant
from greenhouse_ros.weather import NIGHT_RADIATION, synthetic_weather

WEATHER = synthetic_weather(start=datetime(2014, 2, 9), days=1)
HORIZON = 12


def ocp_arguments(ocp: EconomicOCP, step: int, rng: np.random.Generator):
    """The OCP's arguments for a state of this plant, with a random start inside the box."""
    y = VanHentenPlant().output(np.array([0.05, 1e-3, 14.0, 0.009]))
    u_prev = np.array([0.3, 1.0, 40.0])
    z0 = ocp.prediction.initial_condition(History(y[None], u_prev[None],
                                                  WEATHER.d[step:step + 1]))
    forecast = WEATHER.forecast(step, HORIZON)
    arguments = ocp.arguments(z0, forecast, y, u_prev, forecast[:, 0] < NIGHT_RADIATION, None)
    arguments['x0'] = np.clip(arguments['x0'] + rng.normal(0, 0.05, arguments['x0'].size),
                              arguments['lbx'], arguments['ubx'])
    return arguments


def test_the_stage_wise_problem_is_the_ocp_reordered():
    """Objective and every OCP constraint row equal at a start mapped across; the added rows
    (previous input as a state) hold at the mapped start; a solution maps back unchanged."""
    ocp = EconomicOCP(VanHentenPrediction(), MPCConfig(horizon=HORIZON))
    problem = StageWiseProblem(ocp)
    s = problem.structure
    assert (s.horizon, s.nx[:2], s.nu[:1], s.nu[-1]) == (HORIZON, [0, 7], [8], 0)
    assert sum(s.nx) + sum(s.nu) == problem.nlp['x'].numel() == ocp.x.numel() + 3 * HORIZON
    old = ca.Function('old', [ocp.x, ocp.p], [ocp.f, ocp.g])
    new = ca.Function('new', [problem.nlp['x'], problem.nlp['p']],
                      [problem.nlp['f'], problem.nlp['g']])
    rng = np.random.default_rng(3)
    for step in (0, 40):   # a night and a day window
        arguments = ocp_arguments(ocp, step, rng)
        mapped = problem.arguments(arguments)
        f_old, g_old = (np.asarray(v).ravel() for v in old(arguments['x0'], arguments['p']))
        f_new, g_new = (np.asarray(v).ravel() for v in new(mapped['x0'], mapped['p']))
        np.testing.assert_allclose(f_new, f_old, rtol=1e-12)
        kept = problem._row_source >= 0
        np.testing.assert_allclose(g_new[kept], problem._row_sign[kept]
                                   * g_old[problem._row_source[kept]], rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(g_new[~kept], 0.0)   # w(k+j) carried without change
        # Bounds follow their rows: what holds in one order holds in the other.
        inside_old = (arguments['lbg'] - 1e-12 <= g_old) & (g_old <= arguments['ubg'] + 1e-12)
        inside_new = (mapped['lbg'] - 1e-12 <= g_new) & (g_new <= mapped['ubg'] + 1e-12)
        np.testing.assert_array_equal(inside_new[kept], inside_old[problem._row_source[kept]])
        back = problem.solution({'x': mapped['x0'], 'lam_x': mapped['x0'] * 2,
                                 'lam_g': g_new, 'f': f_new})
        np.testing.assert_array_equal(back['x'], arguments['x0'])
        np.testing.assert_array_equal(back['lam_x'], 2 * arguments['x0'])
        np.testing.assert_allclose(back['lam_g'], g_old, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize('step', [0, 40])
def test_fatrops_first_move_equals_ipopts(step):
    """The issue's check of every solver variant: the same first move on a fixed problem
    (a cold start, night and day), to 1e-3 of each actuator's range."""
    y = VanHentenPlant().output(np.array([0.05, 1e-3, 14.0, 0.009]))
    measurement = Measurement(0, y, np.array([0.3, 1.0, 40.0]))
    forecast = WEATHER.forecast(step, HORIZON)
    moves = []
    for solver in ('ipopt', 'fatrop'):
        mpc = EconomicMPC(VanHentenPrediction(), MPCConfig(horizon=HORIZON, solver=solver))
        u, status = mpc.act(measurement, forecast)
        assert status.ok, (solver, status.reason)
        moves.append(u / mpc.config.limits.upper)
    assert np.abs(moves[0] - moves[1]).max() < 1e-3, moves


def test_fatrop_closes_the_loop_within_the_limits():
    mpc = EconomicMPC(VanHentenPrediction(), MPCConfig(horizon=HORIZON, solver='fatrop'))
    trajectory = run_closed_loop(mpc, WEATHER, steps=16, forecast_steps=HORIZON)
    assert np.mean(trajectory.ok[:-1]) >= 0.75, set(trajectory.status)
    u_prev = np.zeros(3)
    for k in range(trajectory.steps):
        night = trajectory.d[k, 0] < NIGHT_RADIATION
        assert mpc.config.limits.admissible(trajectory.u[k], u_prev, night), k
        u_prev = trajectory.u[k]


@pytest.mark.parametrize('field, value', [('hessian', 'gauss-newton'), ('shooting', 'single'),
                                          ('move_weight', 0.1)])
def test_fatrop_refuses_what_breaks_the_stage_structure(field, value):
    with pytest.raises(ConfigError, match=f"{field}={value!r}.*solver='fatrop'"):
        MPCConfig(solver='fatrop', **{field: value})
