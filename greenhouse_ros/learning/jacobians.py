"""The plant's one-step Jacobians, as labels for training a predictor for control.

The neural MPC's QP sees the network only through its Jacobian: how y(t+1) moves with each
entry of the window (the planned u, the predicted y). For the van Henten plant that answer is
known exactly, because the outputs observe the state and one sample is an RK4 step with the
input and weather held (SPEC §1): y(t+1) = output(rk4(state_from_output(y(t)), u(t), d(t))).
So y(t+1) depends on the window's last row only, with the derivative computed here, and on no
older row at all. Step responses teach the same thing through finite, input-only steps; these
labels add the state's columns and the older rows, where a network can learn a spurious
dependence that the optimiser then exploits.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.learning.dataset import FEATURES
from greenhouse_ros.learning.scaling import MinMaxScaler
from greenhouse_ros.plant.integrate import rk4, STEP_S
from greenhouse_ros.plant.params import VanHentenParams
from greenhouse_ros.plant.van_henten import CASADI, DEFAULT_PARAMS, output, state_from_output

JACOBIAN_COLUMNS = slice(0, 7)
"""The window columns the labels cover, in FEATURES order: u (3) then y (4); the weather's
columns are the MPC's parameters, not its decision variables."""
JACOBIAN_LABELS = FEATURES[JACOBIAN_COLUMNS]


def one_step_jacobian_function(params: VanHentenParams = DEFAULT_PARAMS, *,
                               step_s: float = STEP_S) -> ca.Function:
    """CasADi Function (y, u, d) -> (y_next (4,), dy_next/d[u, y] (4, 7)) in physical units
    (y [g m-2, ppm, °C, %], u [mg m-2 s-1, mm s-1, W m-2], d [W m-2, kg m-3, °C, kg m-3])."""
    y, u, d = ca.SX.sym('y', 4), ca.SX.sym('u', 3), ca.SX.sym('d', 4)
    x_next = rk4(state_from_output(y, params, CASADI), u, d, params, h_s=step_s, ops=CASADI)
    y_next = output(x_next, params, CASADI)
    return ca.Function('van_henten_output_jacobian', [y, u, d],
                       [y_next, ca.jacobian(y_next, ca.vertcat(u, y))],
                       ['y', 'u', 'd'], ['y_next', 'jacobian'])


def one_step_jacobians(y: NDArray[np.float64], u: NDArray[np.float64], d: NDArray[np.float64],
                       params: VanHentenParams = DEFAULT_PARAMS
                       ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """y_next (n, 4) and dy_next/d[u, y] (n, 4, 7) at n rows of (y (n, 4), u (n, 3),
    d (n, 4)), physical units as `one_step_jacobian_function`."""
    y, u, d = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (y, u, d))
    n = y.shape[0]
    if n == 0:
        return np.empty((0, 4)), np.empty((0, 4, 7))
    f = one_step_jacobian_function(params).map(n)
    y_next, jac = f(y.T, u.T, d.T)
    # The map puts the n Jacobians side by side: (4, 7 n).
    per_row = np.asarray(jac).reshape(4, n, 7).transpose(1, 0, 2)
    return np.asarray(y_next).T, per_row


def scaled_jacobians(jacobian: NDArray[np.float64], feature_span: NDArray[np.float64],
                     target_span: NDArray[np.float64]) -> NDArray[np.float64]:
    """Physical dy_next/d[u, y] (n, 4, 7) in the network's scaled units: d(y_next / target
    span) / d(feature / feature span), with the spans of the min-max scalers (11 features in
    FEATURES order, 4 targets)."""
    columns = np.asarray(feature_span, dtype=float)[JACOBIAN_COLUMNS]
    return (np.asarray(jacobian, dtype=float) * columns[None, None, :]
            / np.asarray(target_span, dtype=float)[None, :, None])


def plant_labels(rows: NDArray[np.float64], feature_scaler: MinMaxScaler,
                 target_scaler: MinMaxScaler,
                 params: VanHentenParams = DEFAULT_PARAMS) -> NDArray[np.float64]:
    """The plant's dy(t+1)/d[u, y] (n, 4, 7) in a network's scaled units at the windows' last
    rows `rows` (n, 11: physical, FEATURES order)."""
    rows = np.asarray(rows, dtype=float)
    _, physical = one_step_jacobians(rows[:, 3:7], rows[:, 0:3], rows[:, 7:11], params)
    return scaled_jacobians(physical, feature_scaler.high - feature_scaler.low,
                            target_scaler.high - target_scaler.low)
