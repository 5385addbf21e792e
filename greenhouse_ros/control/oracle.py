"""The oracle: a whole scenario as one optimal-control problem, the upper bound of EPI.

With the true model (van Henten's RK4, the simulator's own step) and the whole weather known,
the inputs of every step are chosen at once to maximise the economic performance index (SPEC
§6) under the MPC's input limits (box, rate including the first move, no CO2 at night) and the
MPC's output bounds (CO2, temperature band by day and night, humidity), soft with an exact
penalty so large that a bound gives way only where no input can keep it. IPOPT (MUMPS) solves
it by multiple shooting, every stage's state a decision variable, from the thermostat's
trajectory as the first guess. No controller of the same plant, weather, limits and bounds can
score a higher EPI (up to the local optimum IPOPT finds), so a table reads each controller as a
share of it.

As a controller it solves once, at the first step, from the measured state, and then applies
its plan; the closed loop replays the same model, so the trajectory is the plan. A scenario too
long for one problem is solved in consecutive windows (`OracleConfig.window_days`), each from the
end state of the previous one with an overlap that is planned and then dropped.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import time

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.control.base import ControlStatus, Measurement
from greenhouse_ros.control.constraints import InputLimits, OutputBounds
from greenhouse_ros.control.economics import C_CO2, C_HEAT, C_PRI2
from greenhouse_ros.control.rule_based import RuleBasedController
from greenhouse_ros.errors import require
from greenhouse_ros.plant.integrate import rk4, STEP_S
from greenhouse_ros.plant.plant import casadi_step, VanHentenPlant
from greenhouse_ros.plant.van_henten import output, state_from_output
from greenhouse_ros.weather.weather import NIGHT_RADIATION, Weather

# Soft bounds: (output index, sense: +1 upper / -1 lower, normalising range), as the MPC's.
_SOFT = ((1, +1, 1000.0), (2, -1, 5.0), (2, +1, 5.0), (3, -1, 35.0), (3, +1, 35.0))
_X_SCALE = np.array([0.1, 1e-3, 15.0, 1e-2])   # kg m-2, kg m-3, °C, kg m-3


@dataclass(frozen=True)
class OracleConfig:
    """Settings of the oracle; the limits and bounds are the MPC's by default."""

    limits: InputLimits = field(default_factory=InputLimits)
    bounds: OutputBounds = field(default_factory=OutputBounds)
    penalty_hfl: float = 1.0
    """Exact (linear) penalty per range-normalised unit of bound violation per step
    [Hfl m-2]: 0.2 Hfl m-2 for 1 °C below the minimum for 15 minutes, where a whole season's
    heating costs about 0.5."""
    penalty_quadratic_hfl: float = 10.0
    """A quadratic penalty on the same, for the solver's conditioning [Hfl m-2]."""
    tol: float = 1e-7
    """IPOPT tolerance (on the objective in Hfl m-2, of order one)."""
    max_iter: int = 3000
    window_days: float = 0.0
    """Solve in windows of this many days (0: the whole scenario at once)."""
    overlap_days: float = 2.0
    """Windows: each plans this much beyond its end, then keeps only its own days."""

    def __post_init__(self) -> None:
        require(self.penalty_hfl > 0, 'penalty_hfl', self.penalty_hfl, '> 0')
        require(self.penalty_quadratic_hfl >= 0, 'penalty_quadratic_hfl',
                self.penalty_quadratic_hfl, '>= 0')
        require(self.tol > 0, 'tol', self.tol, '> 0')
        require(self.max_iter >= 1, 'max_iter', self.max_iter, '>= 1')
        require(self.window_days >= 0, 'window_days', self.window_days, '>= 0')
        require(self.overlap_days >= 0, 'overlap_days', self.overlap_days, '>= 0')


@dataclass
class OraclePlan:
    """The solved inputs u (N, 3) and states x (N + 1, 4), and how the solver ended."""

    u: NDArray[np.float64]
    x: NDArray[np.float64]
    reasons: list[str]
    iterations: int
    seconds: float

    @property
    def ok(self) -> bool:
        return all(r in ('Solve_Succeeded', 'Solved_To_Acceptable_Level') for r in self.reasons)


