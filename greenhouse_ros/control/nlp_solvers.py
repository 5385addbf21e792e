"""Solver back-ends of the economic OCP (`control/ocp.py`), one builder per solver.

Each builder takes one EconomicOCP and its MPCConfig and returns an `NLPSolver`: a function
called like a CasADi nlpsol (x0, p, bounds, multipliers -> x, lam_x, lam_g, f, with `stats()`),
the return statuses that count as a solution, and whether it is a real-time iteration (which
must move, and iterates further from a cold start). The MPC (`control/economic_mpc.py`) only
calls `solve` and `refusal`; a new solver enters as a builder in BACKENDS, beside one
formulation, not as a branch in the MPC.

- 'ipopt': interior point on the exact Hessian (or L-BFGS, or Gauss-Newton), solved to `tol`;
  its derivatives optionally as compiled C (`generated_code`).
- 'rti-sqpmethod': CasADi's sqpmethod for `sqp_iterations` QP steps from the shifted plan.
- 'rti-direct': the same step by `control/rti.py`, without sqpmethod's second Jacobian per
  iteration, optionally as compiled C (`generated_code`, `control/codegen.py`).
- 'fatrop': fatrop's interior point on the exact Hessian, a Riccati recursion over the
  stages of the OCP reordered stage-wise (`control/stage_wise.py`); the van Henten model only.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Callable

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.control.codegen import compiled
from greenhouse_ros.control.mpc_config import MPCConfig
from greenhouse_ros.control.ocp import EconomicOCP
from greenhouse_ros.control.rti import NLPFunctions, RealTimeIteration
from greenhouse_ros.control.stage_wise import StageWiseProblem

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


def qp_options(c: MPCConfig) -> dict[str, Any]:
    """The QP solver's options: quiet, and HiGHS bounded in iterations and tolerant."""
    options = {key: dict(value) if isinstance(value, dict) else value
               for key, value in _QUIET_QP.get(c.qp_solver, {}).items()}
    if c.qp_solver == 'highs':
        options['highs'].update({'qp_iteration_limit': HIGHS_QP_ITERATIONS,
                                 'primal_feasibility_tolerance': c.qp_feasibility_tolerance,
                                 'dual_feasibility_tolerance': c.qp_feasibility_tolerance})
    return options


@dataclass
class NLPSolver:
    """A solver built for one OCP."""

    name: str
    function: Any
    """Called like a CasADi nlpsol: (**arguments) -> solution; `stats()`, `get_function()`."""
    success: tuple[str, ...]
    """Return statuses that count as a solution."""
    real_time: bool
    """A real-time iteration: a step that does not move is no solution (RTI_NO_STEP), and a
    cold start iterates further (COLD_RTI_CALLS)."""

    def get_function(self, name: str) -> ca.Function:
        return self.function.get_function(name)

    def solve(self, arguments: dict[str, Any], *, cold: bool
              ) -> tuple[dict[str, Any], str, int]:
        """(solution, return status, iterations) of one sample; a real-time iteration
        without a warm start iterates further (its own solution as the next start) until
        converged or COLD_RTI_CALLS calls."""
        calls = COLD_RTI_CALLS if self.real_time and cold else 1
        iterations = 0
        for _ in range(calls):
            solution = self.function(**arguments)
            stats = self.function.stats()
            reason = str(stats.get('return_status', 'unknown'))
            iterations += int(stats.get('iter_count', 0))
            if reason != 'Maximum_Iterations_Exceeded':
                break
            arguments = {**arguments, 'x0': solution['x'], 'lam_x0': solution['lam_x'],
                         'lam_g0': solution['lam_g']}
        return solution, reason, iterations

    def refusal(self, reason: str, x: NDArray[np.float64], x0: NDArray[np.float64]
                ) -> str | None:
        """Why a solve with this status and solution is no solution, or None."""
        if reason not in self.success:
            return reason
        if not np.all(np.isfinite(x)):
            return 'non-finite solution'
        if self.real_time and np.array_equal(x, x0):
            return RTI_NO_STEP
        return None


