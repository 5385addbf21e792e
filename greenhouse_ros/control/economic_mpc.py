"""Economic MPC (SPEC §3): CasADi + IPOPT, built once, warm-started, never raising into the loop.

Decision variables: the inputs scaled by u_max, W = U / u_max (3, N); with multiple shooting
the predicted model states scaled by the model's z_scale, Z (nz, N); non-negative slacks
S (5, N) of the soft output bounds. The stage cost is the paper's
    V(k) = -q_y * y1(k) + sum_j q_u[j] * u_j(k)
with y1 taken relative to its measured value (a constant shift, SPEC §3), plus a linear and a
quadratic penalty on the range-normalised slacks. The objective is divided by
N * sum(q_u * u_max) so that IPOPT works on numbers of order one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import time
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.control.base import ControlStatus, Measurement
from greenhouse_ros.control.constraints import InputLimits, OutputBounds
from greenhouse_ros.control.prediction import History, PredictionModel
from greenhouse_ros.errors import require
from greenhouse_ros.weather.weather import NIGHT_RADIATION

SUCCESS = ('Solve_Succeeded', 'Solved_To_Acceptable_Level')

# Soft bounds: (name, output index, sense: +1 upper / -1 lower, normalising range).
_SOFT_ROWS = (
    ('co2_high', 1, +1, 1000.0),   # ppm
    ('temp_low', 2, -1, 5.0),      # °C
    ('temp_high', 2, +1, 5.0),     # °C
    ('rh_low', 3, -1, 35.0),       # %
    ('rh_high', 3, +1, 35.0),      # %
)
_NS = len(_SOFT_ROWS)


@dataclass(frozen=True)
class MPCConfig:
    """Settings of the economic MPC; defaults are the paper's (SPEC §3)."""

    horizon: int = 24
    """Prediction horizon N [steps of 900 s]."""
    q_y: float = 1000.0
    """Weight of dry weight y1 [per g m-2]."""
    q_u: tuple[float, float, float] = (10.0, 1.0, 1.0)
    """Weights of the inputs [per unit of u]."""
    slack_linear: float = 2e4
    """Linear penalty per unit of range-normalised bound violation per step."""
    slack_quadratic: float = 2e5
    """Quadratic penalty per squared unit of range-normalised violation per step."""
    limits: InputLimits = field(default_factory=InputLimits)
    bounds: OutputBounds = field(default_factory=OutputBounds)
    shooting: str = 'multiple'
    """'multiple' (model states are decision variables) or 'single' (states eliminated)."""
    expand: bool = True
    """Expand the NLP into CasADi SX (fast for the van Henten model; large networks may
    solve faster as MX)."""
    tol: float = 1e-6
    """IPOPT convergence tolerance."""
    max_iter: int = 200
    """IPOPT iteration limit per solve."""
    max_wall_time_s: float = 2.0
    """Time budget per solve [s]; beyond it the fallback acts."""
    hessian: str = 'exact'
    """'exact' or 'limited-memory' (L-BFGS)."""

    def __post_init__(self) -> None:
        require(isinstance(self.horizon, int) and 1 <= self.horizon <= 96, 'horizon',
                self.horizon, 'an integer in [1, 96]')
        require(self.q_y >= 0, 'q_y', self.q_y, '>= 0')
        require(len(self.q_u) == 3 and min(self.q_u) >= 0, 'q_u', self.q_u, 'three values >= 0')
        require(self.slack_linear >= 0, 'slack_linear', self.slack_linear, '>= 0')
        require(self.slack_quadratic >= 0, 'slack_quadratic', self.slack_quadratic, '>= 0')
        require(self.shooting in ('multiple', 'single'), 'shooting', self.shooting,
                "'multiple' or 'single'")
        require(self.tol > 0, 'tol', self.tol, '> 0')
        require(self.max_iter >= 0, 'max_iter', self.max_iter, '>= 0')
        require(self.max_wall_time_s > 0, 'max_wall_time_s', self.max_wall_time_s, '> 0')
        require(self.hessian in ('exact', 'limited-memory'), 'hessian', self.hessian,
                "'exact' or 'limited-memory'")


