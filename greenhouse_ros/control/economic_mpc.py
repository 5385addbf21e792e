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
from typing import Any, cast, Protocol, runtime_checkable

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.control.base import ControlStatus, Measurement
from greenhouse_ros.control.codegen import compiled
from greenhouse_ros.control.constraints import BoundTightening, InputLimits, OutputBounds
from greenhouse_ros.control.prediction import History, PredictionModel
from greenhouse_ros.control.rti import NLPFunctions, RealTimeIteration
from greenhouse_ros.errors import require
from greenhouse_ros.weather.weather import NIGHT_RADIATION

SUCCESS = ('Solve_Succeeded', 'Solved_To_Acceptable_Level')
COLD_RTI_CALLS = 10
"""Real-time iteration calls (of `sqp_iterations` QP steps each) when there is no warm start."""
RTI_SUCCESS = SUCCESS + ('Maximum_Iterations_Exceeded', 'Search_Direction_Becomes_Too_Small')
"""A real-time iteration stops after its QP steps by design, or when a later step changes
nothing: both are its normal outcomes, provided it moved at all (see `RTI_NO_STEP`)."""
RTI_NO_STEP = 'no step: the QP failed or the line search rejected its step'
"""Reason of a real-time iteration that returned its starting point unchanged. sqpmethod takes
a zero step when the QP solver fails and still reports its iteration limit, so this is checked
on the iterate itself."""
SOLVERS = ('ipopt', 'rti')
RTI_METHODS = ('sqpmethod', 'direct')
HESSIANS = ('exact', 'limited-memory', 'gauss-newton')

# Soft bounds: (name, output index, sense: +1 upper / -1 lower, normalising range).
_SOFT_ROWS = (
    ('co2_high', 1, +1, 1000.0),   # ppm
    ('temp_low', 2, -1, 5.0),      # °C
    ('temp_high', 2, +1, 5.0),     # °C
    ('rh_low', 3, -1, 35.0),       # %
    ('rh_high', 3, +1, 35.0),      # %
)
_NS = len(_SOFT_ROWS)
_QUIET_QP: dict[str, dict[str, Any]] = {
    'qrqp': {'print_iter': False, 'print_header': False, 'print_info': False},
    'osqp': {'osqp': {'verbose': False}},
    'qpoases': {'printLevel': 'none'},
    'highs': {'highs': {'output_flag': False}},
    'daqp': {},
    'piqp': {'piqp': {'verbose': False}},
}


HIGHS_QP_ITERATIONS = 10_000
"""Iteration limit of one HiGHS QP. On paper-week one GRU18 QP never returned (13 minutes at
full CPU); with the limit that QP fails and the fallback chain decides. (HiGHS's time_limit
would not do: it counts the time of every solve since the solver was made.)"""


def _qp_options(c: MPCConfig) -> dict[str, Any]:
    """The QP solver's options: quiet, and HiGHS bounded in iterations and tolerant."""
    options = {key: dict(value) if isinstance(value, dict) else value
               for key, value in _QUIET_QP.get(c.qp_solver, {}).items()}
    if c.qp_solver == 'highs':
        options['highs'].update({'qp_iteration_limit': HIGHS_QP_ITERATIONS,
                                 'primal_feasibility_tolerance': c.qp_feasibility_tolerance,
                                 'dual_feasibility_tolerance': c.qp_feasibility_tolerance})
    return options