def _base_options(ocp: EconomicOCP, wanted: tuple[str, ...]) -> dict[str, Any]:
    """nlpsol options every CasADi solver here shares, with the OCP's own derivatives."""
    options: dict[str, Any] = {'print_time': False, 'error_on_fail': False,
                               'expand': ocp.config.expand}
    options.update({key: ocp.derivatives[key] for key in wanted if key in ocp.derivatives})
    if ocp.config.hessian == 'gauss-newton':
        options['hess_lag'] = ocp.gauss_newton_hessian(
            upper_triangle=ocp.config.solver == 'ipopt')
    return options


def _compiled_ipopt_functions(ocp: EconomicOCP) -> dict[str, ca.Function]:
    """IPOPT's derivative functions (gradient, constraint Jacobian and, unless L-BFGS, the
    upper triangle of the Lagrangian's Hessian) as compiled C (`control/codegen.py`): for
    MPC24 they are two fifths of a solve in the VM (README, "Generated code for IPOPT")."""
    x, p, f, g = ocp.x, ocp.p, ocp.f, ocp.g
    functions = {
        'grad_f': ocp.derivatives.get('grad_f') or ca.Function(
            'nlp_grad_f', [x, p], [f, ca.gradient(f, x)], ['x', 'p'], ['f', 'grad_f_x']),
        'jac_g': ocp.derivatives.get('jac_g') or ca.Function(
            'nlp_jac_g', [x, p], [g, ca.jacobian(g, x)], ['x', 'p'], ['g', 'jac_g_x'])}
    if ocp.config.hessian == 'gauss-newton':
        functions['hess_lag'] = ocp.gauss_newton_hessian(upper_triangle=True)
    elif ocp.config.hessian == 'exact':
        lam_f, lam_g = ca.MX.sym('lam_f'), ca.MX.sym('lam_g', g.numel())
        hessian, _ = ca.hessian(lam_f * f + ca.dot(lam_g, g), x)
        functions['hess_lag'] = ca.Function(
            'nlp_hess_l', [x, p, lam_f, lam_g], [ca.triu(hessian)],
            ['x', 'p', 'lam_f', 'lam_g'], ['triu_hess_gamma_x_x'])
    if ocp.config.expand:
        functions = {key: function.expand() for key, function in functions.items()}
    return {key: compiled(function) for key, function in functions.items()}


def ipopt(ocp: EconomicOCP, c: MPCConfig) -> NLPSolver:
    options = _base_options(ocp, ('jac_g', 'grad_f'))
    if c.generated_code:
        options.update(_compiled_ipopt_functions(ocp))
    options.update({
        'ipopt.print_level': 0, 'ipopt.sb': 'yes',
        'ipopt.tol': c.tol, 'ipopt.acceptable_tol': max(1e-4, 10 * c.tol),
        'ipopt.max_iter': c.max_iter, 'ipopt.linear_solver': 'mumps',
        'ipopt.warm_start_init_point': 'yes', 'ipopt.mu_init': c.mu_init,
        **{f'ipopt.warm_start_{which}_push': c.warm_start_push
           for which in ('bound', 'mult_bound', 'slack_bound')},
        'ipopt.hessian_approximation': ('limited-memory' if c.hessian == 'limited-memory'
                                        else 'exact')})
    if math.isfinite(c.max_wall_time_s):   # none: IPOPT's own default (no limit)
        options['ipopt.max_wall_time'] = c.max_wall_time_s
    return NLPSolver('ipopt', ca.nlpsol('economic_mpc', 'ipopt', ocp.nlp, options), SUCCESS,
                     real_time=False)


def rti_sqpmethod(ocp: EconomicOCP, c: MPCConfig) -> NLPSolver:
    options = _base_options(ocp, ('jac_fg',))
    options.update({
        'qpsol': c.qp_solver, 'max_iter': c.sqp_iterations, 'tol_pr': c.tol,
        'tol_du': c.tol, 'print_header': False, 'print_iteration': False,
        'print_status': False, 'hessian_approximation': 'exact',
        'max_iter_ls': c.line_search_steps,
        'qpsol_options': {'error_on_fail': False, **qp_options(c)}})
    if c.hessian == 'exact':
        options['convexify_strategy'] = 'regularize'
    return NLPSolver('rti-sqpmethod', ca.nlpsol('economic_mpc', 'sqpmethod', ocp.nlp, options),
                     RTI_SUCCESS, real_time=True)


