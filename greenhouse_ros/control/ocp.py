"""The economic MPC's optimal-control problem (SPEC §3) as one NLP, apart from any solver.

Decision variables: the inputs scaled by u_max, W = U / u_max (3, N); with multiple shooting
the predicted model states scaled by the model's z_scale, Z (nz, N) (of a window model only
its outputs, `WindowModel`); non-negative slacks S (5, N) of the soft output bounds. The stage
cost is the paper's
    V(k) = -q_y * y1(k) + sum_j q_u[j] * u_j(k)
with y1 taken relative to its measured value (a constant shift, SPEC §3), plus a linear and a
quadratic penalty on the range-normalised slacks. The objective is divided by
N * sum(q_u * u_max) so that solvers work on numbers of order one.

`EconomicOCP` builds x, p, f and g once, with the hand-composed derivatives of a lifted
network, and gives each step's numbers (bounds, parameters, a start); the solvers that work on
it are in `control/nlp_solvers.py`, the receding horizon around both in
`control/economic_mpc.py`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast, Protocol, runtime_checkable

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.control.mpc_config import MPCConfig
from greenhouse_ros.control.prediction import PredictionModel
from greenhouse_ros.errors import require
from greenhouse_ros.weather.weather import NIGHT_RADIATION

# Soft bounds: (name, output index, sense: +1 upper / -1 lower, normalising range).
SOFT_ROWS = (
    ('co2_high', 1, +1, 1000.0),   # ppm
    ('temp_low', 2, -1, 5.0),      # °C
    ('temp_high', 2, +1, 5.0),     # °C
    ('rh_low', 3, -1, 35.0),       # %
    ('rh_high', 3, +1, 35.0),      # %
)
NS = len(SOFT_ROWS)

Blocks = dict[str, tuple[int, int]]
"""Name -> (offset, rows) of a vector laid out as N columns of `rows` entries each."""


@runtime_checkable
class WindowModel(Protocol):
    """A prediction model that maps a window of feature columns (u, y, d; 11 rows, `window`
    columns) to y one step ahead; the MPC can then lift only the outputs."""

    window: int
    network: ca.Function
    y_scale: NDArray[np.float64]


@dataclass(frozen=True)
class WarmStart:
    """The previous step's solution (primal and multipliers), which `arguments` shifts one
    step ahead as the next start."""

    x: NDArray[np.float64]
    lam_x: NDArray[np.float64]
    lam_g: NDArray[np.float64]


class EconomicOCP:
    """The horizon's NLP over any PredictionModel: min f(x, p) s.t. lbg <= g(x, p) <= ubg,
    lbx <= x <= ubx, with p = (z0, the forecast, y1 now, and with a window correction_mode
    each stage's output bias)."""

    def __init__(self, prediction: PredictionModel, config: MPCConfig):
        self.prediction, self.config = prediction, config
        self.u_max = config.limits.upper
        self.margins = config.tightening.margins(config.horizon)
        self.z_scale = np.asarray(prediction.z_scale, dtype=float)
        self.rollout = prediction.transition.mapaccum('rollout', config.horizon)
        """(z0, U (3, N), D (4, N)) -> (Z, Y): the model rolled out along a plan."""
        self._build()

    def _build(self) -> None:
        c, n = self.config, self.config.horizon
        multiple = c.shooting == 'multiple'
        # A window model's state is a shift register of known numbers, planned inputs and
        # predicted outputs: lifting only the outputs keeps the NLP small (4 per stage).
        self.lift_outputs = multiple and isinstance(self.prediction, WindowModel)
        lifted_scale = (np.asarray(cast(WindowModel, self.prediction).y_scale, dtype=float)
                        if self.lift_outputs else self.z_scale)
        self.lifted_scale = lifted_scale
        nl = lifted_scale.size if multiple else 0
        w = ca.MX.sym('w', 3, n)
        zs = ca.MX.sym('z', nl, n)
        s = ca.MX.sym('s', NS, n)
        z0 = ca.MX.sym('z0', self.z_scale.size)
        d = ca.MX.sym('d', 4, n)
        y1_now = ca.MX.sym('y1_now')
        u = ca.diag(ca.DM(self.u_max)) @ w
        scale_l = ca.DM(lifted_scale)
        lifted = ca.diag(scale_l) @ zs if multiple else zs
        y_next_sym = ca.MX.sym('y_next', 4, n if self.lift_outputs else 0)
        self.window_correction = c.correction_mode != 'bounds' and c.output_correction > 0
        require(self.lift_outputs or not self.window_correction, 'correction_mode',
                c.correction_mode, f'a window model with multiple shooting, not '
                f'{type(self.prediction).__name__} with shooting={c.shooting!r}')
        bias = ca.MX.sym('output_bias', 4 if self.window_correction else 0,
                         n if self.window_correction else 0)   # one column a stage
        if self.lift_outputs:
            y = lifted
            windows = self._windows(z0, u, y, d)
            y_next_corrected = y_next_sym + bias if self.window_correction else y_next_sym
            defects = [ca.vec((y_next_corrected - y) / ca.repmat(scale_l, 1, n))]
        elif multiple:
            z_start = ca.horzcat(z0, lifted[:, :-1])
            z_next, y = self._map(self.prediction.transition)(z_start, u, d)
            defects = [ca.vec((z_next - lifted) / ca.repmat(scale_l, 1, n))]
        else:
            _, y = self.rollout(z0, u, d)
            defects = []

        scale = n * float(np.dot(c.q_u, self.u_max)) or 1.0
        if c.dry_weight_objective == 'sum':
            cost = ca.sum2(-c.q_y * (y[0, :] - y1_now) + ca.DM(c.q_u).T @ u)
        else:   # the end of the horizon, weighted as the sum weighs steady growth
            cost = -c.q_y * (n + 1) / 2 * (y[0, -1] - y1_now) + ca.sum2(ca.DM(c.q_u).T @ u)
        penalty = c.slack_linear * ca.sum1(ca.sum2(s)) + c.slack_quadratic * ca.sumsqr(s)
        soft = ca.vertcat(*[sense * y[row, :] / rng - s[i, :]
                            for i, (_, row, sense, rng) in enumerate(SOFT_ROWS)])
        moves = ca.horzcat(w[:, 0], w[:, 1:] - w[:, :-1])   # the first move is against u_prev
        self.x = ca.vertcat(ca.vec(w), ca.vec(zs), ca.vec(s))
        self.p = ca.vertcat(z0, ca.vec(d), y1_now, ca.vec(bias))
        g = ca.vertcat(ca.vec(moves), *defects, ca.vec(soft))
        f = (cost + penalty) / scale
        if c.move_weight:   # moves within the plan; the first one is rate-limited only
            f += c.move_weight * ca.sumsqr(w[:, 1:] - w[:, :-1])
        self.f = f
        self.derivatives: dict[str, ca.Function] = {}
        """A lifted window model's hand-composed 'jac_g', 'grad_f' and 'jac_fg' (x, p) ->
        ..., named as CasADi's nlpsol options want them; empty otherwise."""
        if self.lift_outputs:
            g, self.derivatives = self._lifted_constraints(f, g, y_next_sym, windows)
        self.g = g
        self.regularized = 3 * n + nl * n
        """Entries of x that a Gauss-Newton damping regularises: the inputs and lifted states."""
        self.blocks: Blocks = {'w': (0, 3), 'z': (3 * n, nl), 's': (3 * n + nl * n, NS)}
        self.g_blocks: Blocks = {'moves': (0, 3), 'defects': (3 * n, nl),
                                 'soft': (3 * n + nl * n, NS)}

    @property
    def nlp(self) -> dict[str, ca.MX]:
        """The problem as CasADi's nlpsol takes it."""
        return {'x': self.x, 'f': self.f, 'g': self.g, 'p': self.p}

    # ---- the network's stages, and the Jacobian composed by hand ----
    def _map(self, function: ca.Function) -> ca.Function:
        threads = self.config.parallel_threads
        if threads > 1:
            return function.map(self.config.horizon, 'thread', threads)
        return function.map(self.config.horizon)

    def _stage_networks(self, model: WindowModel) -> ca.Function:
        """The N stages' networks as one Function, windows (11, L N) -> outputs (4, N): the
        model's batched network where it has one (`batched_network(N, threads)`: the shipped
        networks, either back-end), else its one-window `network` mapped over the stages."""
        batched = getattr(model, 'batched_network', None)
        function = (batched(self.config.horizon, self.config.parallel_threads)
                    if callable(batched) else None)
        return function if function is not None else self._map(model.network)

    def _windows(self, z0: ca.MX, u: ca.MX, y: ca.MX, d: ca.MX) -> ca.MX:
        """The network's N input windows side by side (11, L N): each ends at k+j with the
        planned u(k+j), y(k+j) (measured for j = 0, else lifted) and the forecast d(k+j)."""
        model, n = cast(WindowModel, self.prediction), self.config.horizon
        length, n_past = model.window, 11 * (model.window - 1)
        past = ca.reshape(z0[:n_past], 11, length - 1)
        y_now_to_last = ca.horzcat(z0[n_past:], y[:, :-1])   # y(k..k+N-1)
        columns = ca.horzcat(past, ca.vertcat(u, y_now_to_last, d))
        return ca.horzcat(*[columns[:, j:j + length] for j in range(n)])

    def _lifted_constraints(self, f: ca.MX, g_of_y_next: ca.MX, y_next: ca.MX, windows: ca.MX
                            ) -> tuple[ca.MX, dict[str, ca.Function]]:
        """Constraints with the network outputs in place, and their Jacobian by the chain rule.

        Neighbouring windows share most of their entries, so CasADi's own sparse AD would
        need one sweep through all N networks per output row. Composed by hand, the Jacobian
        costs one block-diagonal Jacobian of the N independent networks: the constraints are
        linear in the network outputs and the windows are linear in x.
        """
        x, p = self.x, self.p
        network = self._stage_networks(cast(WindowModel, self.prediction))
        w_in = ca.MX.sym('windows', windows.shape[0], windows.shape[1])
        network_jacobian = ca.Function('network_jacobian', [w_in],
                                       [ca.jacobian(ca.vec(network(w_in)), ca.vec(w_in))])
        outputs = network(windows)
        constraints = ca.Function('constraints', [x, p, y_next], [g_of_y_next])
        g = constraints(x, p, outputs)
        d_g_x = ca.jacobian(g_of_y_next, x)              # linear in x: numbers, moves, slacks
        d_g_y_next = ca.jacobian(g_of_y_next, ca.vec(y_next))
        d_windows_x = ca.jacobian(ca.vec(windows), x)
        jacobian = ca.substitute(d_g_x, y_next, outputs) + \
            d_g_y_next @ network_jacobian(windows) @ d_windows_x
        grad_f = ca.gradient(f, x)
        return g, {
            'jac_g': ca.Function('nlp_jac_g', [x, p], [g, jacobian], ['x', 'p'],
                                 ['g', 'jac_g_x']),
            'grad_f': ca.Function('nlp_grad_f', [x, p], [f, grad_f], ['x', 'p'],
                                  ['f', 'grad_f_x']),
            'jac_fg': ca.Function('nlp_jac_fg', [x, p], [f, grad_f, g, jacobian], ['x', 'p'],
                                  ['f', 'grad_f_x', 'g', 'jac_g_x']),
        }

    def gauss_newton_hessian(self, *, upper_triangle: bool) -> ca.Function:
        """The objective's Hessian (the quadratic slack penalty) plus a diagonal damping of
        inputs and lifted states (`regularization`); the model's curvature is left out.
        IPOPT reads the upper triangle; sqpmethod and the direct RTI the whole matrix."""
        x, f, g = self.x, self.f, self.g
        hessian, _ = ca.hessian(f, x)
        damping = np.r_[np.full(self.regularized, self.config.regularization),
                        np.zeros(x.numel() - self.regularized)]
        lam_f, lam_g = ca.MX.sym('lam_f'), ca.MX.sym('lam_g', g.numel())
        value = lam_f * hessian + ca.diag(ca.DM(damping))
        return ca.Function('gauss_newton_hessian', [x, self.p, lam_f, lam_g],
                           [ca.triu(value) if upper_triangle else value],
                           ['x', 'p', 'lam_f', 'lam_g'],
                           ['triu_hess_gamma_x_x' if upper_triangle else 'hess_gamma_x_x'])

    # ---- each step's numbers ----
    def arguments(self, z0: NDArray, d_fc: NDArray, y_now: NDArray, u_prev: NDArray,
                  night: NDArray, warm: WarmStart | None,
                  output_bias: NDArray | None = None) -> dict[str, NDArray]:
        """The solver's arguments for one step (x0, p, lbx, ubx, lbg, ubg, and the shifted
        multipliers of `warm`): z0 the model's initial condition, d_fc the forecast (N, 4),
        y_now the measured outputs, u_prev the applied input, night (N,) by the forecast,
        output_bias (4,) the estimated error of the predicted outputs (config
        output_correction), which moves every soft bound by its negative, or with a window
        correction_mode is added to every stage's prediction ((4, N): a column a stage)."""
        c, n = self.config, self.config.horizon
        rate = c.limits.rate_fraction
        w_prev = u_prev / self.u_max
        # Box bounds of the scaled inputs; CO2 at night is as low as the ramp-down allows.
        w_high = np.ones((3, n))
        w_high[0, night] = np.maximum(0.0, w_prev[0] - rate * np.arange(1, n + 1))[night]
        nz_total = self.blocks['z'][1] * n
        lbx = np.r_[np.zeros(3 * n), np.full(nz_total, -np.inf), np.zeros(NS * n)]
        ubx = np.r_[w_high.T.ravel(), np.full(nz_total, np.inf), np.full(NS * n, np.inf)]
        # Rate limits: the first move against the applied input, then step to step.
        move_low, move_high = np.full((3, n), -rate), np.full((3, n), rate)
        move_low[:, 0] += w_prev
        move_high[:, 0] += w_prev
        # Soft bounds on y(k+1..k+N), day or night by the forecast radiation at that step.
        radiation = np.r_[d_fc[1:, 0], d_fc[-1:, 0]]
        tmin, tmax = c.bounds.temperature(radiation)
        m = self.margins
        temp_high = (m['temp_high'] if c.tightening.temp_high_at_night
                     else np.where(radiation < NIGHT_RADIATION, 0.0, m['temp_high']))
        limits = {'co2_high': c.bounds.co2_max_ppm - m['co2_high'],
                  'temp_low': tmin + m['temp_low'], 'temp_high': tmax - temp_high,
                  'rh_low': np.full(n, c.bounds.rh_min_pct),
                  'rh_high': c.bounds.rh_max_pct - m['rh_high']}
        if output_bias is not None and not self.window_correction:
            # plan y_hat + b inside the bounds: y_hat inside the bounds - b
            for name, row, _, _ in SOFT_ROWS:
                limits[name] = limits[name] - output_bias[row]
        soft_high = np.array([sense * limits[name] / rng for name, _, sense, rng in SOFT_ROWS])
        lbg = np.r_[move_low.T.ravel(), np.zeros(nz_total), np.full(NS * n, -np.inf)]
        ubg = np.r_[move_high.T.ravel(), np.zeros(nz_total), soft_high.T.ravel()]
        bias = np.zeros((4, n) if self.window_correction else (0, 0))
        if self.window_correction and output_bias is not None:
            bias = self._bias_columns(output_bias)
        start = (self._shifted(warm.x, self.blocks) if warm is not None
                 else self._cold_start(z0, w_prev, d_fc, bias))
        arguments = {'x0': np.clip(start, lbx, ubx),
                     'p': np.r_[z0, d_fc.ravel(), y_now[0], bias.T.ravel()],
                     'lbx': lbx, 'ubx': ubx, 'lbg': lbg, 'ubg': ubg}
        if warm is not None:
            arguments['lam_x0'] = self._shifted(warm.lam_x, self.blocks)
            arguments['lam_g0'] = self._shifted(warm.lam_g, self.g_blocks)
        return arguments

    def plan(self, x: NDArray) -> NDArray[np.float64]:
        """The inputs of a solution x, (3, N) [u units]."""
        return self._columns(x, *self.blocks['w']) * self.u_max[:, None]

    def _columns(self, vector: NDArray, offset: int, rows: int) -> NDArray:
        n = self.config.horizon
        return vector[offset:offset + rows * n].reshape(n, rows).T

    def _shifted(self, vector: NDArray, blocks: Blocks) -> NDArray:
        """Warm start: every block of N columns moved one step ahead, the last one repeated."""
        parts = []
        for offset, rows in blocks.values():
            block = self._columns(vector, offset, rows)
            parts.append(np.hstack([block[:, 1:], block[:, -1:]]).T.ravel())
        return np.concatenate(parts)

    def _cold_start(self, z0: NDArray, w_prev: NDArray, d_fc: NDArray,
                    bias: NDArray) -> NDArray:
        """The applied input held over the horizon, and the states along it (with the
        window correction's bias, if any), so the defects start at zero."""
        n = self.config.horizon
        w = np.tile(w_prev[:, None], (1, n))
        parts = [w.T.ravel()]
        if self.blocks['z'][1]:
            u = w * self.u_max[:, None]
            if self.window_correction:
                lifted = self._corrected_rollout(z0, u, d_fc.T, bias)
            else:
                z, y = self.rollout(z0, u, d_fc.T)
                lifted = np.asarray(y if self.lift_outputs else z)
            parts.append((lifted / self.lifted_scale[:, None]).T.ravel())
        parts.append(np.zeros(NS * n))
        return np.concatenate(parts)

    def _corrected_rollout(self, z0: NDArray, u: NDArray, d: NDArray,
                           bias: NDArray) -> NDArray:
        """y(k+1..k+N) (4, N) of a window model along u (3, N) and d (4, N), each step's
        network output plus its stage's bias ((4, N), or (4,) for every stage), as the lifted
        defects of a window correction_mode define them."""
        model = cast(WindowModel, self.prediction)
        bias = self._bias_columns(bias)
        n_past = 11 * (model.window - 1)
        columns = list(np.asarray(z0[:n_past], float).reshape(model.window - 1, 11))
        y = np.asarray(z0[n_past:], dtype=float)
        predicted = []
        for j in range(self.config.horizon):
            columns.append(np.r_[u[:, j], y, d[:, j]])
            window = np.array(columns[-model.window:]).T
            y = np.asarray(model.network(window), dtype=float).ravel() + bias[:, j]
            predicted.append(y)
        return np.array(predicted).T

    def _bias_columns(self, bias: NDArray) -> NDArray[np.float64]:
        """A window correction's bias as one column a stage, (4, N), from (4,) or (4, N)."""
        return np.broadcast_to(np.asarray(bias, dtype=float).reshape(4, -1),
                               (4, self.config.horizon))