def solve_oracle(weather: Weather, x0: NDArray[np.float64], u_prev: NDArray[np.float64],
                 config: OracleConfig = OracleConfig(), *, steps: int | None = None
                 ) -> OraclePlan:
    """The EPI-optimal inputs over `steps` (default all) of `weather` from state x0 with u_prev
    in force before the first step."""
    n = len(weather) if steps is None else int(steps)
    require(1 <= n <= len(weather), 'steps', n, f'in [1, {len(weather)}]')
    t0 = time.perf_counter()
    d = weather.forecast(0, n + 1)
    if not config.window_days:
        u, x, reason, iterations = _solve_window(d, x0, u_prev, n, config)
        return OraclePlan(u, x, [reason], iterations, time.perf_counter() - t0)
    per_window = int(round(config.window_days * 86400 / weather.step_s))
    overlap = int(round(config.overlap_days * 86400 / weather.step_s))
    require(per_window >= 1, 'window_days', config.window_days, 'at least one step')
    us, xs, reasons, total = [], [x0[None]], [], 0
    x_start, u_last = np.asarray(x0, float), np.asarray(u_prev, float)
    for first in range(0, n, per_window):
        keep = min(per_window, n - first)
        planned = min(keep + overlap, n - first)
        u, x, reason, iterations = _solve_window(d[first:first + planned + 1], x_start, u_last,
                                                 planned, config)
        us.append(u[:keep])
        xs.append(x[1:keep + 1])
        reasons.append(reason)
        total += iterations
        x_start, u_last = x[keep], u[keep - 1]
    return OraclePlan(np.vstack(us), np.vstack(xs), reasons, total, time.perf_counter() - t0)