@runtime_checkable
class WindowModel(Protocol):
    """A prediction model that maps a window of feature columns (u, y, d; 11 rows, `window`
    columns) to y one step ahead; the MPC can then lift only the outputs."""

    window: int
    network: ca.Function
    y_scale: NDArray[np.float64]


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
    tightening: BoundTightening = field(default_factory=BoundTightening)
    """Margins inside the temperature minimum and RH maximum along the horizon (none by
    default: the van Henten MPC plans with the true model)."""
    shooting: str = 'multiple'
    """'multiple' (model states are decision variables) or 'single' (states eliminated)."""
    expand: bool = True
    """Expand the NLP into CasADi SX (fast for the van Henten model; large networks may
    solve faster as MX)."""
    tol: float = 1e-6
    """IPOPT convergence tolerance."""
    max_iter: int = 200
    """IPOPT iteration limit per solve."""
    mu_init: float = 1e-7
    """IPOPT's initial barrier parameter. A warm start sits next to the previous optimum, so
    a small barrier (with `warm_start_push`) lets IPOPT finish in a few iterations: MPC24's
    median solve 4.3-7.2 ms instead of 14.6-16.3 (mu_init 1e-3, IPOPT's push 1e-3) on
    paper-week, season-40, synthetic-40 and bleiswijk-autumn, the same EPI to 1e-4 and no
    more violations (README, "Where a step's time goes")."""
    warm_start_push: float = 1e-9
    """How far IPOPT moves a warm start into the interior of its bounds (its
    warm_start_bound_push, _mult_bound_push and _slack_bound_push)."""
    max_wall_time_s: float = 2.0
    """Time budget per solve [s]; beyond it the fallback acts."""
    hessian: str = 'exact'
    """'exact', 'limited-memory' (L-BFGS, IPOPT only) or 'gauss-newton' (the objective's
    Hessian alone, plus `regularization`: no second derivatives of the model, which for a
    network are most of the cost of an iteration)."""
    solver: str = 'ipopt'
    """'ipopt' (interior point, solved to `tol`) or 'rti' (real-time iteration:
    `sqp_iterations` QP steps from the shifted previous solution, by `rti_method`)."""
    sqp_iterations: int = 1
    """QP steps per sample of the real-time iteration (more when it starts cold)."""
    line_search_steps: int = 3
    """Real-time iteration: backtracking steps of the line search (0: every QP step whole)."""
    qp_solver: str = 'qrqp'
    """QP solver of the real-time iteration (one that ships with CasADi)."""
    qp_feasibility_tolerance: float = 1e-3
    """HiGHS: primal and dual feasibility tolerance of each QP, in the NLP's scaled units
    (inputs over u_max, outputs over their training span). At HiGHS's default 1e-7 its QP
    solver claimed optimality with residuals of 1e-4 and then declared most neural QPs a
    'Solve error', so sqpmethod took no step: on one day of season-40 GRU24 kept its previous
    plan on 84 of 96 steps. At 1e-3 every QP of that day was accepted; each real-time
    iteration re-linearises, so the residual of one step does not accumulate."""
    regularization: float = 1e-3
    """Gauss-Newton: weight added to the Hessian's diagonal for inputs and lifted states (a
    Levenberg-Marquardt damping of the step; the optimum does not change)."""
    parallel_threads: int = 1
    """Threads that evaluate the horizon's stages of a lifted network model at once: the
    model's one-window network mapped over the stages, or its `batched_network` split into
    that many batches (the shipped networks' casadi back-end)."""
    rti_method: str = 'sqpmethod'
    """Real-time iteration: 'sqpmethod' (CasADi's) or 'direct' (`control/rti.py`: the same
    Gauss-Newton step and line search without sqpmethod's second Jacobian per iteration)."""
    generated_code: bool = False
    """Direct real-time iteration: evaluate the NLP's functions as compiled C
    (`control/codegen.py`: built once per model and setting, about 2 minutes for GRU24, then
    cached; its step then takes 0.78-0.92 of the VM's here), or in CasADi's VM."""
    move_weight: float = 0.0
    """Quadratic penalty on the plan's input moves (each divided by u_max), in units of the
    normalised objective: smoother plans (a network's optimum can zigzag the inputs). 0: the
    paper's objective (README, "Solvers", for what it changed)."""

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
        require(self.mu_init > 0, 'mu_init', self.mu_init, '> 0')
        require(self.warm_start_push > 0, 'warm_start_push', self.warm_start_push, '> 0')
        require(self.max_wall_time_s > 0, 'max_wall_time_s', self.max_wall_time_s, '> 0')
        require(self.hessian in HESSIANS, 'hessian', self.hessian, f'one of {HESSIANS}')
        require(self.solver in SOLVERS, 'solver', self.solver, f'one of {SOLVERS}')
        require(not (self.solver == 'rti' and self.hessian == 'limited-memory'), 'hessian',
                self.hessian, "'exact' or 'gauss-newton' with solver='rti'")
        require(isinstance(self.sqp_iterations, int) and self.sqp_iterations >= 1,
                'sqp_iterations', self.sqp_iterations, 'an integer >= 1')
        require(self.regularization >= 0, 'regularization', self.regularization, '>= 0')
        require(self.move_weight >= 0, 'move_weight', self.move_weight, '>= 0')
        require(self.rti_method in RTI_METHODS, 'rti_method', self.rti_method,
                f'one of {RTI_METHODS}')
        require(not (self.solver == 'rti' and self.rti_method == 'direct'
                     and self.hessian != 'gauss-newton'),
                'hessian', self.hessian, "'gauss-newton' with rti_method='direct'")
        require(not self.generated_code or (self.solver == 'rti'
                                            and self.rti_method == 'direct'),
                'generated_code', self.generated_code,
                "only with solver='rti' and rti_method='direct'")
        # HiGHS refuses feasibility tolerances outside [1e-10, inf).
        require(self.qp_feasibility_tolerance >= 1e-10, 'qp_feasibility_tolerance',
                self.qp_feasibility_tolerance, '>= 1e-10')
        require(isinstance(self.parallel_threads, int) and self.parallel_threads >= 1,
                'parallel_threads', self.parallel_threads, 'an integer >= 1')
        b = self.bounds
        span = min(b.night_temp_c[1] - b.night_temp_c[0], b.day_temp_c[1] - b.day_temp_c[0])
        t = self.tightening
        require(max(t.temp_c) < span, 'tightening.temp_c', t.temp_c,
                f'margins below the narrowest temperature band ({span:g} °C)')
        require(max(t.temp_c) + max(t.temp_high_c) < span, 'tightening.temp_high_c',
                t.temp_high_c, f'margins that with tightening.temp_c={t.temp_c} leave some of '
                f'the narrowest temperature band ({span:g} °C)')
        require(max(t.co2_ppm) < b.co2_max_ppm, 'tightening.co2_ppm', t.co2_ppm,
                f'margins below the CO2 maximum ({b.co2_max_ppm:g} ppm)')
        require(max(self.tightening.rh_pct) < b.rh_max_pct - b.rh_min_pct, 'tightening.rh_pct',
                self.tightening.rh_pct,
                f'margins below the RH band ({b.rh_max_pct - b.rh_min_pct:g} % RH)')


