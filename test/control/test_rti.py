"""The direct real-time iteration (control/rti.py) takes sqpmethod's step, with one Jacobian."""

from dataclasses import replace

import numpy as np
import pytest

from greenhouse_ros.closed_loop import run_closed_loop
from greenhouse_ros.control import (economic_mpc, EconomicMPC, Measurement, MPCConfig,
                                    nlp_solvers, VanHentenPrediction)
from greenhouse_ros.plant import VanHentenPlant
from greenhouse_ros.plant.plant import ACTUATOR_MAX
from greenhouse_ros.wiring import make_weather, NEURAL_MPC

HORIZON = 6


@pytest.fixture(scope='module')
def weather():
    return make_weather('synthetic', days=0.5)


def _prediction(name):
    if name == 'van_henten':
        return VanHentenPrediction()
    from greenhouse_ros.learning.default_models import load_default
    from greenhouse_ros.learning.neural_prediction import NeuralPrediction
    return NeuralPrediction(load_default(name))


def _run(name, method, weather, steps, **settings):
    config = replace(NEURAL_MPC, horizon=HORIZON, max_wall_time_s=60.0, rti_method=method,
                     expand=name == 'van_henten', **settings)
    mpc = EconomicMPC(_prediction(name), config)
    calls = []
    solver = mpc.solver.function
    original = solver.__call__

    def counted(**arguments):
        result = original(**arguments)
        calls.append(solver.stats())
        return result
    mpc.solver.function = type('Counted', (), {'__call__': lambda self, **a: counted(**a),
                                               'stats': lambda self: solver.stats()})()
    trajectory = run_closed_loop(mpc, weather, steps=steps, forecast_steps=HORIZON)
    return trajectory, calls


@pytest.mark.parametrize('name', ['van_henten', 'gru'])
@pytest.mark.parametrize('line_search_steps', [3, 0])
def test_direct_rti_follows_sqpmethod_step_for_step(name, line_search_steps, weather):
    """The same closed loop, cold start (ten iterations) included, to rounding. sqpmethod's
    convergence test is off (tol 1e-12): at NEURAL_MPC's 1e-4 it stops at a point that meets
    the tolerance, where the direct iteration takes every iteration it is given, and on the
    flat problem of the GRU default of 2026-12-21 (`gru_dw_relative`) those further steps
    still move an input by up to 5e-4 on the first sample, so the two loops part by 7e-3
    within 24 steps (with `gru_input_weighted` by 1e-7; both measured once, with this test at
    tol 1e-4). The step itself is what is compared here."""
    runs = {method: _run(name, method, weather, 24, line_search_steps=line_search_steps,
                         tol=1e-12)
            for method in ('sqpmethod', 'direct')}
    (a, calls_a), (b, calls_b) = runs['sqpmethod'], runs['direct']
    assert np.all(a.ok[:-1]) and np.all(b.ok[:-1])
    assert np.max(np.abs(a.u[:-1] - b.u[:-1])) < 1e-6
    assert np.max(np.abs(a.y - b.y)) < 1e-6
    # ... with one constraint Jacobian per iteration where sqpmethod needs two
    warm_a, warm_b = calls_a[-1], calls_b[-1]
    assert warm_a['n_call_nlp_jac_fg'] == 2 and warm_b['n_call_nlp_jac_fg'] == 1
    assert warm_b['iter_count'] == 1 and warm_b['return_status'] in economic_mpc.RTI_SUCCESS
    assert 0 <= warm_b['line_search_unmet'] <= 1   # counted, not taken on the solver's word


def test_a_failed_qp_is_a_failure_that_says_so(weather, monkeypatch):
    # sqpmethod hides a failed QP behind its iteration limit (the MPC's "no step" check);
    # the direct iteration stops at the failure and names it.
    monkeypatch.setitem(nlp_solvers._QUIET_QP, 'qrqp',
                        {**nlp_solvers._QUIET_QP['qrqp'], 'max_iter': 0})
    trajectory, calls = _run('van_henten', 'direct', weather, 2, qp_solver='qrqp')
    assert not trajectory.ok[0] and trajectory.status[0].startswith('QP failed: ')
    assert calls[0]['iter_count'] == 0 and not calls[0]['success']


@pytest.mark.parametrize('qp_solver', ['piqp', 'highs', 'qrqp'])
def test_every_qp_solver_converges_to_ipopts_first_move(qp_solver, weather):
    """On a fixed problem, the real-time iteration run to convergence with each QP solver
    takes IPOPT's first move (the QP solver changes the steps, not the optimum). The van
    Henten model: IPOPT with a network's exact Hessian takes minutes."""
    name = 'van_henten'
    k, y = 40, VanHentenPlant().output(np.array([0.0035, 0.001, 15.0, 0.008]))

    def first_move(config):
        mpc = EconomicMPC(_prediction(name), config)
        u, status = mpc.act(Measurement(k, y, np.zeros(3)), weather.forecast(k, HORIZON))
        assert status.ok, status.reason
        return u
    exact = first_move(MPCConfig(horizon=HORIZON, tol=1e-10, max_wall_time_s=60.0))
    rti = first_move(replace(NEURAL_MPC, horizon=HORIZON, max_wall_time_s=60.0,
                             qp_solver=qp_solver, sqp_iterations=40,
                             tightening=MPCConfig().tightening, expand=True))
    assert np.max(np.abs(rti - exact) / ACTUATOR_MAX) < 1e-5, (rti, exact)
