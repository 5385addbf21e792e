"""The prediction-model interface of the economic MPC, and the van Henten model behind it.

A prediction model turns what was measured into a numeric initial condition `z0`, and rolls the
outputs out symbolically over the horizon from z0, the planned inputs and the forecast. The
neural predictors of `learning/` implement the same protocol.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.plant.integrate import STEP_S
from greenhouse_ros.plant.params import VanHentenParams
from greenhouse_ros.plant.plant import casadi_step
from greenhouse_ros.plant.van_henten import DEFAULT_PARAMS, state_from_output

NETWORK_BACKENDS = ('casadi', 'l4casadi')
"""How a neural prediction model puts its network into the NLP: written in CasADi symbols, or
the PyTorch module through L4CasADi (learning.neural_prediction)."""


@dataclass(frozen=True)
class History:
    """The last L steps before and including k, oldest first.

    Attributes:
        y: outputs y(k-L+1..k) (L, 4) [g m-2, ppm, °C, %].
        u: inputs u(k-L..k-1) (L, 3), i.e. row i is the input applied after y row i-1.
        d: disturbances d(k-L+1..k) (L, 4).
    """

    y: NDArray[np.float64]
    u: NDArray[np.float64]
    d: NDArray[np.float64]


class PredictionModel(Protocol):
    """A model whose state z steps as z(k+1), y(k+1) = transition(z(k), u(k), d(k)).

    For the van Henten model z is the plant state x; a neural predictor's z is its window of
    past features. The MPC rolls the transition out over the horizon (single shooting) or keeps
    z(k+1..k+N) as decision variables tied by it (multiple shooting).
    """

    name: str
    history_length: int
    """Steps of history L the model needs (1: the current measurement only)."""
    z_scale: NDArray[np.float64]
    """Typical magnitude of each component of z (z_size,), to scale the NLP."""

    def initial_condition(self, history: History) -> NDArray[np.float64]:
        """Numeric z(k) (z_size,) from the measured history."""
        ...

    @property
    def transition(self) -> ca.Function:
        """CasADi Function (z, u, d) -> (z_next, y_next); takes numbers as well as symbols."""
        ...

    def warnings(self, history: History, forecast: NDArray[np.float64]) -> list[str]:
        """What in the history or the forecast (n, 4) the model cannot vouch for."""
        ...


class VanHentenPrediction:
    """The plant's own RK4 model as the MPC's prediction model (the paper's MPC baseline)."""

    name = 'van_henten'
    history_length = 1
    z_scale = np.array([0.1, 1e-3, 15.0, 1e-2])   # kg m-2, kg m-3, °C, kg m-3

    def __init__(self, params: VanHentenParams = DEFAULT_PARAMS, *, step_s: float = STEP_S):
        self.params = params
        self._step = casadi_step(params, step_s=step_s)

    def initial_condition(self, history: History) -> NDArray[np.float64]:
        """x(k) from y(k): the van Henten outputs determine the state."""
        return np.asarray(state_from_output(history.y[-1], self.params), dtype=float)

    @property
    def transition(self) -> ca.Function:
        return self._step

    def warnings(self, history: History, forecast: NDArray[np.float64]) -> list[str]:
        return []   # a physical model holds everywhere the simulator does
