"""The van Henten plant as a stepping simulator, with clamping of unphysical states (SPEC §1)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.errors import GreenhouseError
from greenhouse_ros.plant.integrate import rk4, STEP_S
from greenhouse_ros.plant.names import DISTURBANCE_NAMES, INPUT_NAMES, STATE_NAMES
from greenhouse_ros.plant.params import VanHentenParams
from greenhouse_ros.plant.van_henten import CASADI, DEFAULT_PARAMS, output

X0 = np.array([0.0035, 0.001, 15.0, 0.008])
"""Initial state of the public implementations [kg m-2, kg m-3, °C, kg m-3]."""

ACTUATOR_MAX = np.array([1.2, 7.5, 150.0])
"""Physical range of the actuators, [0, max] [mg m-2 s-1, mm s-1, W m-2] (SPEC §3)."""

STATE_LOWER = np.array([0.0, 0.0, -50.0, 0.0])
STATE_UPPER = np.array([np.inf, np.inf, 80.0, np.inf])
"""Physically admissible state box; a step that leaves it is clamped and reported."""


class PlantInputError(GreenhouseError, ValueError):
    """An input or disturbance handed to the plant is malformed or non-finite."""


@dataclass(frozen=True)
class StepReport:
    """What the plant had to correct in one step: names of clamped state components."""

    clamped: tuple[str, ...] = field(default_factory=tuple)

    @property
    def ok(self) -> bool:
        return not self.clamped


def _checked(name: str, values: Any, labels: tuple[str, ...]) -> NDArray[np.float64]:
    v = np.asarray(values, dtype=float)
    if v.shape != (len(labels),):
        raise PlantInputError(f'{name} has shape {v.shape}: expected ({len(labels)},) {labels}')
    bad = np.flatnonzero(~np.isfinite(v))
    if bad.size:
        raise PlantInputError(f'{name}.{labels[bad[0]]}={float(v[bad[0]])!r} is not finite')
    return v


class VanHentenPlant:
    """Steps x(k) -> x(k+1) by RK4 at `step_s`; never returns a negative or non-finite state."""

    def __init__(self, params: VanHentenParams = DEFAULT_PARAMS, *, step_s: float = STEP_S):
        self.params = params
        self.step_s = step_s

    def step(self, x: NDArray[np.float64], u: NDArray[np.float64],
             d: NDArray[np.float64]) -> tuple[NDArray[np.float64], StepReport]:
        """Advance one sample.

        Args:
            x: state (4,) [kg m-2, kg m-3, °C, kg m-3].
            u: input (3,) [mg m-2 s-1, mm s-1, W m-2], held over the step.
            d: disturbance (4,) [W m-2, kg m-3, °C, kg m-3], held over the step.

        Returns:
            The next state (4,), clamped into the admissible box, and a report naming what was
            clamped (a non-finite component keeps its previous value).

        Raises:
            PlantInputError: x, u or d has the wrong shape or a non-finite value.
        """
        x = _checked('x', x, STATE_NAMES)
        u = _checked('u', u, INPUT_NAMES)
        d = _checked('d', d, DISTURBANCE_NAMES)
        with np.errstate(all='ignore'):
            x_next = rk4(x, u, d, self.params, h_s=self.step_s)
        finite = np.isfinite(x_next)
        x_next = np.where(finite, x_next, x)
        clamped_values = np.clip(x_next, STATE_LOWER, STATE_UPPER)
        changed = ~finite | (clamped_values != x_next)
        report = StepReport(tuple(n for n, c in zip(STATE_NAMES, changed) if c))
        return clamped_values, report

    def saturate(self, u: NDArray[np.float64]) -> tuple[NDArray[np.float64], bool]:
        """The input the actuators can realise, [0, ACTUATOR_MAX], and whether it was cut."""
        u = np.asarray(u, dtype=float)
        realised = np.clip(u, 0.0, ACTUATOR_MAX)
        return realised, bool(np.any(realised != u))

    def output(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Measured outputs y (4,) [g m-2, ppm, °C, %] of state x (4,)."""
        return np.asarray(output(np.asarray(x, dtype=float), self.params), dtype=float)


def casadi_step(params: VanHentenParams = DEFAULT_PARAMS, *,
                step_s: float = STEP_S) -> ca.Function:
    """CasADi Function (x, u, d) -> (x_next, y_next) of the same RK4 step, built from SX."""
    x, u, d = ca.SX.sym('x', 4), ca.SX.sym('u', 3), ca.SX.sym('d', 4)
    x_next = rk4(x, u, d, params, h_s=step_s, ops=CASADI)
    return ca.Function('van_henten_rk4', [x, u, d], [x_next, output(x_next, params, CASADI)],
                       ['x', 'u', 'd'], ['x_next', 'y_next'])
