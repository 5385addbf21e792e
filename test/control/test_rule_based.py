"""The rule-based thermostat: reacts in the right direction and obeys the input limits."""

from datetime import datetime

import numpy as np

from greenhouse_ros.closed_loop import run_closed_loop
from greenhouse_ros.control import Measurement, RuleBasedController
from greenhouse_ros.weather import NIGHT_RADIATION, synthetic_weather

DAY = np.array([[300.0, 7.5e-4, 8.0, 0.006]])
NIGHT = np.array([[0.0, 7.5e-4, 8.0, 0.006]])
FULL = np.array([1.2, 7.5, 150.0])


def act(y, forecast, u_applied=FULL / 2):
    u, status = RuleBasedController().act(Measurement(0, np.array(y), u_applied), forecast)
    assert status.ok
    return u


def test_heats_when_cold_and_ventilates_when_hot():
    cold = act([10.0, 600.0, 8.0, 70.0], NIGHT)
    hot = act([10.0, 600.0, 24.0, 60.0], DAY)
    assert cold[2] > FULL[2] / 2 and cold[1] < FULL[1] / 2
    assert hot[1] > FULL[1] / 2 and hot[2] < FULL[2] / 2


def test_ventilates_and_heats_against_humidity():
    dry = act([10.0, 600.0, 16.0, 60.0], DAY, np.zeros(3))
    humid = act([10.0, 600.0, 16.0, 95.0], DAY, np.zeros(3))
    assert humid[1] > dry[1] and humid[2] > dry[2]


def test_doses_co2_by_day_only():
    assert act([10.0, 500.0, 17.0, 70.0], DAY, np.zeros(3))[0] > 0
    assert act([10.0, 500.0, 12.0, 70.0], NIGHT, np.zeros(3))[0] == 0


def test_closed_loop_keeps_limits_and_grows_a_crop():
    weather = synthetic_weather(start=datetime(2014, 4, 1), days=5)
    controller = RuleBasedController()
    trajectory = run_closed_loop(controller, weather)
    u_prev = np.zeros(3)
    for k in range(trajectory.steps):
        night = trajectory.d[k, 0] < NIGHT_RADIATION
        assert controller.config.limits.admissible(trajectory.u[k], u_prev, night), k
        u_prev = trajectory.u[k]
    assert trajectory.y[-1, 0] > 2 * trajectory.y[0, 0]
