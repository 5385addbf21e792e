"""A rule-based climate controller: heating and ventilation thermostats, daytime CO2 dosing.

The second baseline beside the MPC, and the safe rule of last resort. It obeys the same input
limits (box, rate, no CO2 at night) as the MPC.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import time

import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.control.base import ControlStatus, Measurement
from greenhouse_ros.control.constraints import InputLimits, OutputBounds
from greenhouse_ros.errors import require
from greenhouse_ros.weather.weather import NIGHT_RADIATION


@dataclass(frozen=True)
class RuleConfig:
    """Thermostat settings; set points sit a margin inside the MPC's bounds."""

    heat_margin_c: float = 1.0
    """Heating aims at Tmin + this margin [°C]."""
    heat_gain_w_m2_per_c: float = 60.0
    """Heating per °C below the heating set point [W m-2 °C-1]."""
    vent_margin_c: float = 1.0
    """Ventilation opens above Tmax - this margin [°C]."""
    vent_gain_mm_s_per_c: float = 3.0
    """Ventilation per °C above the ventilation set point [mm s-1 °C-1]."""
    rh_setpoint_pct: float = 80.0
    """Ventilation and heating act against humidity above this RH [%]."""
    vent_gain_mm_s_per_pct: float = 0.5
    """Ventilation per % RH above the set point [mm s-1 %-1]."""
    heat_gain_w_m2_per_pct: float = 5.0
    """Heating per % RH above the set point (dehumidification) [W m-2 %-1]."""
    co2_setpoint_ppm: float = 800.0
    """Daytime CO2 set point [ppm]."""
    co2_gain: float = 0.01
    """CO2 dosing per ppm below the set point [mg m-2 s-1 ppm-1]."""
    limits: InputLimits = field(default_factory=InputLimits)
    bounds: OutputBounds = field(default_factory=OutputBounds)

    def __post_init__(self) -> None:
        for name in ('heat_gain_w_m2_per_c', 'vent_gain_mm_s_per_c', 'vent_gain_mm_s_per_pct',
                     'heat_gain_w_m2_per_pct', 'co2_gain'):
            require(getattr(self, name) >= 0, name, getattr(self, name), '>= 0')


class RuleBasedController:
    """Proportional thermostats on measured temperature, humidity and CO2."""

    name = 'rule'

    def __init__(self, config: RuleConfig = RuleConfig()):
        self.config = config

    def desired(self, y: NDArray[np.float64], d_rad: float) -> NDArray[np.float64]:
        """The thermostat's wish (3,) before input limits, for y (4,) and radiation [W m-2]."""
        c = self.config
        t_min, t_max = (float(v) for v in c.bounds.temperature(np.array(d_rad)))
        temp, rh, co2 = y[2], y[3], y[1]
        humid = max(0.0, rh - c.rh_setpoint_pct)
        heat = c.heat_gain_w_m2_per_c * (t_min + c.heat_margin_c - temp)
        heat += c.heat_gain_w_m2_per_pct * humid
        vent = max(c.vent_gain_mm_s_per_c * (temp - (t_max - c.vent_margin_c)),
                   c.vent_gain_mm_s_per_pct * humid)
        dosing = c.co2_gain * (c.co2_setpoint_ppm - co2) if d_rad >= NIGHT_RADIATION else 0.0
        if vent > 0.2 * c.limits.u_max[1]:   # no dosing into an open greenhouse
            dosing = 0.0
        return np.array([dosing, vent, heat])

    def act(self, measurement: Measurement,
            forecast: NDArray[np.float64]) -> tuple[NDArray[np.float64], ControlStatus]:
        t0 = time.perf_counter()
        d_rad = float(forecast[0, 0])
        u = self.config.limits.project(self.desired(np.asarray(measurement.y), d_rad),
                                       np.asarray(measurement.u_applied, float),
                                       d_rad < NIGHT_RADIATION)
        return u, ControlStatus(True, time.perf_counter() - t0, 0, 'rule')
