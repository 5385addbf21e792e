"""Scores of a closed-loop run (SPEC §6): the paper's Table 5 columns and a few more.

All rates are over the N + 1 rows of a trajectory (every measured step); input sums are over
the N applied inputs (the last row has none).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.closed_loop import Trajectory
from greenhouse_ros.control.constraints import OutputBounds
from greenhouse_ros.control.economics import C_CO2, C_HEAT, C_PRI1, C_PRI2
from greenhouse_ros.weather.weather import NIGHT_RADIATION

# The paper's violation thresholds (SPEC §6): lower temperature bounds only, RH above 85 %.
NIGHT_TEMP_MIN_C = 10.0
DAY_TEMP_MIN_C = 15.0
RH_MAX_PCT = 85.0


@dataclass(frozen=True)
class Scores:
    """One run's scores; field names are the keys of scores.json (SPEC §8)."""

    temp_violation_pct: float
    """Steps below the night (10 °C) or day (15 °C) minimum temperature [%]."""
    night_temp_dev_C: float
    """Mean (10 - y3) over night violations [°C] (0 without any)."""
    day_temp_dev_C: float
    """Mean (15 - y3) over day violations [°C] (0 without any)."""
    hum_violation_pct: float
    """Steps with RH above 85 % [%]."""
    hum_dev_pct: float
    """Mean (RH - 85) over humidity violations [% RH]."""
    epi_hfl_m2: float
    """Economic performance index: crop revenue minus heating and CO2 costs [Hfl m-2]."""
    dry_matter_g_m2: float
    """Final crop dry weight [g m-2]."""
    heating_kwh_m2: float
    """Heating energy [kWh m-2]."""
    co2_kg_m2: float
    """CO2 injected [kg m-2]."""
    temp_high_violation_pct: float
    """Steps above the upper temperature bound (15 °C night, 20 °C day) [%]."""
    co2_high_violation_pct: float
    """Steps with CO2 above 1000 ppm [%]."""
    solve_time_median_ms: float
    """Median controller time per step [ms]."""
    solve_time_p95_ms: float
    """95th percentile of the controller time per step [ms]."""
    solve_time_total_s: float
    """Controller time over the run [s]."""
    fallback_pct: float
    """Steps where the controller applied a fallback instead of its own decision [%]."""
    steps: int
    """Control steps N."""
    controller: str
    scenario: str

    def as_dict(self) -> dict[str, float | int | str]:
        return asdict(self)


def _mean_or_zero(values: NDArray[np.float64]) -> float:
    return float(values.mean()) if values.size else 0.0