class EconomicMPC:
    """Receding-horizon economic MPC over any PredictionModel (SPEC §3, §5)."""

    def __init__(self, prediction: PredictionModel, config: MPCConfig = MPCConfig()):
        self.prediction = prediction
        self.config = config
        self.name = ('mpc' if prediction.name == 'van_henten' else prediction.name) + \
            str(config.horizon)   # as wiring.controller_name
        self._u_max = config.limits.upper
        self._margins = config.tightening.margins(config.horizon)
        self._z_scale = np.asarray(prediction.z_scale, dtype=float)
        self._rollout = prediction.transition.mapaccum('rollout', config.horizon)
        self._build()
        self.reset()

    # ---- set-up: the NLP is built once; each solve changes only parameters and bounds ----
    def _build(self) -> None:
        c, n = self.config, self.config.horizon
        multiple = c.shooting == 'multiple'
        # A window model's state is a shift register of known numbers, planned inputs and
        # predicted outputs: lifting only the outputs keeps the NLP small (4 per stage).
        self._lift_outputs = multiple and isinstance(self.prediction, WindowModel)
        lifted_scale = (np.asarray(cast(WindowModel, self.prediction).y_scale, dtype=float)
                        if self._lift_outputs else self._z_scale)
        self._lifted_scale = lifted_scale
        nl = lifted_scale.size if multiple else 0
        w = ca.MX.sym('w', 3, n)
        zs = ca.MX.sym('z', nl, n)
        s = ca.MX.sym('s', _NS, n)
        z0 = ca.MX.sym('z0', self._z_scale.size)
        d = ca.MX.sym('d', 4, n)
        y1_now = ca.MX.sym('y1_now')
        u = ca.diag(ca.DM(self._u_max)) @ w
        scale_l = ca.DM(lifted_scale)
        lifted = ca.diag(scale_l) @ zs if multiple else zs
        y_next_sym = ca.MX.sym('y_next', 4, n if self._lift_outputs else 0)
        if self._lift_outputs:
            y = lifted
            windows = self._windows(z0, u, y, d)
            defects = [ca.vec((y_next_sym - y) / ca.repmat(scale_l, 1, n))]
        elif multiple:
            z_start = ca.horzcat(z0, lifted[:, :-1])
            z_next, y = self._map(self.prediction.transition)(z_start, u, d)
            defects = [ca.vec((z_next - lifted) / ca.repmat(scale_l, 1, n))]
        else:
            _, y = self._rollout(z0, u, d)
            defects = []

        scale = n * float(np.dot(c.q_u, self._u_max)) or 1.0
        cost = ca.sum2(-c.q_y * (y[0, :] - y1_now) + ca.DM(c.q_u).T @ u)
        penalty = c.slack_linear * ca.sum1(ca.sum2(s)) + c.slack_quadratic * ca.sumsqr(s)
        soft = ca.vertcat(*[sense * y[row, :] / rng - s[i, :]
                            for i, (_, row, sense, rng) in enumerate(_SOFT_ROWS)])
        moves = ca.horzcat(w[:, 0], w[:, 1:] - w[:, :-1])   # the first move is against u_prev
        x = ca.vertcat(ca.vec(w), ca.vec(zs), ca.vec(s))
        p = ca.vertcat(z0, ca.vec(d), y1_now)
        g = ca.vertcat(ca.vec(moves), *defects, ca.vec(soft))
        f = (cost + penalty) / scale
        if c.move_weight:   # moves within the plan; the first one is rate-limited only
            f += c.move_weight * ca.sumsqr(w[:, 1:] - w[:, :-1])
        options: dict[str, Any] = {'print_time': False, 'error_on_fail': False,
                                   'expand': c.expand}
        derivatives: dict[str, ca.Function] = {}
        if self._lift_outputs:
            g, derivatives = self._lifted_constraints(x, p, f, g, y_next_sym, windows)
            wanted = ('jac_g', 'grad_f') if c.solver == 'ipopt' else ('jac_fg',)
            options.update({key: derivatives[key] for key in wanted})
        nlp: dict[str, Any] = {'x': x, 'f': f, 'g': g, 'p': p}
        if c.hessian == 'gauss-newton':
            options['hess_lag'] = self._gauss_newton_hessian(x, p, f, g, 3 * n + nl * n)
        self._blocks = {'w': (0, 3), 'z': (3 * n, nl), 's': (3 * n + nl * n, _NS)}
        self._g_blocks = {'moves': (0, 3), 'defects': (3 * n, nl),
                          'soft': (3 * n + nl * n, _NS)}
        self._solver: Any   # a CasADi nlpsol, or the direct RTI called the same way
        if c.solver == 'rti' and c.rti_method == 'direct':
            self._solver = self._direct_rti(x, p, f, g, derivatives, options['hess_lag'])
            return
        if c.solver == 'ipopt':
            options.update({
                'ipopt.print_level': 0, 'ipopt.sb': 'yes',
                'ipopt.tol': c.tol, 'ipopt.acceptable_tol': max(1e-4, 10 * c.tol),
                'ipopt.max_iter': c.max_iter, 'ipopt.max_wall_time': c.max_wall_time_s,
                'ipopt.linear_solver': 'mumps', 'ipopt.warm_start_init_point': 'yes',
                'ipopt.mu_init': c.mu_init,
                **{f'ipopt.warm_start_{which}_push': c.warm_start_push
                   for which in ('bound', 'mult_bound', 'slack_bound')},
                'ipopt.hessian_approximation': ('limited-memory' if c.hessian == 'limited-memory'
                                                else 'exact')})
        else:
            options.update({
                'qpsol': c.qp_solver, 'max_iter': c.sqp_iterations, 'tol_pr': c.tol,
                'tol_du': c.tol, 'print_header': False, 'print_iteration': False,
                'print_status': False, 'hessian_approximation': 'exact',
                'max_iter_ls': c.line_search_steps,
                'qpsol_options': {'error_on_fail': False, **_qp_options(c)}})
            if c.hessian == 'exact':
                options['convexify_strategy'] = 'regularize'
        self._solver = ca.nlpsol('economic_mpc', 'ipopt' if c.solver == 'ipopt' else
                                 'sqpmethod', nlp, options)

    def _direct_rti(self, x: ca.MX, p: ca.MX, f: ca.MX, g: ca.MX,
                    derivatives: dict[str, ca.Function], hessian: ca.Function
                    ) -> RealTimeIteration:
        """The real-time iteration of `control/rti.py` over this NLP's own functions."""
        c = self.config
        jac_fg = derivatives.get('jac_fg') or ca.Function(
            'nlp_jac_fg', [x, p], [f, ca.gradient(f, x), g, ca.jacobian(g, x)])
        fg = ca.Function('nlp_fg', [x, p], [f, g])
        if c.expand:
            jac_fg, fg, hessian = jac_fg.expand(), fg.expand(), hessian.expand()
        if c.generated_code:
            jac_fg, fg = compiled(jac_fg), compiled(fg)
        return RealTimeIteration(NLPFunctions(jac_fg, fg, hessian), c.qp_solver,
                                 {'error_on_fail': False, **_qp_options(c)},
                                 iterations=c.sqp_iterations,
                                 line_search_steps=c.line_search_steps)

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

    def _lifted_constraints(self, x: ca.MX, p: ca.MX, f: ca.MX, g_of_y_next: ca.MX,
                            y_next: ca.MX, windows: ca.MX) -> tuple[ca.MX, dict[str, Any]]:
        """Constraints with the network outputs in place, and their Jacobian by the chain rule.

        Neighbouring windows share most of their entries, so CasADi's own sparse AD would
        need one sweep through all N networks per output row. Composed by hand, the Jacobian
        costs one block-diagonal Jacobian of the N independent networks: the constraints are
        linear in the network outputs and the windows are linear in x.
        """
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

    def _gauss_newton_hessian(self, x: ca.MX, p: ca.MX, f: ca.MX, g: ca.MX,
                              n_regularized: int) -> ca.Function:
        """The objective's Hessian (the quadratic slack penalty) plus a diagonal damping of
        inputs and lifted states; the model's curvature is left out."""
        hessian, _ = ca.hessian(f, x)
        damping = np.r_[np.full(n_regularized, self.config.regularization),
                        np.zeros(x.numel() - n_regularized)]
        lam_f, lam_g = ca.MX.sym('lam_f'), ca.MX.sym('lam_g', g.numel())
        value = lam_f * hessian + ca.diag(ca.DM(damping))
        # IPOPT reads the upper triangle; sqpmethod wants the whole (symmetric) matrix.
        upper = self.config.solver == 'ipopt'
        return ca.Function('gauss_newton_hessian', [x, p, lam_f, lam_g],
                           [ca.triu(value) if upper else value], ['x', 'p', 'lam_f', 'lam_g'],
                           ['triu_hess_gamma_x_x' if upper else 'hess_gamma_x_x'])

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
        history = self._history_arrays()
        warning = '; '.join(self.prediction.warnings(history, d_fc))
        try:
            z0 = np.asarray(self.prediction.initial_condition(history), float)
            if not np.all(np.isfinite(z0)):
                raise _SolveFailed('non-finite initial condition', 0)
            arguments = self._arguments(z0, d_fc, measurement.y, u_prev, night)
            solution, reason, iterations = self._solve(arguments)
            x_opt = np.asarray(solution['x'], dtype=float).ravel()
            if reason not in (SUCCESS if self.config.solver == 'ipopt' else RTI_SUCCESS):
                raise _SolveFailed(reason, iterations)
            if not np.all(np.isfinite(x_opt)):
                raise _SolveFailed('non-finite solution', iterations)
            if self.config.solver == 'rti' and np.array_equal(x_opt, arguments['x0']):
                raise _SolveFailed(RTI_NO_STEP, iterations)
            if time.perf_counter() - t0 > self.config.max_wall_time_s:
                raise _SolveFailed(f'time budget {self.config.max_wall_time_s:g} s exceeded',
                                   iterations)
        except _SolveFailed as failure:
            return self._fallback(u_prev, night[0], failure.reason, failure.iterations, t0,
                                  warning)
        except (RuntimeError, ValueError, ArithmeticError) as error:   # CasADi, model errors
            return self._fallback(u_prev, night[0], f'error: {error}', 0, t0, warning)

        self._x_opt = x_opt
        self._lam_x = np.asarray(solution['lam_x'], dtype=float).ravel()
        self._lam_g = np.asarray(solution['lam_g'], dtype=float).ravel()
        self._plan = self._columns(x_opt, *self._blocks['w']) * self._u_max[:, None]
        # The solver meets the bounds to its tolerance; projecting makes them exact.
        u = self.config.limits.project(self._plan[:, 0], u_prev, bool(night[0]))
        return u, ControlStatus(True, time.perf_counter() - t0, iterations, reason,
                                warning=warning)

    def _solve(self, arguments: dict[str, NDArray]) -> tuple[dict[str, Any], str, int]:
        """One solver call; a real-time iteration without a warm start iterates further
        (its own solution as the next start) until converged or COLD_RTI_CALLS calls."""
        calls = COLD_RTI_CALLS if self.config.solver == 'rti' and self._x_opt is None else 1
        iterations = 0
        for _ in range(calls):
            solution = self._solver(**arguments)
            stats = self._solver.stats()
            reason = str(stats.get('return_status', 'unknown'))
            iterations += int(stats.get('iter_count', 0))
            if reason != 'Maximum_Iterations_Exceeded':
                break
            arguments = {**arguments, 'x0': solution['x'], 'lam_x0': solution['lam_x'],
                         'lam_g0': solution['lam_g']}
        return solution, reason, iterations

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
        m = self._margins
        limits = {'co2_high': c.bounds.co2_max_ppm - m['co2_high'],
                  'temp_low': tmin + m['temp_low'], 'temp_high': tmax - m['temp_high'],
                  'rh_low': np.full(n, c.bounds.rh_min_pct),
                  'rh_high': c.bounds.rh_max_pct - m['rh_high']}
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
            z, y = self._rollout(z0, w * self._u_max[:, None], d_fc.T)
            lifted = np.asarray(y if self._lift_outputs else z)
            parts.append((lifted / self._lifted_scale[:, None]).T.ravel())
        parts.append(np.zeros(_NS * n))
        return np.concatenate(parts)

    def _fallback(self, u_prev: NDArray, night: bool, reason: str, iterations: int,
                  t0: float, warning: str = '') -> tuple[NDArray[np.float64], ControlStatus]:
        """Next move of the previous plan if there is one, else hold the applied input."""
        if self._plan is not None and self._plan.shape[1] > 1:
            self._plan = np.hstack([self._plan[:, 1:], self._plan[:, -1:]])
            u, source = self._plan[:, 0], 'previous_plan'
        else:
            u, source = u_prev, 'hold'
        self._x_opt = self._lam_x = self._lam_g = None   # the next solve starts cold
        u = self.config.limits.project(u, u_prev, bool(night))
        return u, ControlStatus(False, time.perf_counter() - t0, iterations, reason, source,
                                warning)


class _SolveFailed(Exception):
    def __init__(self, reason: str, iterations: int):
        super().__init__(reason)
        self.reason, self.iterations = reason, iterations
