"""Economic MPC (SPEC §3): the receding horizon over one OCP and one solver back-end.

The problem (decision variables, objective, constraints, each step's bounds) is
`control/ocp.py`, the solvers that work on it `control/nlp_solvers.py`: this class builds both
once, then per step fills in the measured history and the forecast, warm-starts from the
shifted previous solution, checks what the solver really did, and never raises into the loop
(a failed step falls back to the previous plan, or holds the input).
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.control.base import ControlStatus, Measurement
from greenhouse_ros.control.mpc_config import HESSIANS, MPCConfig, RTI_METHODS, SOLVERS
from greenhouse_ros.control.nlp_solvers import (COLD_RTI_CALLS, make_solver, NLPSolver,
                                                RTI_NO_STEP, RTI_SUCCESS, SUCCESS)
from greenhouse_ros.control.ocp import EconomicOCP, WarmStart, WindowModel
from greenhouse_ros.control.prediction import History, PredictionModel
from greenhouse_ros.weather.weather import NIGHT_RADIATION

__all__ = ['COLD_RTI_CALLS', 'EconomicMPC', 'HESSIANS', 'MPCConfig', 'RTI_METHODS',
           'RTI_NO_STEP', 'RTI_SUCCESS', 'SOLVERS', 'SUCCESS', 'WindowModel']


class EconomicMPC:
    """Receding-horizon economic MPC over any PredictionModel (SPEC §3, §5)."""

    def __init__(self, prediction: PredictionModel, config: MPCConfig = MPCConfig(), *,
                 backend: Callable[[EconomicOCP, MPCConfig], NLPSolver] | None = None):
        """backend: a builder of the solver (`control/nlp_solvers.py`); None: the one that
        config.solver and config.rti_method name (nlp_solvers.BACKENDS)."""
        self.prediction = prediction
        self.config = config
        self.name = ('mpc' if prediction.name == 'van_henten' else prediction.name) + \
            str(config.horizon)   # as wiring.controller_name
        self.ocp = EconomicOCP(prediction, config)
        """The horizon's NLP, built once; each solve changes only parameters and bounds."""
        self.solver: NLPSolver = (make_solver(self.ocp) if backend is None
                                  else backend(self.ocp, config))
        """The solver back-end, built once for the OCP."""
        self.reset()

    def reset(self) -> None:
        """Forget the warm start and the history (a new season)."""
        self._plan: NDArray[np.float64] | None = None   # previous inputs, (3, N) [u units]
        self._warm: WarmStart | None = None   # the previous solution, the next start
        self._history: list[tuple[NDArray, NDArray, NDArray]] = []
        self._last_start: tuple[NDArray, NDArray] | None = None   # (z0, d) of the last step
        self.output_bias = np.zeros(4)
        """The filtered one-step prediction error of y [g m-2, ppm, °C, %] (config
        output_correction; zero while it is off); with correction_mode 'window_day_night'
        that of daytime steps."""
        self.night_bias = np.zeros(4)
        """...and that of night steps (correction_mode 'window_day_night' only)."""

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
        history = self._history_arrays()
        warning = '; '.join(self.prediction.warnings(history, d_fc))
        last_start, self._last_start = self._last_start, None   # kept only if z0 is good
        try:
            z0 = np.asarray(self.prediction.initial_condition(history), float)
            if not np.all(np.isfinite(z0)):
                raise _SolveFailed('non-finite initial condition', 0)
            self._correct(last_start, measurement, u_prev)
            self._last_start = (z0, d_fc[0])
            arguments = self.ocp.arguments(z0, d_fc, measurement.y, u_prev, night,
                                           self._warm, self._stage_bias(night))
            solution, reason, iterations = self.solver.solve(arguments,
                                                             cold=self._warm is None)
            x_opt = np.asarray(solution['x'], dtype=float).ravel()
            refusal = self.solver.refusal(reason, x_opt, np.asarray(arguments['x0']))
            if refusal is not None:
                raise _SolveFailed(refusal, iterations)
            if time.perf_counter() - t0 > self.config.max_wall_time_s:
                raise _SolveFailed(f'time budget {self.config.max_wall_time_s:g} s exceeded',
                                   iterations)
        except _SolveFailed as failure:
            return self._fallback(u_prev, night[0], failure.reason, failure.iterations, t0,
                                  warning)
        except (RuntimeError, ValueError, ArithmeticError) as error:   # CasADi, model errors
            return self._fallback(u_prev, night[0], f'error: {error}', 0, t0, warning)

        self._warm = WarmStart(x_opt, np.asarray(solution['lam_x'], dtype=float).ravel(),
                               np.asarray(solution['lam_g'], dtype=float).ravel())
        self._plan = self.ocp.plan(x_opt)
        # The solver meets the bounds to its tolerance; projecting makes them exact.
        u = self.config.limits.project(self._plan[:, 0], u_prev, bool(night[0]))
        return u, ControlStatus(True, time.perf_counter() - t0, iterations, reason,
                                warning=warning)

    def _correct(self, last_start: tuple[NDArray, NDArray] | None, measurement: Measurement,
                 u_prev: NDArray) -> None:
        """Filter the error of the model's one-step prediction of this measurement, from the
        last step's (z0, d) and the input applied since, into output_bias (config
        output_correction)."""
        gain = self.config.output_correction
        if not gain or last_start is None:
            return
        z_last, d_last = last_start
        _, y_hat = self.prediction.transition(z_last, u_prev, d_last)
        error = np.asarray(measurement.y, float) - np.asarray(y_hat, float).ravel()
        if not np.all(np.isfinite(error)):
            return
        if self.config.correction_mode == 'window_day_night' and d_last[0] < NIGHT_RADIATION:
            self.night_bias = (1 - gain) * self.night_bias + gain * error
        else:
            self.output_bias = (1 - gain) * self.output_bias + gain * error

    def _stage_bias(self, night: NDArray[np.bool_]) -> NDArray[np.float64] | None:
        """The correction's bias as the OCP takes it: None while it is off, (4,) for the
        bounds and 'window', (4, N) by each stage's part of the day for 'window_day_night'."""
        if not self.config.output_correction:
            return None
        if self.config.correction_mode == 'window_day_night':
            return np.where(night[None, :], self.night_bias[:, None], self.output_bias[:, None])
        return self.output_bias

    def _remember(self, measurement: Measurement, d_now: NDArray[np.float64]) -> None:
        self._history.append((np.asarray(measurement.y, float),
                              np.asarray(measurement.u_applied, float), d_now))
        del self._history[:-max(1, self.prediction.history_length)]

    def _history_arrays(self) -> History:
        y, u, d = (np.array(column) for column in zip(*self._history))
        return History(y=y, u=u, d=d)

    def _fallback(self, u_prev: NDArray, night: bool, reason: str, iterations: int,
                  t0: float, warning: str = '') -> tuple[NDArray[np.float64], ControlStatus]:
        """Next move of the previous plan if there is one, else hold the applied input."""
        if self._plan is not None and self._plan.shape[1] > 1:
            self._plan = np.hstack([self._plan[:, 1:], self._plan[:, -1:]])
            u, source = self._plan[:, 0], 'previous_plan'
        else:
            u, source = u_prev, 'hold'
        self._warm = None   # the next solve starts cold
        u = self.config.limits.project(u, u_prev, bool(night))
        return u, ControlStatus(False, time.perf_counter() - t0, iterations, reason, source,
                                warning)


class _SolveFailed(Exception):
    def __init__(self, reason: str, iterations: int):
        super().__init__(reason)
        self.reason, self.iterations = reason, iterations