def temperature_violations(d: NDArray[np.float64], y: NDArray[np.float64]
                           ) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Rows below the night and below the day minimum temperature (d, y: one row per step)."""
    night, temp = d[:, 0] < NIGHT_RADIATION, y[:, 2]
    return night & (temp < NIGHT_TEMP_MIN_C), ~night & (temp < DAY_TEMP_MIN_C)


def humidity_violations(y: NDArray[np.float64]) -> NDArray[np.bool_]:
    return y[:, 3] > RH_MAX_PCT


def epi(dry_matter_g_m2: float, heat_w_m2_sum: float, co2_mg_m2_s_sum: float,
        step_s: float) -> float:
    """EPI [Hfl m-2] from the final dry weight and the inputs summed over the steps."""
    return (C_PRI1 + C_PRI2 * dry_matter_g_m2 * 1e-3
            - step_s * (C_HEAT * heat_w_m2_sum + C_CO2 * 1e-6 * co2_mg_m2_s_sum))


@dataclass
class RunningScores:
    """The running metrics of a run fed one row at a time, in constant time per row (the
    recorder's /greenhouse/metrics over a season), equal to score() of the rows so far."""

    step_s: float = 900.0
    rows: int = 0
    temp_violations: int = 0
    hum_violations: int = 0
    heat_w_m2_sum: float = 0.0
    co2_mg_m2_s_sum: float = 0.0
    dry_matter_g_m2: float = float('nan')

    def add(self, d: NDArray[np.float64], y: NDArray[np.float64],
            u_before: NDArray[np.float64] | None) -> None:
        """Row k: d(k), y(k), and the input applied over [k-1, k) (None for row 0)."""
        night_viol, day_viol = temperature_violations(d[None, :], y[None, :])
        self.temp_violations += int(night_viol[0] or day_viol[0])
        self.hum_violations += int(humidity_violations(y[None, :])[0])
        if u_before is not None:
            u = np.nan_to_num(u_before)
            self.heat_w_m2_sum += float(u[2])
            self.co2_mg_m2_s_sum += float(u[0])
        self.dry_matter_g_m2 = float(y[0])
        self.rows += 1

    def metrics(self) -> dict[str, float]:
        """The fields of /greenhouse/metrics but rejected_messages (SPEC §6 units)."""
        h, n = self.step_s, max(self.rows, 1)
        return {'temp_violation_pct': 100.0 * self.temp_violations / n,
                'hum_violation_pct': 100.0 * self.hum_violations / n,
                'epi_hfl_m2': epi(self.dry_matter_g_m2, self.heat_w_m2_sum,
                                  self.co2_mg_m2_s_sum, h),
                'dry_matter_g_m2': self.dry_matter_g_m2,
                'heating_kwh_m2': h * self.heat_w_m2_sum / 3.6e6,
                'co2_kg_m2': h * self.co2_mg_m2_s_sum * 1e-6}


def score(trajectory: Trajectory, *, step_s: float | None = None,
          bounds: OutputBounds = OutputBounds()) -> Scores:
    """Compute the Scores of a trajectory (SPEC §6)."""
    h = trajectory.step_s if step_s is None else step_s
    y, d = trajectory.y, trajectory.d
    u = trajectory.u[:trajectory.steps]
    n_rows = len(trajectory)
    temp, rh, co2 = y[:, 2], y[:, 3], y[:, 1]
    night_viol, day_viol = temperature_violations(d, y)
    hum_viol = humidity_violations(y)
    _, t_max = bounds.temperature(d[:, 0])
    u_heat, u_co2 = np.nan_to_num(u[:, 2]), np.nan_to_num(u[:, 0])
    dry_matter = float(y[-1, 0])
    times = trajectory.solve_time_s[:trajectory.steps]
    times = times[np.isfinite(times)]
    ok = trajectory.ok[:trajectory.steps]
    return Scores(
        temp_violation_pct=100.0 * float(np.mean(night_viol | day_viol)),
        night_temp_dev_C=_mean_or_zero(NIGHT_TEMP_MIN_C - temp[night_viol]),
        day_temp_dev_C=_mean_or_zero(DAY_TEMP_MIN_C - temp[day_viol]),
        hum_violation_pct=100.0 * float(np.mean(hum_viol)),
        hum_dev_pct=_mean_or_zero(rh[hum_viol] - RH_MAX_PCT),
        epi_hfl_m2=epi(dry_matter, float(np.sum(u_heat)), float(np.sum(u_co2)), h),
        dry_matter_g_m2=dry_matter,
        heating_kwh_m2=h * float(np.sum(u_heat)) / 3.6e6,
        co2_kg_m2=h * float(np.sum(u_co2)) * 1e-6,
        temp_high_violation_pct=100.0 * float(np.mean(temp > t_max)),
        co2_high_violation_pct=100.0 * float(np.mean(co2 > bounds.co2_max_ppm)),
        solve_time_median_ms=1e3 * float(np.median(times)) if times.size else float('nan'),
        solve_time_p95_ms=1e3 * float(np.percentile(times, 95)) if times.size else float('nan'),
        solve_time_total_s=float(np.sum(times)),
        fallback_pct=100.0 * float(np.mean(~ok)) if ok.size else 0.0,
        steps=trajectory.steps if n_rows else 0,
        controller=trajectory.controller,
        scenario=trajectory.scenario,
    )
