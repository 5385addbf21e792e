"""The neural MPC's back-ends and solvers, measured side by side in one run.

Usage: python bench/bench_neural_mpc.py [--days 1] [--arch gru] [--horizon 24] [--solvers]
       [--repeat R]
Runs the closed loop on the embedded synthetic default (from 2014-02-09) with the shipped
network for each variant and prints the median / p90 solve time per step, the scores that the
solver choice moves (EPI, violations, dry matter), and each variant's time ratio to the
default (casadi back-end, real-time iteration). Without --solvers: the back-end variants
only. With --repeat R the variants run R times in turn and the times pool every run's steps;
the scores are the last run's (a run is deterministic).
The variants run bare, without the van Henten MPC behind them: a failed or late solve applies
the variant's own previous plan (or holds the input), and the fallback column counts them.
"""

import argparse
from dataclasses import replace
import time
from typing import Any

import numpy as np

from greenhouse_ros.closed_loop import run_closed_loop
from greenhouse_ros.control import EconomicMPC
from greenhouse_ros.learning.default_models import load_default
from greenhouse_ros.learning.neural_prediction import NeuralPrediction
from greenhouse_ros.scores import score
from greenhouse_ros.wiring import make_weather, NEURAL_MPC, neural_mpc_config

GENEROUS_S = 60.0
"""Time budget per solve of most variants: long enough that the cold start after a fallback
(ten real-time iterations; seconds with l4casadi) does not fall back again."""
PRODUCTION_S = NEURAL_MPC.max_wall_time_s
"""IPOPT gets the production budget, so that its fallback share says how often it misses it
(and the run ends in minutes)."""
BACKENDS = {
    'casadi back-end, RTI (default)': ('casadi', NEURAL_MPC, GENEROUS_S),
    'casadi, stages mapped, 2 threads': ('casadi-mapped', NEURAL_MPC, GENEROUS_S),
    'casadi, stages mapped, 1 thread': ('casadi-mapped', replace(NEURAL_MPC, parallel_threads=1),
                                        GENEROUS_S),
    'l4casadi back-end, RTI': ('l4casadi', NEURAL_MPC, GENEROUS_S),
}
"""Both back-ends evaluate the N stages' windows as one batched network by default
(`NeuralPrediction.batched_network`); 'casadi-mapped' is the casadi back-end with its
one-window network mapped over the stages on `parallel_threads` threads, as before
2026-12-18."""
SOLVERS = {
    'casadi, RTI, HiGHS at its own 1e-7 tolerance': ('casadi', replace(
        NEURAL_MPC, qp_feasibility_tolerance=1e-7), GENEROUS_S),
    "casadi, RTI by CasADi's sqpmethod": ('casadi', replace(NEURAL_MPC, rti_method='sqpmethod'),
                                          GENEROUS_S),
    'casadi, RTI without line search': ('casadi', replace(NEURAL_MPC, line_search_steps=0),
                                        GENEROUS_S),
    'casadi, RTI 2 SQP steps': ('casadi', replace(NEURAL_MPC, sqp_iterations=2), GENEROUS_S),
    'casadi, RTI, OSQP': ('casadi', replace(NEURAL_MPC, qp_solver='osqp'), GENEROUS_S),
    'casadi, IPOPT Gauss-Newton to 1e-4': ('casadi', replace(NEURAL_MPC, solver='ipopt',
                                                             max_iter=50), PRODUCTION_S),
    'casadi, IPOPT L-BFGS to 1e-4': ('casadi', replace(NEURAL_MPC, solver='ipopt',
                                                       hessian='limited-memory', max_iter=50),
                                     PRODUCTION_S),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--days', type=float, default=1.0)
    parser.add_argument('--arch', choices=('gru', 'lstm'), default='gru')
    parser.add_argument('--horizon', type=int, default=24)
    parser.add_argument('--solvers', action='store_true', help='also the solver variants')
    parser.add_argument('--repeat', type=int, default=1,
                        help='run the variants R times in turn; times are the median over all '
                        "R runs' steps (the machine's speed drifts within minutes)")
    args = parser.parse_args()
    weather = make_weather('synthetic', days=args.days)
    predictor = load_default(args.arch)
    tightening = neural_mpc_config(args.arch).tightening
    variants = {**BACKENDS, **(SOLVERS if args.solvers else {})}
    print(f'{args.arch.upper()}{args.horizon} on {args.days:g} synthetic days '
          f'({len(weather)} steps), {args.repeat} run(s) of each variant in turn')
    times: dict[str, list[np.ndarray]] = {label: [] for label in variants}
    last: dict[str, tuple[Any, float]] = {}
    for _ in range(args.repeat):
        for label, (backend, config, budget_s) in variants.items():
            prediction = NeuralPrediction(   # l4casadi: a cached build
                predictor, backend=backend.removesuffix('-mapped'),
                batched=not backend.endswith('-mapped'))
            # the model's own back-off (wiring.neural_mpc_config) under every variant
            mpc = EconomicMPC(prediction, replace(config, horizon=args.horizon,
                                                  tightening=tightening,
                                                  max_wall_time_s=budget_s))
            t0 = time.perf_counter()
            trajectory = run_closed_loop(mpc, weather, forecast_steps=args.horizon)
            times[label].append(trajectory.solve_time_s[:-1])
            last[label] = (score(trajectory), time.perf_counter() - t0)
    print(f'{"variant":38s} {"median ms":>9s} {"p90 ms":>7s} {"ratio":>6s} {"fallb %":>7s} '
          f'{"EPI":>6s} {"hum %":>6s} {"temp %":>6s} {"DM g/m2":>7s}')
    reference = None
    for label, runs in times.items():
        steps = 1000 * np.concatenate(runs)
        median, p90 = float(np.median(steps)), float(np.percentile(steps, 90))
        reference = reference or median
        s, wall = last[label]
        print(f'{label:38s} {median:9.1f} {p90:7.1f} {median / reference:6.2f} '
              f'{s.fallback_pct:7.1f} {s.epi_hfl_m2:6.3f} {s.hum_violation_pct:6.2f} '
              f'{s.temp_violation_pct:6.2f} {s.dry_matter_g_m2:7.2f}   ({wall:.0f} s)',
              flush=True)


if __name__ == '__main__':
    main()
