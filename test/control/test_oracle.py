"""The oracle: the whole scenario as one optimal-control problem, the upper bound of EPI."""

from datetime import datetime

import numpy as np
import pytest

from greenhouse_ros.closed_loop import run_closed_loop
from greenhouse_ros.control import InputLimits
from greenhouse_ros.control.oracle import OracleConfig, OracleController, solve_oracle
from greenhouse_ros.errors import ConfigError
from greenhouse_ros.plant.plant import X0
from greenhouse_ros.scores import score
from greenhouse_ros.weather import NIGHT_RADIATION, synthetic_weather
from greenhouse_ros.wiring import make_controller


@pytest.fixture(scope='module')
def two_days():
    return synthetic_weather(start=datetime(2014, 3, 1), days=2.0)


@pytest.fixture(scope='module')
def oracle_run(two_days):
    oracle = OracleController(two_days)
    return oracle, run_closed_loop(oracle, two_days)


def test_oracle_epi_is_at_least_the_mpcs_and_the_thermostats(two_days, oracle_run):
    oracle, trajectory = oracle_run
    assert oracle.plan is not None and oracle.plan.ok, oracle.plan.reasons
    ours = score(trajectory)
    mpc = score(run_closed_loop(make_controller('mpc'), two_days))
    rule = score(run_closed_loop(make_controller('rule'), two_days))
    assert ours.epi_hfl_m2 >= mpc.epi_hfl_m2 > rule.epi_hfl_m2
    # ... under the same bounds: no more violations than the MPC's.
    for key in ('temp_violation_pct', 'hum_violation_pct', 'temp_high_violation_pct',
                'co2_high_violation_pct'):
        assert getattr(ours, key) <= getattr(mpc, key) + 1e-9, key


def test_oracle_plan_keeps_the_input_limits_and_is_what_the_plant_does(two_days, oracle_run):
    oracle, trajectory = oracle_run
    u = trajectory.u[:-1]
    limits = InputLimits()
    previous = np.vstack([np.zeros(3), u[:-1]])
    night = two_days.d[:, 0] < NIGHT_RADIATION
    for k in range(len(u)):
        assert limits.admissible(u[k], previous[k], bool(night[k]), tol=1e-6), k
    assert np.all(u[night, 0] == 0.0)
    # The plan was made with the plant's own model: the loop's states are the plan's.
    np.testing.assert_allclose(trajectory.x, oracle.plan.x, rtol=1e-12, atol=1e-15)
    assert trajectory.ok.all() and trajectory.solve_time_s[0] > 0


def test_windows_come_close_to_the_whole_problem(two_days, oracle_run):
    whole = oracle_run[0].plan
    windowed = solve_oracle(two_days, X0, np.zeros(3),
                            OracleConfig(window_days=1.0, overlap_days=0.5))
    assert len(windowed.reasons) == 2 and windowed.ok
    assert windowed.u.shape == whole.u.shape and windowed.x.shape == whole.x.shape
    # Less lookahead costs a little at most: the final dry weight within 0.5 %.
    assert windowed.x[-1, 0] == pytest.approx(whole.x[-1, 0], rel=5e-3)


def test_oracle_needs_the_whole_weather_and_is_not_a_graph_controller():
    with pytest.raises(ConfigError, match="controller='oracle'"):
        make_controller('oracle')
    from greenhouse_ros.wiring import CONTROLLERS
    assert 'oracle' not in CONTROLLERS
    with pytest.raises(ConfigError, match='window_days'):
        OracleConfig(window_days=-1.0)
