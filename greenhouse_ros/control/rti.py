"""A real-time iteration written against the NLP's functions: one Jacobian, one QP and the
line search per iteration, nothing more.

CasADi's sqpmethod, run for one iteration, evaluates the constraint Jacobian twice: at the
start, and again at the new point only to test convergence before it stops at its iteration
limit (bench/bench_mpc_profile.py: a fifth of GRU24's step). This class takes the same step:
the QP of the Gauss-Newton model from the current point, then sqpmethod's l1-merit Armijo
backtracking (penalty 1.01 times the largest QP multiplier, c1 = 1e-4, factor 0.8, the last
trial accepted), multipliers moved by the same fraction. It is called like a CasADi nlpsol
(x0, p, lbx, ubx, lbg, ubg, lam_x0, lam_g0 → x, lam_x, lam_g, f) and reports the same
statistics keys, so the MPC treats both alike: a QP that fails leaves the point unchanged
(the MPC's "no step" check), an iteration limit is its normal outcome.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
import time
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

ARMIJO_C1 = 1e-4
BACKTRACKING = 0.8


@dataclass(frozen=True)
class NLPFunctions:
    """The NLP as the iteration needs it (x decision variables, p parameters).

    jac_fg: (x, p) -> (f, grad_f, g, jac_g); fg: (x, p) -> (f, g);
    hessian: (x, p, lam_f, lam_g) -> the Lagrangian's Hessian or an approximation of it
    (positive semi-definite: the QP solver is convex)."""

    jac_fg: ca.Function
    fg: ca.Function
    hessian: ca.Function


class RealTimeIteration:
    """`iterations` Gauss-Newton SQP steps per call from the given start, with a line search
    of `line_search_steps` trials (0: every step whole)."""

    def __init__(self, functions: NLPFunctions, qp_solver: str, qp_options: dict[str, Any],
                 iterations: int = 1, line_search_steps: int = 3):
        self._f = functions
        self._qp = ca.conic('rti_qp', qp_solver,
                            {'h': functions.hessian.sparsity_out(0),
                             'a': functions.jac_fg.sparsity_out(3)}, qp_options)
        self._nx = functions.jac_fg.size1_in(0)
        self._iterations, self._ls_steps = iterations, line_search_steps
        self._stats: dict[str, Any] = {}

    def stats(self) -> dict[str, Any]:
        return dict(self._stats)

    def get_function(self, name: str) -> ca.Function:
        """The NLP's functions under sqpmethod's names (nlp_jac_fg, nlp_fg, nlp_hess_l)."""
        functions = {'nlp_jac_fg': self._f.jac_fg, 'nlp_fg': self._f.fg,
                     'nlp_hess_l': self._f.hessian}
        if name not in functions:
            raise KeyError(f'{name!r}: the direct real-time iteration has {sorted(functions)}')
        return functions[name]

    def __call__(self, x0: Any, p: Any, lbx: Any, ubx: Any, lbg: Any, ubg: Any,
                 lam_x0: Any = None, lam_g0: Any = None) -> dict[str, Any]:
        times: dict[str, float] = defaultdict(float)
        calls: dict[str, int] = defaultdict(int)
        x = _vector(x0)
        p_dm = ca.DM(_vector(p))
        lbz, ubz = np.r_[_vector(lbx), _vector(lbg)], np.r_[_vector(ubx), _vector(ubg)]
        ng = lbz.size - self._nx
        lam = np.r_[_vector(lam_x0, self._nx), _vector(lam_g0, ng)]
        status, done, f, sigma = 'Maximum_Iterations_Exceeded', 0, float('nan'), 0.0
        unmet = 0   # line searches that took their last trial without sufficient decrease

        def timed(name: str, function: Any, *args: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return function(*args)
            finally:
                times[name] += time.perf_counter() - t0
                calls[name] += 1

        for _ in range(self._iterations):
            f_dm, grad_f, g_dm, jac_g = timed('nlp_jac_fg', self._f.jac_fg, x, p_dm)
            f, gf, g = float(f_dm), _vector(grad_f), _vector(g_dm)
            if not (np.isfinite(f) and np.all(np.isfinite(gf)) and np.all(np.isfinite(g))):
                status = 'non-finite objective or constraints at the start'
                break
            hessian = timed('nlp_hess_l', self._f.hessian, x, p_dm, 1.0, lam[self._nx:])
            z = np.r_[x, g]
            qp = timed('QP', lambda: self._qp(
                h=hessian, g=grad_f, a=jac_g, x0=0.0, lam_x0=lam[:self._nx],
                lam_a0=lam[self._nx:], lbx=lbz[:self._nx] - x, ubx=ubz[:self._nx] - x,
                lba=lbz[self._nx:] - g, uba=ubz[self._nx:] - g))
            if not self._qp.stats().get('success', False):
                status = f'QP failed: {self._qp.stats().get("return_status", "unknown")}'
                break
            dx = _vector(qp['x'])
            dlam = np.r_[_vector(qp['lam_x']), _vector(qp['lam_a'])]
            if self._ls_steps:
                sigma = max(sigma, 1.01 * float(np.max(np.abs(dlam), initial=0.0)))
                t, decreased = timed('linesearch', self._line_search, x, p_dm, f, gf, z, dx,
                                     sigma, lbz, ubz, times, calls)
                unmet += not decreased
                lam = (1.0 - t) * lam + t * dlam
                dx = t * dx
            else:
                lam = dlam
            x = x + dx
            done += 1
        self._stats = {'return_status': status, 'iter_count': done,
                       'success': status == 'Maximum_Iterations_Exceeded',
                       'line_search_unmet': unmet,
                       **{f't_wall_{k}': v for k, v in times.items()},
                       **{f'n_call_{k}': v for k, v in calls.items()}}
        return {'x': ca.DM(x), 'lam_x': ca.DM(lam[:self._nx]), 'lam_g': ca.DM(lam[self._nx:]),
                'f': f}

    def _line_search(self, x: NDArray, p: ca.DM, f: float, gf: NDArray, z: NDArray,
                     dx: NDArray, sigma: float, lbz: NDArray, ubz: NDArray,
                     times: dict[str, float], calls: dict[str, int]) -> tuple[float, bool]:
        """Step fraction t by Armijo backtracking on the l1 merit f + sigma * violation, and
        whether the merit decreased enough (else the last trial is taken, as sqpmethod does)."""
        violation = _sum_violation(z, lbz, ubz)
        merit, slope = f + sigma * violation, float(dx @ gf) - sigma * violation
        t = 1.0
        for trial in range(1, self._ls_steps + 1):
            candidate = x + t * dx
            t0 = time.perf_counter()
            f_c, g_c = self._f.fg(candidate, p)
            times['nlp_fg'] += time.perf_counter() - t0
            calls['nlp_fg'] += 1
            merit_c = float(f_c) + sigma * _sum_violation(np.r_[candidate, _vector(g_c)],
                                                          lbz, ubz)
            if np.isfinite(merit_c) and merit_c <= merit + t * ARMIJO_C1 * slope:
                return t, True
            if trial < self._ls_steps:
                t *= BACKTRACKING
        return t, False


def _vector(value: Any, size: int | None = None) -> NDArray[np.float64]:
    if value is None:
        return np.zeros(size or 0)
    return np.asarray(value, dtype=float).ravel()


def _sum_violation(z: NDArray, lower: NDArray, upper: NDArray) -> float:
    return float(np.sum(np.maximum(lower - z, 0.0)) + np.sum(np.maximum(z - upper, 0.0)))
