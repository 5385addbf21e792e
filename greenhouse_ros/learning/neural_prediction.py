"""A trained GRU/LSTM as the economic MPC's prediction model (SPEC §5).

The network maps a window of the last L feature columns (u, y, d at t-L+1..t) to y(t+1). Over
the horizon it is rolled out autoregressively: the window at stage j ends at time k+j with the
planned input u(k+j), the predicted y(k+j) (measured for j = 0) and the forecast d(k+j); the
measured history fills the columns before k.

State of the generic transition: z(k) = [vec of the L-1 complete columns before k; y(k)], so the
model fits `PredictionModel` (single shooting works as for van Henten). For multiple shooting the
MPC lifts only the predicted outputs (see `EconomicMPC`), because every other entry of the window
is a known number or an input; `window` and `network` are what it needs for that.

Two back-ends give the same `network` Function: 'casadi' (the cells in CasADi symbols, exact
first and second derivatives, float64) and 'l4casadi' (the PyTorch module compiled into a CasADi
external by L4CasADi, float32, as the paper did).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.control.prediction import History, NETWORK_BACKENDS as BACKENDS
from greenhouse_ros.errors import require
from greenhouse_ros.learning.casadi_network import network_function
from greenhouse_ros.learning.checkpoints import Predictor
from greenhouse_ros.learning.dataset import FEATURES

U_ROWS, Y_ROWS, D_ROWS = slice(0, 3), slice(3, 7), slice(7, 11)   # FEATURES order: u, y, d
RANGE_MARGIN = 0.05
"""A feature counts as outside the training range beyond this fraction of its span."""


class NeuralPrediction:
    """A checkpoint's network behind the `PredictionModel` protocol."""

    def __init__(self, predictor: Predictor, *, backend: str = 'casadi', batched: bool = True):
        """`batched`: the MPC evaluates its N stages' windows as one batched network (see
        `batched_network`); False maps the one-window network over the stages, as before
        (kept so that bench/bench_neural_mpc.py can set the two side by side)."""
        require(backend in BACKENDS, 'backend', backend, f'one of {", ".join(BACKENDS)}')
        require(tuple(predictor.features) == FEATURES, 'features', predictor.features,
                f'the order {FEATURES}')
        a = predictor.architecture
        self.predictor = predictor
        self.backend = backend
        self.batched = batched
        self.name = a.arch
        self.window = a.window
        self.history_length = a.window
        self.feature_low = np.asarray(predictor.feature_scaler.low, dtype=float)
        self.feature_high = np.asarray(predictor.feature_scaler.high, dtype=float)
        span = self.feature_high - self.feature_low
        self.y_scale = span[Y_ROWS]
        """Training span of each output [g m-2, ppm, °C, %], to scale lifted outputs."""
        self.z_scale = np.r_[np.tile(span, a.window - 1), self.y_scale]
        if backend == 'casadi':
            self.network = network_function(predictor)
        else:
            from greenhouse_ros.learning.l4casadi_network import l4casadi_function
            self.network = l4casadi_function(predictor)
        self._transition = self._build_transition()
        self._batched: dict[tuple[int, int], ca.Function] = {}

    # ---- PredictionModel ----
    def initial_condition(self, history: History) -> NDArray[np.float64]:
        columns = self.window_columns(history)
        return np.r_[columns[:, :-1].T.ravel(), columns[Y_ROWS, -1]]

    @property
    def transition(self) -> ca.Function:
        return self._transition

    def batched_network(self, horizon: int, threads: int = 1) -> ca.Function | None:
        """The network on `horizon` windows side by side in one evaluation, (11, L N) ->
        (4, N), made once per (N, threads); None when made with batched=False (the MPC then
        maps `network` over the stages).

        'casadi': the same graph with N columns in every state, so each operation serves the
        N windows; with `threads` > 1 dividing N, N / threads windows per batch and the
        batches on that many threads: outputs and Jacobian of the 24 stages in 0.65-0.74
        (GRU) and 0.55-0.64 (LSTM) of the one-window network's time mapped on two threads,
        equal to rounding (bench/bench_stage_networks.py). 'l4casadi': a batched build,
        one libtorch call and one block-diagonal Jacobian for the N windows (`threads` does
        not apply: libtorch runs on one thread, l4casadi_network).
        """
        if not self.batched:
            return None
        chunks = threads if self.backend == 'casadi' and horizon % threads == 0 else 1
        key = (horizon, chunks)
        if key not in self._batched:
            if self.backend == 'casadi':
                function = network_function(self.predictor, batch=horizon // chunks)
                if chunks > 1:
                    function = function.map(chunks, 'thread', chunks)
            else:
                from greenhouse_ros.learning.l4casadi_network import l4casadi_function
                function = l4casadi_function(self.predictor, batch=horizon)
            self._batched[key] = function
        return self._batched[key]

    # ---- windows ----
    def window_columns(self, history: History) -> NDArray[np.float64]:
        """(11, L) feature columns of times k-L+1..k, oldest first; the last column's u (the
        input about to be chosen) is zero. A history shorter than L (the first steps of a run)
        is padded with its oldest column: the greenhouse taken as steady before the start."""
        y, u, d = (np.asarray(a, dtype=float) for a in (history.y, history.u, history.d))
        u_next = np.vstack([u[1:], np.zeros((1, 3))])   # row i: u(t) applied after y(t)
        columns = np.hstack([u_next, y, d]).T
        missing = self.window - columns.shape[1]
        if missing > 0:
            first = columns[:, :1].copy()
            first[U_ROWS, 0] = u[0]   # the input in force before the oldest measurement
            columns = np.hstack([np.repeat(first, missing, axis=1), columns])
        return columns[:, -self.window:]

    def warnings(self, history: History, forecast: NDArray[np.float64]) -> list[str]:
        """Measured or forecast features outside the training range (beyond a margin of
        RANGE_MARGIN of the span), e.g. ['y_temp=41.2 > 39.0']."""
        columns = self.window_columns(history)
        margin = RANGE_MARGIN * (self.feature_high - self.feature_low)
        low, high = self.feature_low - margin, self.feature_high + margin
        found = []
        known = {i: columns[i, :] for i in range(3, 7)}
        known.update({i: np.r_[columns[i, :], forecast[:, i - 7]] for i in range(7, 11)})
        for i, values in known.items():
            if values.max() > high[i]:
                found.append(f'{FEATURES[i]}={values.max():.4g} > {high[i]:.4g}')
            if values.min() < low[i]:
                found.append(f'{FEATURES[i]}={values.min():.4g} < {low[i]:.4g}')
        return found

    def _build_transition(self) -> ca.Function:
        n_past = 11 * (self.window - 1)
        z = ca.MX.sym('z', n_past + 4)
        u, d = ca.MX.sym('u', 3), ca.MX.sym('d', 4)
        past = ca.reshape(z[:n_past], 11, self.window - 1)
        current = ca.vertcat(u, z[n_past:], d)
        y_next = self.network(ca.horzcat(past, current))
        shifted = ca.horzcat(past[:, 1:], current) if self.window > 1 else ca.MX(11, 0)
        z_next = ca.vertcat(ca.vec(shifted), y_next)
        return ca.Function('neural_transition', [z, u, d], [z_next, y_next],
                           ['z', 'u', 'd'], ['z_next', 'y_next'])
