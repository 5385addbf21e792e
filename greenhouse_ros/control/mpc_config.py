"""Settings of the economic MPC (SPEC §3): its problem, and the solver that works on it.

One frozen dataclass, validated on construction; `control/ocp.py` reads the problem's fields
(horizon, weights, bounds, shooting), `control/nlp_solvers.py` the solver's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from greenhouse_ros.control.constraints import BoundTightening, InputLimits, OutputBounds
from greenhouse_ros.errors import require

SOLVERS = ('ipopt', 'rti', 'fatrop')
DRY_WEIGHT_OBJECTIVES = ('sum', 'terminal')
CORRECTION_MODES = ('bounds', 'window', 'window_day_night')
RTI_METHODS = ('sqpmethod', 'direct')
HESSIANS = ('exact', 'limited-memory', 'gauss-newton')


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
    """Time budget per solve [s]; beyond it the fallback acts. math.inf: none, for offline
    work whose result must not depend on how busy the machine is (`dataset`'s episodes)."""
    hessian: str = 'exact'
    """'exact', 'limited-memory' (L-BFGS, IPOPT only) or 'gauss-newton' (the objective's
    Hessian alone, plus `regularization`: no second derivatives of the model, which for a
    network are most of the cost of an iteration)."""
    solver: str = 'ipopt'
    """'ipopt' (interior point, solved to `tol`), 'rti' (real-time iteration:
    `sqp_iterations` QP steps from the shifted previous solution, by `rti_method`) or
    'fatrop' (an interior point that factorises stage by stage, on the OCP reordered
    stage-wise: the van Henten model by multiple shooting, exact Hessian, no move_weight;
    README, "Solvers")."""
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
    """Evaluate the NLP's functions as compiled C (`control/codegen.py`: built once per model
    and setting, then cached), or in CasADi's VM. Direct real-time iteration: about 2
    minutes' build for GRU24, its step then 0.78-0.92 of the VM's here; IPOPT (its gradient,
    constraint Jacobian and Hessian): about a minute for MPC24, its solve then 0.63-0.68 of
    the VM's (README, "Generated code for IPOPT")."""
    dry_weight_objective: str = 'sum'
    """'sum': the paper's, q_y times dry weight at every stage of the horizon; 'terminal':
    q_y (N + 1) / 2 times dry weight at its end only (the same weight as the sum for a crop
    growing at a steady rate, but no reward for growth the plan only brings forward)."""
    move_weight: float = 0.0
    """Quadratic penalty on the plan's input moves (each divided by u_max), in units of the
    normalised objective: smoother plans (a network's optimum can zigzag the inputs). 0: the
    paper's objective (README, "Solvers", for what it changed)."""
    output_correction: float = 0.0
    """Offset-free correction of the soft bounds, 0..1 (0: none). Each step the model's
    one-step prediction of the measured outputs, from the previous step's initial condition,
    the input applied and the weather, is compared with the measurement; the error is
    filtered, b <- (1 - gain) b + gain (y(k) - y_hat(k|k-1)), and every stage's soft bounds
    on CO2, temperature and RH move by -b (an output-disturbance model held constant over the
    horizon, as in DMC): a model that under-predicts humidity in the weather at hand plans
    that much further inside the RH maximum. Off in NEURAL_MPC (with the GRU of 2026-12-18 it
    changed EPI by 0.1 % and humidity violations either way); the GRU default carries 0.25
    in its checkpoint's back-off, with correction_mode 'window' and a smaller temperature
    margin (README, "Offset-free")."""
    correction_mode: str = 'bounds'
    """Where output_correction's filtered error b goes. 'bounds': every stage's soft bounds
    move by -b (above). 'window': into the prediction itself, y(k+j+1) = f(window_j) + b at
    every stage of a window model's lifted roll-out, and so into the windows after it: a
    model whose one-step error is biased drifts by that bias a step along the horizon, which
    this corrects where the bound shift moves only a constant; the bounds stay put.
    'window_day_night': the same with two filters, one fed by the errors of daytime steps and
    one by those of night steps (by the radiation of the weather the prediction was made
    with), each stage taking the bias of its own part of the day by the forecast: a model's
    bias by day need not be its bias at night (the GRU default's CO2: +8 ppm a step by day,
    -2 at night, in its own `paper-week` loop, `bench/bench_closed_loop_bias.py`); measured,
    it gained nothing over 'window' there (models/MODEL_CARD.md)."""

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
        require(not (self.solver == 'fatrop' and self.hessian != 'exact'), 'hessian',
                self.hessian, "'exact' with solver='fatrop'")
        require(not (self.solver == 'fatrop' and self.shooting != 'multiple'), 'shooting',
                self.shooting, "'multiple' with solver='fatrop'")
        require(not (self.solver == 'fatrop' and self.move_weight), 'move_weight',
                self.move_weight, "0 with solver='fatrop'")
        require(isinstance(self.sqp_iterations, int) and self.sqp_iterations >= 1,
                'sqp_iterations', self.sqp_iterations, 'an integer >= 1')
        require(self.regularization >= 0, 'regularization', self.regularization, '>= 0')
        require(self.move_weight >= 0, 'move_weight', self.move_weight, '>= 0')
        require(0 <= self.output_correction <= 1, 'output_correction', self.output_correction,
                'in [0, 1]')
        require(self.correction_mode in CORRECTION_MODES, 'correction_mode',
                self.correction_mode, f'one of {CORRECTION_MODES}')
        require(self.dry_weight_objective in DRY_WEIGHT_OBJECTIVES, 'dry_weight_objective',
                self.dry_weight_objective, f'one of {DRY_WEIGHT_OBJECTIVES}')
        require(self.rti_method in RTI_METHODS, 'rti_method', self.rti_method,
                f'one of {RTI_METHODS}')
        require(not (self.solver == 'rti' and self.rti_method == 'direct'
                     and self.hessian != 'gauss-newton'),
                'hessian', self.hessian, "'gauss-newton' with rti_method='direct'")
        require(not self.generated_code or self.solver == 'ipopt'
                or (self.solver == 'rti' and self.rti_method == 'direct'),
                'generated_code', self.generated_code,
                "only with solver='ipopt', or solver='rti' and rti_method='direct'")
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