class EconomicMPC:
    """Receding-horizon economic MPC over any PredictionModel (SPEC §3, §5)."""

    def __init__(self, prediction: PredictionModel, config: MPCConfig = MPCConfig()):
        self.prediction = prediction
        self.config = config
        self.name = 'mpc' if prediction.name == 'van_henten' else prediction.name
        self.name += str(config.horizon)
        self._u_max = config.limits.upper
        self._z_scale = np.asarray(prediction.z_scale, dtype=float)
        self._rollout = prediction.transition.mapaccum('rollout', config.horizon)
        self._build()
        self.reset()

    # ---- set-up: the NLP is built once; each solve changes only parameters and bounds ----
    def _build(self) -> None:
        c, n, nz = self.config, self.config.horizon, self._z_scale.size
        multiple = c.shooting == 'multiple'
        w = ca.MX.sym('w', 3, n)
        zs = ca.MX.sym('z', nz, n) if multiple else ca.MX(nz, 0)
        s = ca.MX.sym('s', _NS, n)
        z0 = ca.MX.sym('z0', nz)
        d = ca.MX.sym('d', 4, n)
        y1_now = ca.MX.sym('y1_now')
        u = ca.diag(ca.DM(self._u_max)) @ w
        scale_z = ca.DM(self._z_scale)
        if multiple:
            z = ca.diag(scale_z) @ zs
            z_start = ca.horzcat(z0, z[:, :-1])
            z_next, y = self.prediction.transition.map(n)(z_start, u, d)
            defects = [ca.vec((z_next - z) / ca.repmat(scale_z, 1, n))]
        else:
            _, y = self._rollout(z0, u, d)
            defects = []

        scale = n * float(np.dot(c.q_u, self._u_max)) or 1.0
        cost = ca.sum2(-c.q_y * (y[0, :] - y1_now) + ca.DM(c.q_u).T @ u)
        penalty = c.slack_linear * ca.sum1(ca.sum2(s)) + c.slack_quadratic * ca.sumsqr(s)
        soft = ca.vertcat(*[sense * y[row, :] / rng - s[i, :]
                            for i, (_, row, sense, rng) in enumerate(_SOFT_ROWS)])
        moves = ca.horzcat(w[:, 0], w[:, 1:] - w[:, :-1])   # the first move is against u_prev
        nlp: dict[str, Any] = {
            'x': ca.vertcat(ca.vec(w), ca.vec(zs), ca.vec(s)),
            'f': (cost + penalty) / scale,
            'g': ca.vertcat(ca.vec(moves), *defects, ca.vec(soft)),
            'p': ca.vertcat(z0, ca.vec(d), y1_now)}
        options: dict[str, Any] = {
            'ipopt.print_level': 0, 'print_time': False, 'ipopt.sb': 'yes',
            'ipopt.tol': c.tol, 'ipopt.acceptable_tol': max(1e-4, 10 * c.tol),
            'ipopt.max_iter': c.max_iter, 'ipopt.max_wall_time': c.max_wall_time_s,
            'ipopt.linear_solver': 'mumps', 'ipopt.hessian_approximation': c.hessian,
            'ipopt.warm_start_init_point': 'yes', 'ipopt.mu_init': 1e-3,
            'error_on_fail': False, 'expand': c.expand,
        }
        self._solver = ca.nlpsol('economic_mpc', 'ipopt', nlp, options)
        self._blocks = {'w': (0, 3), 'z': (3 * n, nz if multiple else 0),
                        's': (3 * n + (nz * n if multiple else 0), _NS)}
        self._g_blocks = {'moves': (0, 3), 'defects': (3 * n, nz if multiple else 0),
                          'soft': (3 * n + (nz * n if multiple else 0), _NS)}

    def reset(self) -> None:
        """Forget the warm start and the history (a new season)."""
        self._plan: NDArray[np.float64] | None = None   # previous inputs, (3, N) [u units]
        self._x_opt: NDArray[np.float64] | None = None
        self._lam_x: NDArray[np.float64] | None = None
        self._lam_g: NDArray[np.float64] | None = None
        self._history: list[tuple[NDArray, NDArray, NDArray]] = []

    # ---- per step ----
    def act(self, measurement: Measurement,
            forecast: NDArray[np.float64]) -> tuple[NDArray[np.float64], ControlStatus]:
        """Solve the NLP for u(k) (3,); on any failure return the fallback and say so."""
        t0 = time.perf_counter()
        n = self.config.horizon
        u_prev = np.asarray(measurement.u_applied, dtype=float)
        d_fc = np.asarray(forecast, dtype=float)
        if d_fc.shape[0] < n:   # hold the last forecast row over a short forecast
            d_fc = np.vstack([d_fc, np.repeat(d_fc[-1:], n - d_fc.shape[0], axis=0)])
        d_fc = d_fc[:n]
        night = d_fc[:, 0] < NIGHT_RADIATION
        self._remember(measurement, d_fc[0])
        try:
            z0 = np.asarray(self.prediction.initial_condition(self._history_arrays()), float)
            if not np.all(np.isfinite(z0)):
                raise _SolveFailed('non-finite initial condition', 0)
            solution = self._solver(**self._arguments(z0, d_fc, measurement.y, u_prev, night))
            stats = self._solver.stats()
            reason = str(stats.get('return_status', 'unknown'))
            iterations = int(stats.get('iter_count', 0))
            x_opt = np.asarray(solution['x'], dtype=float).ravel()
            if reason not in SUCCESS:
                raise _SolveFailed(reason, iterations)
            if not np.all(np.isfinite(x_opt)):
                raise _SolveFailed('non-finite solution', iterations)
        except _SolveFailed as failure:
            return self._fallback(u_prev, night[0], failure.reason, failure.iterations, t0)
        except (RuntimeError, ValueError, ArithmeticError) as error:   # CasADi, model errors
            return self._fallback(u_prev, night[0], f'error: {error}', 0, t0)

        self._x_opt = x_opt
        self._lam_x = np.asarray(solution['lam_x'], dtype=float).ravel()
        self._lam_g = np.asarray(solution['lam_g'], dtype=float).ravel()
        self._plan = self._columns(x_opt, *self._blocks['w']) * self._u_max[:, None]
        # The solver meets the bounds to its tolerance; projecting makes them exact.
        u = self.config.limits.project(self._plan[:, 0], u_prev, bool(night[0]))
        return u, ControlStatus(True, time.perf_counter() - t0, iterations, reason)

    def _remember(self, measurement: Measurement, d_now: NDArray[np.float64]) -> None:
        self._history.append((np.asarray(measurement.y, float),
                              np.asarray(measurement.u_applied, float), d_now))
        del self._history[:-max(1, self.prediction.history_length)]

    def _history_arrays(self) -> History:
        y, u, d = (np.array(column) for column in zip(*self._history))
        return History(y=y, u=u, d=d)

    def _columns(self, vector: NDArray, offset: int, rows: int) -> NDArray:
        n = self.config.horizon
        return vector[offset:offset + rows * n].reshape(n, rows).T

    def _shifted(self, vector: NDArray, blocks: dict[str, tuple[int, int]]) -> NDArray:
        """Warm start: every block of N columns moved one step ahead, the last one repeated."""
        parts = []
        for offset, rows in blocks.values():
            block = self._columns(vector, offset, rows)
            parts.append(np.hstack([block[:, 1:], block[:, -1:]]).T.ravel())
        return np.concatenate(parts)

    def _arguments(self, z0: NDArray, d_fc: NDArray, y_now: NDArray, u_prev: NDArray,
                   night: NDArray) -> dict[str, NDArray]:
        c, n = self.config, self.config.horizon
        rate = c.limits.rate_fraction
        w_prev = u_prev / self._u_max
        # Box bounds of the scaled inputs; CO2 at night is as low as the ramp-down allows.
        w_high = np.ones((3, n))
        w_high[0, night] = np.maximum(0.0, w_prev[0] - rate * np.arange(1, n + 1))[night]
        nz_total = self._blocks['z'][1] * n
        lbx = np.r_[np.zeros(3 * n), np.full(nz_total, -np.inf), np.zeros(_NS * n)]
        ubx = np.r_[w_high.T.ravel(), np.full(nz_total, np.inf), np.full(_NS * n, np.inf)]
        # Rate limits: the first move against the applied input, then step to step.
        move_low, move_high = np.full((3, n), -rate), np.full((3, n), rate)
        move_low[:, 0] += w_prev
        move_high[:, 0] += w_prev
        # Soft bounds on y(k+1..k+N), day or night by the forecast radiation at that step.
        tmin, tmax = c.bounds.temperature(np.r_[d_fc[1:, 0], d_fc[-1:, 0]])
        limits = {'co2_high': np.full(n, c.bounds.co2_max_ppm), 'temp_low': tmin,
                  'temp_high': tmax, 'rh_low': np.full(n, c.bounds.rh_min_pct),
                  'rh_high': np.full(n, c.bounds.rh_max_pct)}
        soft_high = np.array([sense * limits[name] / rng for name, _, sense, rng in _SOFT_ROWS])
        lbg = np.r_[move_low.T.ravel(), np.zeros(nz_total), np.full(_NS * n, -np.inf)]
        ubg = np.r_[move_high.T.ravel(), np.zeros(nz_total), soft_high.T.ravel()]
        arguments = {'x0': np.clip(self._initial_guess(z0, w_prev, d_fc), lbx, ubx),
                     'p': np.r_[z0, d_fc.ravel(), y_now[0]],
                     'lbx': lbx, 'ubx': ubx, 'lbg': lbg, 'ubg': ubg}
        if self._lam_x is not None and self._lam_g is not None:
            arguments['lam_x0'] = self._shifted(self._lam_x, self._blocks)
            arguments['lam_g0'] = self._shifted(self._lam_g, self._g_blocks)
        return arguments

    def _initial_guess(self, z0: NDArray, w_prev: NDArray, d_fc: NDArray) -> NDArray:
        n = self.config.horizon
        if self._x_opt is not None:
            return self._shifted(self._x_opt, self._blocks)
        w = np.tile(w_prev[:, None], (1, n))
        parts = [w.T.ravel()]
        if self._blocks['z'][1]:   # states along the held input, so the defects start at zero
            z, _ = self._rollout(z0, w * self._u_max[:, None], d_fc.T)
            parts.append((np.asarray(z) / self._z_scale[:, None]).T.ravel())
        parts.append(np.zeros(_NS * n))
        return np.concatenate(parts)

    def _fallback(self, u_prev: NDArray, night: bool, reason: str, iterations: int,
                  t0: float) -> tuple[NDArray[np.float64], ControlStatus]:
        """Next move of the previous plan if there is one, else hold the applied input."""
        if self._plan is not None and self._plan.shape[1] > 1:
            self._plan = np.hstack([self._plan[:, 1:], self._plan[:, -1:]])
            u, source = self._plan[:, 0], 'previous_plan'
        else:
            u, source = u_prev, 'hold'
        self._x_opt = self._lam_x = self._lam_g = None   # the next solve starts cold
        u = self.config.limits.project(u, u_prev, bool(night))
        return u, ControlStatus(False, time.perf_counter() - t0, iterations, reason, source)


class _SolveFailed(Exception):
    def __init__(self, reason: str, iterations: int):
        super().__init__(reason)
        self.reason, self.iterations = reason, iterations
