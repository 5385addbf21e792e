"""Explicit RK4 over one sample with zero-order hold on u and d (SPEC §1), written once."""

from __future__ import annotations

from typing import Any, Callable

from greenhouse_ros.plant.params import VanHentenParams
from greenhouse_ros.plant.van_henten import DEFAULT_PARAMS, NUMPY, Ops, rhs

STEP_S = 900.0
"""The sample time of the whole product [s]."""

Rhs = Callable[..., Any]


def rk4(x: Any, u: Any, d: Any, p: VanHentenParams = DEFAULT_PARAMS, *, h_s: float = STEP_S,
        ops: Ops = NUMPY, f: Rhs = rhs) -> Any:
    """x(k+1) from x(k) after one RK4 step of `h_s` seconds; numpy or CasADi by `ops`."""
    k1 = f(x, u, d, p, ops)
    k2 = f(x + h_s / 2 * k1, u, d, p, ops)
    k3 = f(x + h_s / 2 * k2, u, d, p, ops)
    k4 = f(x + h_s * k3, u, d, p, ops)
    return x + h_s / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
