"""Van Henten (1994) lettuce greenhouse equations (SPEC §1), written once for numpy and CasADi.

x: state (4,) [kg m-2, kg m-3, °C, kg m-3]; u: input (3,) [mg m-2 s-1, mm s-1, W m-2];
d: disturbance (4,) [W m-2, kg m-3, °C, kg m-3]; y: output (4,) [g m-2, ppm, °C, %].
The same functions take numpy arrays (the simulator) or CasADi symbols (the MPC's prediction
model); `ops` supplies the few operations that differ between the two.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

import casadi as ca
import numpy as np

from greenhouse_ros.plant.params import VanHentenParams


@dataclass(frozen=True)
class Ops:
    """The operations the equations need that differ between numpy and CasADi."""

    exp: Callable[[Any], Any]
    stack: Callable[[Sequence[Any]], Any]


NUMPY = Ops(exp=np.exp, stack=lambda parts: np.stack(parts))
CASADI = Ops(exp=ca.exp, stack=lambda parts: ca.vertcat(*parts))

DEFAULT_PARAMS = VanHentenParams()


def rhs(x: Any, u: Any, d: Any, p: VanHentenParams = DEFAULT_PARAMS, ops: Ops = NUMPY) -> Any:
    """dx/dt of SPEC §1 [state units per second].

    Args:
        x: state (4,) or (4, n) for numpy; a (4, 1) symbol for CasADi.
        u: input (3,), d: disturbance (4,), shaped like x.
        p: model parameters.
        ops: NUMPY or CASADI.
    """
    x1, x2, x3, x4 = x[0], x[1], x[2], x[3]
    u1, u2, u3 = u[0], u[1], u[2]
    d1, d2, d3, d4 = d[0], d[1], d[2], d[3]

    conductance = -p.co2_conductance_a * x3 ** 2 + p.co2_conductance_b * x3 - p.co2_conductance_c
    cover = 1 - ops.exp(-p.canopy_surface * x1)
    light = p.light_use_efficiency * d1
    co2_drive = conductance * (x2 - p.co2_compensation)
    photosynthesis = cover * light * co2_drive / (light + co2_drive)
    respiration = 2 ** (x3 / 10 - 5 / 2)
    ventilation = 1e-3 * u2 + p.leakage  # m s-1
    saturation = (p.saturation_a / (p.saturation_gas_constant * (x3 + p.kelvin_offset_vapour))
                  * ops.exp(p.saturation_b * x3 / (x3 + p.saturation_c)))

    dx1 = p.yield_factor * photosynthesis - p.respiration_dw * x1 * respiration
    dx2 = (-photosynthesis + p.respiration_co2 * x1 * respiration + 1e-6 * u1
           - ventilation * (x2 - d2)) / p.co2_capacity
    dx3 = (u3 - (1e-3 * p.ventilation_heat * u2 + p.cover_heat_transfer) * (x3 - d3)
           + p.radiation_heat_load * d1) / p.air_heat_capacity
    dx4 = (p.transpiration_transfer * cover * (saturation - x4)
           - ventilation * (x4 - d4)) / p.vapour_capacity
    return ops.stack([dx1, dx2, dx3, dx4])


def output(x: Any, p: VanHentenParams = DEFAULT_PARAMS, ops: Ops = NUMPY) -> Any:
    """Measured outputs y (4,) [g m-2, ppm, °C, %] of SPEC §1 (CO2 in true ppm, factor 1e6)."""
    x1, x2, x3, x4 = x[0], x[1], x[2], x[3]
    y1 = 1e3 * x1
    y2 = 1e6 * p.gas_constant * (x3 + p.kelvin_offset_co2) / (p.pressure * p.molar_mass_co2) * x2
    y3 = x3
    y4 = rh_per_vapour_density(x3, p, ops) * x4
    return ops.stack([y1, y2, y3, y4])


def rh_per_vapour_density(temp_c: Any, p: VanHentenParams = DEFAULT_PARAMS,
                          ops: Ops = NUMPY) -> Any:
    """RH [%] per kg m-3 of water vapour in air at `temp_c` [°C]: SPEC §1's output map of
    x4, 100 over the saturation vapour density (elementwise; any `ops` with an exp)."""
    return (1e2 * p.gas_constant * (temp_c + p.kelvin_offset_co2)
            / (11 * ops.exp(p.rh_b * temp_c / (temp_c + p.rh_c))))


def state_from_output(y: Any, p: VanHentenParams = DEFAULT_PARAMS, ops: Ops = NUMPY) -> Any:
    """Invert `output`: the state x (4,) that produces y (4,); the outputs observe x fully."""
    y1, y2, y3, y4 = y[0], y[1], y[2], y[3]
    x3 = y3
    x1 = 1e-3 * y1
    x2 = y2 / (1e6 * p.gas_constant * (x3 + p.kelvin_offset_co2) / (p.pressure * p.molar_mass_co2))
    x4 = y4 / rh_per_vapour_density(x3, p, ops)
    return ops.stack([x1, x2, x3, x4])
