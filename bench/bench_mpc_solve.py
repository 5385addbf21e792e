"""Solve time of the van Henten economic MPC, and its variants measured side by side.

Usage: python bench/bench_mpc_solve.py [--days 40] [--generated-code] [--variants]
Runs the closed loop on the embedded synthetic default (from 2014-02-09) and prints the
median / p95 solve time per step; with --variants also generated C, single shooting, L-BFGS
and fatrop (the stage-wise interior point) on the first day (or --variant-days), with their
time ratio to the default, iterations, fallbacks, EPI and set-up time measured in the same
run (the C build, about a minute the first time, is cached, counted in the set-up and not in
the solve times).
"""

import argparse
from dataclasses import dataclass
from datetime import datetime
import time

import numpy as np

from greenhouse_ros.closed_loop import run_closed_loop
from greenhouse_ros.control import EconomicMPC, MPCConfig, VanHentenPrediction
from greenhouse_ros.scores import score
from greenhouse_ros.weather import synthetic_weather

VARIANTS = {
    'multiple shooting, exact Hessian (default)': MPCConfig(),
    "the default, IPOPT's derivatives as compiled C": MPCConfig(generated_code=True),
    'single shooting, exact Hessian': MPCConfig(shooting='single'),
    'multiple shooting, L-BFGS': MPCConfig(hessian='limited-memory'),
    'multiple shooting, no SX expansion': MPCConfig(expand=False),
    "IPOPT's own warm start (mu_init 1e-3, push 1e-3)": MPCConfig(mu_init=1e-3,
                                                                  warm_start_push=1e-3),
    'fatrop, stage-wise (same barrier and push)': MPCConfig(solver='fatrop'),
    'fatrop, its own barrier and push (1e-1, 1e-2)': MPCConfig(solver='fatrop', mu_init=0.1,
                                                               warm_start_push=1e-2),
}


@dataclass(frozen=True)
class Row:
    median_ms: float
    p95_ms: float
    wall_s: float
    epi: float
    iterations: float
    """Median solver iterations per step."""
    fallbacks: int
    """Steps whose solve failed (the previous plan or the held input applied)."""
    setup_s: float
    """Building the MPC (its NLP, solver and any generated C: a first build, or loaded from
    the cache)."""


def measure(config: MPCConfig, days: float) -> Row:
    weather = synthetic_weather(start=datetime(2014, 2, 9), days=days)
    t0 = time.perf_counter()
    mpc = EconomicMPC(VanHentenPrediction(), config)
    setup = time.perf_counter() - t0
    trajectory = run_closed_loop(mpc, weather)
    wall = time.perf_counter() - t0
    times = trajectory.solve_time_s[:-1] * 1e3
    return Row(float(np.median(times)), float(np.percentile(times, 95)), wall,
               score(trajectory).epi_hfl_m2, float(np.median(trajectory.iterations[:-1])),
               int(np.sum(~trajectory.ok[:-1])), setup)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--days', type=float, default=40.0)
    parser.add_argument('--variants', action='store_true')
    parser.add_argument('--variant-days', type=float, default=1.0,
                        help='days of each variant (default: the first day)')
    parser.add_argument('--generated-code', action='store_true',
                        help="the season's run with IPOPT's derivatives as compiled C")
    args = parser.parse_args()
    row = measure(MPCConfig(generated_code=args.generated_code), args.days)
    code = ', compiled derivatives' if args.generated_code else ''
    print(f'MPC24{code} on {args.days:g} synthetic days: median {row.median_ms:.1f} ms, p95 '
          f'{row.p95_ms:.1f} ms per solve, {row.wall_s:.1f} s wall, EPI {row.epi:.3f} Hfl m-2, '
          f'{row.fallbacks} fallbacks')
    if args.variants:
        rows = {}
        for name, config in VARIANTS.items():
            rows[name] = measure(config, args.variant_days)
            print(f'{name}: done', flush=True)
        base = rows[next(iter(VARIANTS))].median_ms
        days = f"{args.variant_days:g} day{'' if args.variant_days == 1 else 's'}"
        print(f'\n| variant ({days}) | median [ms] | p95 [ms] | ratio to '
              'default | iterations (median) | fallbacks | EPI | set-up [s] |')
        print('|---|---:|---:|---:|---:|---:|---:|---:|')
        for name, r in rows.items():
            print(f'| {name} | {r.median_ms:.1f} | {r.p95_ms:.1f} | {r.median_ms / base:.2f} | '
                  f'{r.iterations:g} | {r.fallbacks} | {r.epi:.4f} | {r.setup_s:.1f} |')


if __name__ == '__main__':
    main()