def _solve_window(d: NDArray[np.float64], x0: NDArray[np.float64], u_prev: NDArray[np.float64],
                  n: int, c: OracleConfig) -> tuple[NDArray, NDArray, str, int]:
    """One IPOPT solve over n steps with disturbances d (n + 1, 4)."""
    u_max = c.limits.upper
    rate = c.limits.rate_fraction
    w = ca.MX.sym('w', 3, n)           # inputs / u_max
    z = ca.MX.sym('z', 4, n)           # x(1..n) / _X_SCALE
    s = ca.MX.sym('s', len(_SOFT), n)  # slacks of y(1..n), range-normalised
    u = ca.diag(ca.DM(u_max)) @ w
    x_next_scaled = ca.diag(ca.DM(_X_SCALE)) @ z
    x_start = ca.horzcat(ca.DM(x0), x_next_scaled[:, :-1])
    step = casadi_step().map(n)
    x_pred, y_next = step(x_start, u, ca.DM(d[:n].T))
    defects = (x_pred - x_next_scaled) / ca.repmat(ca.DM(_X_SCALE), 1, n)
    soft = ca.vertcat(*[sense * y_next[row, :] / scale - s[i, :]
                        for i, (row, sense, scale) in enumerate(_SOFT)])
    moves = ca.horzcat(w[:, 0] - ca.DM(u_prev / u_max), w[:, 1:] - w[:, :-1])
    # -EPI (without its constant) plus the penalties, all in Hfl m-2.
    cost = (-C_PRI2 * x_next_scaled[0, -1]
            + STEP_S * ca.sum2(C_HEAT * u[2, :] + C_CO2 * 1e-6 * u[0, :])
            + c.penalty_hfl * ca.sum1(ca.sum2(s)) + c.penalty_quadratic_hfl * ca.sumsqr(s))
    nlp = {'x': ca.vertcat(ca.vec(w), ca.vec(z), ca.vec(s)), 'f': cost,
           'g': ca.vertcat(ca.vec(defects), ca.vec(moves), ca.vec(soft))}
    solver = ca.nlpsol('oracle', 'ipopt', nlp, {
        'expand': True, 'print_time': False, 'error_on_fail': False,
        'ipopt.print_level': 0, 'ipopt.sb': 'yes', 'ipopt.linear_solver': 'mumps',
        'ipopt.tol': c.tol, 'ipopt.max_iter': c.max_iter})
    night = d[:n, 0] < NIGHT_RADIATION
    w_high = np.ones((3, n))
    w_high[0, night] = 0.0   # no CO2 at night; the plan ramps down before dusk
    tmin, tmax = c.bounds.temperature(d[1:n + 1, 0])
    limits = [np.full(n, c.bounds.co2_max_ppm), tmin, tmax, np.full(n, c.bounds.rh_min_pct),
              np.full(n, c.bounds.rh_max_pct)]
    soft_high = np.array([sense * limit / scale for (_, sense, scale), limit
                          in zip(_SOFT, limits)])
    lbx = np.r_[np.zeros(3 * n), np.full(4 * n, -np.inf), np.zeros(len(_SOFT) * n)]
    ubx = np.r_[w_high.T.ravel(), np.full(4 * n, np.inf), np.full(len(_SOFT) * n, np.inf)]
    lbg = np.r_[np.zeros(4 * n), np.full(3 * n, -rate), np.full(len(_SOFT) * n, -np.inf)]
    ubg = np.r_[np.zeros(4 * n), np.full(3 * n, rate), soft_high.T.ravel()]
    guess_u, guess_x = _thermostat_guess(d, x0, u_prev, n, c)
    guess_y = np.asarray(output(guess_x[1:].T)).T
    guess_s = np.maximum(0.0, np.array([sense * guess_y[:, row] / scale for row, sense, scale
                                        in _SOFT]) - soft_high)
    x_guess = np.r_[(guess_u / u_max).ravel(), (guess_x[1:] / _X_SCALE).ravel(),
                    guess_s.T.ravel()]
    solution = solver(x0=np.clip(x_guess, lbx, ubx), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    stats = solver.stats()
    x_opt = np.asarray(solution['x'], dtype=float).ravel()
    plan_u = np.clip(x_opt[:3 * n].reshape(n, 3) * u_max, 0.0, u_max)
    plan_u[night, 0] = 0.0
    # The states the simulator gives for the plan (the solver's agree to its tolerance).
    states = np.empty((n + 1, 4))
    states[0] = x0
    plant = VanHentenPlant()
    for k in range(n):
        states[k + 1], _ = plant.step(states[k], plan_u[k], d[k])
    return plan_u, states, str(stats.get('return_status', 'unknown')), int(
        stats.get('iter_count', 0))


def _thermostat_guess(d: NDArray[np.float64], x0: NDArray[np.float64],
                      u_prev: NDArray[np.float64], n: int, c: OracleConfig
                      ) -> tuple[NDArray, NDArray]:
    """The thermostat's inputs and states over the window: a first guess that keeps the
    climate near its bounds."""
    rule = RuleBasedController()
    x = np.empty((n + 1, 4))
    u = np.empty((n, 3))
    x[0], applied = x0, np.asarray(u_prev, float)
    for k in range(n):
        y = np.asarray(output(x[k]), dtype=float)
        u[k], _ = rule.act(Measurement(k, y, applied), d[k:k + 1])
        x[k + 1] = np.asarray(rk4(x[k], u[k], d[k]), dtype=float)
        applied = u[k]
    return u, x


class OracleController:
    """The oracle as a controller: solves the whole scenario at its first step, then applies
    the plan step by step. It needs the scenario's weather up front."""

    name = 'oracle'

    def __init__(self, weather: Weather, config: OracleConfig = OracleConfig()):
        self.weather = weather
        self.config = config
        self.plan: OraclePlan | None = None

    def act(self, measurement: Measurement,
            forecast: NDArray[np.float64]) -> tuple[NDArray[np.float64], ControlStatus]:
        t0 = time.perf_counter()
        k = int(measurement.step)
        if self.plan is None:
            x0 = np.asarray(state_from_output(np.asarray(measurement.y, float)), dtype=float)
            remaining = Weather(self.weather.d[k:], None, self.weather.source,
                                self.weather.step_s) if k else self.weather
            self.plan = solve_oracle(remaining, x0, np.asarray(measurement.u_applied, float),
                                     self.config)
            self._first = k
        j = k - self._first
        plan = self.plan
        if not 0 <= j < len(plan.u):
            return (np.asarray(measurement.u_applied, float),
                    ControlStatus(False, time.perf_counter() - t0, 0,
                                  f'step {k} is beyond the plan of {len(plan.u)} steps',
                                  'hold'))
        warnings = [] if plan.ok else ['the solver did not converge: the plan is its last '
                                       'iterate']
        if forecast.shape[0] and k < len(self.weather) and \
                not np.allclose(forecast[0], self.weather.d[k]):
            warnings.append(f'step {k}: the forecast is not the weather the oracle planned with')
        # Its own decision either way (ok); the reason says how the solver ended.
        return plan.u[j].copy(), ControlStatus(
            True, (plan.seconds if j == 0 else 0.0) + time.perf_counter() - t0,
            plan.iterations if j == 0 else 0, '; '.join(sorted(set(plan.reasons))),
            warning='; '.join(warnings))
