"""Control stage interfaces: what a controller sees, returns and reports (no ROS)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Measurement:
    """What the controller knows at step k.

    Attributes:
        step: simulated step k (time k * 900 s).
        y: measured outputs y(k) (4,) [g m-2, ppm, °C, %].
        u_applied: the input in force over the previous step, u(k-1) (3,)
            [mg m-2 s-1, mm s-1, W m-2]; rate limits are taken against it.
    """

    step: int
    y: NDArray[np.float64]
    u_applied: NDArray[np.float64]


@dataclass(frozen=True)
class ControlStatus:
    """How a control decision was reached; a failed solve is a status, never an exception.

    Attributes:
        ok: the decision is the controller's own optimum (False: a fallback was applied).
        solve_time_s: wall time spent deciding [s].
        iterations: solver iterations (0 for rule-based control).
        reason: solver return status or a short explanation.
        fallback: which fallback produced u when not ok ('' when ok).
        warning: something the decision rests on that deserves a look, such as measured or
            forecast values outside a network's training range ('' when none).
    """

    ok: bool
    solve_time_s: float
    iterations: int = 0
    reason: str = ''
    fallback: str = ''
    warning: str = ''


class Controller(Protocol):
    """Anything that turns a measurement and a weather forecast into an input."""

    name: str

    def act(self, measurement: Measurement,
            forecast: NDArray[np.float64]) -> tuple[NDArray[np.float64], ControlStatus]:
        """Decide u(k) (3,) from y(k) and the forecast d(k..k+n-1) (n, 4)."""
        ...
