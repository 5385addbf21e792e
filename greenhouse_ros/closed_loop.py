"""In-process closed loop (no ROS): weather + van Henten plant + any Controller -> Trajectory.

The ROS graph runs the same steps through its nodes; both produce the same Trajectory.
Row k of a trajectory holds d(k), the u(k) applied over [k, k+1), x(k) and y(k) (SPEC §8); a
season of N control steps has N + 1 rows, the last one with the final state and no input.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.control.base import Controller, Measurement
from greenhouse_ros.errors import ContractError
from greenhouse_ros.plant.names import DISTURBANCE_NAMES, INPUT_NAMES, OUTPUT_NAMES, STATE_NAMES
from greenhouse_ros.plant.plant import VanHentenPlant, X0
from greenhouse_ros.weather.weather import Weather

CSV_COLUMNS = ('step', 'time_s', *DISTURBANCE_NAMES, *INPUT_NAMES, *STATE_NAMES, *OUTPUT_NAMES)
"""Header of trajectory.csv (SPEC §8), a public interface."""


@dataclass
class Trajectory:
    """A closed-loop run: arrays with one row per step, (N + 1) rows for N control steps.

    Attributes:
        d: disturbances (N+1, 4) [W m-2, kg m-3, °C, kg m-3].
        u: inputs (N+1, 3) [mg m-2 s-1, mm s-1, W m-2]; the last row is NaN.
        x: states (N+1, 4) [kg m-2, kg m-3, °C, kg m-3].
        y: outputs (N+1, 4) [g m-2, ppm, °C, %].
        solve_time_s: controller time per step (N+1,) [s]; NaN where unknown.
        iterations: solver iterations per step (N+1,).
        status: the controller's reason per step ('' on the last row).
        ok: whether the controller's own decision was applied (N+1,).
        clamped: state components the plant clamped, per step ('' when none).
    """

    d: NDArray[np.float64]
    u: NDArray[np.float64]
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    solve_time_s: NDArray[np.float64]
    iterations: NDArray[np.int64]
    status: list[str]
    ok: NDArray[np.bool_]
    clamped: list[str]
    controller: str = ''
    scenario: str = ''
    start: datetime | None = None
    step_s: float = 900.0
    meta: dict[str, object] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.y.shape[0])

    @property
    def steps(self) -> int:
        """Number of control steps N."""
        return len(self) - 1

    def write_csv(self, path: str | Path) -> None:
        """trajectory.csv with the header CSV_COLUMNS (SPEC §8); the last row's u is empty."""
        with Path(path).open('w', newline='') as f:
            writer = csv.writer(f)
            writer.writerow(CSV_COLUMNS)
            for k in range(len(self)):
                values = [*self.d[k], *self.u[k], *self.x[k], *self.y[k]]
                writer.writerow([k, f'{k * self.step_s:.1f}',
                                 *('' if not np.isfinite(v) else repr(float(v)) for v in values)])

    @classmethod
    def read_csv(cls, path: str | Path, *, controller: str = '', scenario: str = '') -> Trajectory:
        """Read a trajectory.csv written by any version with the SPEC §8 header."""
        with Path(path).open(newline='') as f:
            reader = csv.reader(f)
            header = tuple(next(reader, ()))
            if header[:len(CSV_COLUMNS)] != CSV_COLUMNS:
                raise ContractError(f'{path}:1: header {header!r} is not {CSV_COLUMNS!r}')
            rows = [[float(v) if v else np.nan for v in r[:len(CSV_COLUMNS)]] for r in reader]
        a = np.array(rows, dtype=float).reshape(-1, len(CSV_COLUMNS))
        n = a.shape[0]
        return cls(d=a[:, 2:6], u=a[:, 6:9], x=a[:, 9:13], y=a[:, 13:17],
                   solve_time_s=np.full(n, np.nan), iterations=np.zeros(n, dtype=int),
                   status=[''] * n, ok=np.ones(n, dtype=bool), clamped=[''] * n,
                   controller=controller, scenario=scenario,
                   step_s=float(a[1, 1] - a[0, 1]) if n > 1 else 900.0)


def run_closed_loop(controller: Controller, weather: Weather, *,
                    plant: VanHentenPlant | None = None,
                    x0: NDArray[np.float64] = X0,
                    u0: NDArray[np.float64] | None = None,
                    steps: int | None = None,
                    forecast_steps: int = 24,
                    scenario: str = '',
                    progress: Callable[[int], None] | None = None) -> Trajectory:
    """Run `steps` control steps (default: one per weather row) and record everything.

    Args:
        controller: anything with act(measurement, forecast) -> (u, status).
        weather: the disturbances; the controller gets a perfect forecast of `forecast_steps`.
        plant: the simulator (default: van Henten with SPEC parameters).
        x0: initial state (4,); u0: input in force before step 0 (3,), default zeros.
        progress: called with the number of steps done, after each step.
    """
    plant = plant or VanHentenPlant()
    n = len(weather) if steps is None else int(steps)
    x = np.empty((n + 1, 4))
    u = np.full((n + 1, 3), np.nan)
    d = weather.forecast(0, n + 1)
    y = np.empty((n + 1, 4))
    solve_time = np.full(n + 1, np.nan)
    iterations = np.zeros(n + 1, dtype=np.int64)
    ok = np.ones(n + 1, dtype=bool)
    status, clamped = [''] * (n + 1), [''] * (n + 1)
    x[0] = x0
    u_applied = np.zeros(3) if u0 is None else np.asarray(u0, float)
    for k in range(n):
        y[k] = plant.output(x[k])
        measurement = Measurement(k, y[k], u_applied)
        requested, st = controller.act(measurement, weather.forecast(k, forecast_steps))
        u[k], _ = plant.saturate(requested)
        solve_time[k], iterations[k], ok[k], status[k] = (st.solve_time_s, st.iterations, st.ok,
                                                          st.reason)
        x[k + 1], report = plant.step(x[k], u[k], d[k])
        clamped[k] = ' '.join(report.clamped)
        u_applied = u[k]
        if progress is not None:
            progress(k + 1)
    y[n] = plant.output(x[n])
    return Trajectory(d=d, u=u, x=x, y=y, solve_time_s=solve_time, iterations=iterations,
                      status=status, ok=ok, clamped=clamped,
                      controller=getattr(controller, 'name', type(controller).__name__),
                      scenario=scenario, start=weather.start, step_s=weather.step_s)
