"""The in-process closed loop and trajectory.csv (SPEC §8)."""

from datetime import datetime

import numpy as np
import pytest

from greenhouse_ros.closed_loop import CSV_COLUMNS, run_closed_loop, Trajectory
from greenhouse_ros.control import ControlStatus, Measurement
from greenhouse_ros.errors import ContractError
from greenhouse_ros.plant import VanHentenPlant, X0
from greenhouse_ros.weather import synthetic_weather

WEATHER = synthetic_weather(start=datetime(2014, 5, 1), days=1)


class Recorder:
    """A controller that applies a fixed input and remembers what it was shown."""

    name = 'recorder'

    def __init__(self, u):
        self.u, self.seen = np.asarray(u, float), []

    def act(self, measurement: Measurement, forecast):
        self.seen.append((measurement, forecast))
        return self.u, ControlStatus(True, 0.001, 3, 'fixed')


def test_rows_follow_the_plant_and_the_controller_sees_measurements_and_forecasts():
    controller = Recorder([0.5, 1.0, 20.0])
    trajectory = run_closed_loop(controller, WEATHER, forecast_steps=6)
    n = len(WEATHER)
    assert trajectory.steps == n and len(trajectory) == n + 1
    assert np.isnan(trajectory.u[-1]).all() and np.all(trajectory.u[:-1] == controller.u)
    plant, x = VanHentenPlant(), X0
    for k in (0, 1, 2):
        np.testing.assert_array_equal(trajectory.x[k], x)
        np.testing.assert_array_equal(controller.seen[k][0].y, plant.output(x))
        x, _ = plant.step(x, controller.u, WEATHER.d[k])
    assert controller.seen[0][0].u_applied.tolist() == [0, 0, 0]
    assert controller.seen[1][0].u_applied.tolist() == controller.u.tolist()
    np.testing.assert_array_equal(controller.seen[5][1], WEATHER.forecast(5, 6))
    np.testing.assert_array_equal(trajectory.d[:n], WEATHER.d)
    assert trajectory.iterations[0] == 3 and trajectory.status[0] == 'fixed'


def test_csv_header_is_the_public_interface_and_round_trips(tmp_path):
    assert ','.join(CSV_COLUMNS) == ('step,time_s,d_rad,d_co2,d_temp,d_hum,u_co2,u_vent,u_heat,'
                                     'x_dw,x_co2,x_temp,x_hum,y_dw,y_co2,y_temp,y_rh')
    trajectory = run_closed_loop(Recorder([0.1, 2.0, 30.0]), WEATHER, steps=10)
    path = tmp_path / 'trajectory.csv'
    trajectory.write_csv(path)
    lines = path.read_text().splitlines()
    assert len(lines) == 12 and lines[-1].split(',')[6:9] == ['', '', '']
    assert lines[2].split(',')[:2] == ['1', '900.0']
    back = Trajectory.read_csv(path)
    for name in ('d', 'x', 'y'):
        np.testing.assert_array_equal(getattr(back, name), getattr(trajectory, name))
    np.testing.assert_array_equal(back.u[:-1], trajectory.u[:-1])


def test_csv_with_a_foreign_header_is_rejected(tmp_path):
    path = tmp_path / 'trajectory.csv'
    path.write_text('a,b,c\n1,2,3\n')
    with pytest.raises(ContractError, match=':1: header'):
        Trajectory.read_csv(path)