def rti_direct(ocp: EconomicOCP, c: MPCConfig) -> NLPSolver:
    """The real-time iteration of `control/rti.py` over the OCP's own functions."""
    x, p, f, g = ocp.x, ocp.p, ocp.f, ocp.g
    jac_fg = ocp.derivatives.get('jac_fg') or ca.Function(
        'nlp_jac_fg', [x, p], [f, ca.gradient(f, x), g, ca.jacobian(g, x)])
    fg = ca.Function('nlp_fg', [x, p], [f, g])
    hessian = ocp.gauss_newton_hessian(upper_triangle=False)
    if c.expand:
        jac_fg, fg, hessian = jac_fg.expand(), fg.expand(), hessian.expand()
    if c.generated_code:
        jac_fg, fg = compiled(jac_fg), compiled(fg)
    iteration = RealTimeIteration(NLPFunctions(jac_fg, fg, hessian), c.qp_solver,
                                  {'error_on_fail': False, **qp_options(c)},
                                  iterations=c.sqp_iterations,
                                  line_search_steps=c.line_search_steps)
    return NLPSolver('rti-direct', iteration, RTI_SUCCESS, real_time=True)


class StageWiseSolver:
    """A CasADi nlpsol over the stage-wise problem, called with and answering in the OCP's
    order; its statistics say 'Solve_Succeeded' when the solver reports success, else
    'fatrop return flag <flag>'."""

    def __init__(self, problem: StageWiseProblem, solver: ca.Function):
        self.problem, self.solver = problem, solver

    def __call__(self, **arguments: Any) -> dict[str, Any]:
        solution = self.solver(**self.problem.arguments(arguments))
        return self.problem.solution(solution)

    def stats(self) -> dict[str, Any]:
        stats = dict(self.solver.stats())
        stats['return_status'] = ('Solve_Succeeded' if stats.get('success') else
                                  f"fatrop return flag {stats.get('return_status')}")
        return stats

    def get_function(self, name: str) -> ca.Function:
        return self.solver.get_function(name)


def fatrop(ocp: EconomicOCP, c: MPCConfig) -> NLPSolver:
    """fatrop on the OCP reordered stage-wise, with IPOPT's warm-start settings: the
    barrier starts at `mu_init` and the start moves `warm_start_push` into its bounds."""
    problem = StageWiseProblem(ocp)
    s = problem.structure
    options: dict[str, Any] = {
        'print_time': False, 'error_on_fail': False, 'expand': c.expand,
        'structure_detection': 'manual', 'N': s.horizon, 'nx': s.nx, 'nu': s.nu, 'ng': s.ng,
        'fatrop': {'print_level': 0, 'tolerance': c.tol, 'max_iter': c.max_iter,
                   'mu_init': c.mu_init, 'bound_push': c.warm_start_push,
                   'bound_frac': c.warm_start_push}}
    solver = ca.nlpsol('economic_mpc', 'fatrop', problem.nlp, options)
    return NLPSolver('fatrop', StageWiseSolver(problem, solver), SUCCESS, real_time=False)


BACKENDS: dict[str, Callable[[EconomicOCP, MPCConfig], NLPSolver]] = {
    'ipopt': ipopt, 'rti-sqpmethod': rti_sqpmethod, 'rti-direct': rti_direct,
    'fatrop': fatrop}
"""Builders by back-end name (`backend_name(config)`)."""


def backend_name(c: MPCConfig) -> str:
    """The back-end an MPCConfig asks for: its `solver`, and for 'rti' its `rti_method`."""
    return f'rti-{c.rti_method}' if c.solver == 'rti' else c.solver


def make_solver(ocp: EconomicOCP) -> NLPSolver:
    """The solver of `ocp` its config names."""
    return BACKENDS[backend_name(ocp.config)](ocp, ocp.config)
