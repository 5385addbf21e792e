"""Solve time of the van Henten economic MPC, and its variants measured side by side.

Usage: python bench/bench_mpc_solve.py [--days 40] [--variants]
Runs the closed loop on the embedded synthetic default (from 2014-02-09) and prints the
median / p95 solve time per step; with --variants also single shooting and L-BFGS on the
first day, with their time ratio to the default measured in the same run.
"""

import argparse
from datetime import datetime
import time

import numpy as np

from greenhouse_ros.closed_loop import run_closed_loop
from greenhouse_ros.control import EconomicMPC, MPCConfig, VanHentenPrediction
from greenhouse_ros.scores import score
from greenhouse_ros.weather import synthetic_weather

VARIANTS = {
    'multiple shooting, exact Hessian (default)': MPCConfig(),
    'single shooting, exact Hessian': MPCConfig(shooting='single'),
    'multiple shooting, L-BFGS': MPCConfig(hessian='limited-memory'),
    'multiple shooting, no SX expansion': MPCConfig(expand=False),
    "IPOPT's own warm start (mu_init 1e-3, push 1e-3)": MPCConfig(mu_init=1e-3,
                                                                  warm_start_push=1e-3),
}


def measure(config: MPCConfig, days: float) -> tuple[float, float, float, float]:
    weather = synthetic_weather(start=datetime(2014, 2, 9), days=days)
    t0 = time.perf_counter()
    trajectory = run_closed_loop(EconomicMPC(VanHentenPrediction(), config), weather)
    wall = time.perf_counter() - t0
    times = trajectory.solve_time_s[:-1] * 1e3
    return float(np.median(times)), float(np.percentile(times, 95)), wall, \
        score(trajectory).epi_hfl_m2


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--days', type=float, default=40.0)
    parser.add_argument('--variants', action='store_true')
    args = parser.parse_args()
    median, p95, wall, epi = measure(MPCConfig(), args.days)
    print(f'MPC24 on {args.days:g} synthetic days: median {median:.1f} ms, p95 {p95:.1f} ms '
          f'per solve, {wall:.1f} s wall, EPI {epi:.3f} Hfl m-2')
    if args.variants:
        rows = {name: measure(config, 1.0) for name, config in VARIANTS.items()}
        base = rows[next(iter(VARIANTS))][0]
        print('\n| variant (1 day) | median [ms] | p95 [ms] | ratio to default | EPI |')
        print('|---|---:|---:|---:|---:|')
        for name, (m, p, _, e) in rows.items():
            print(f'| {name} | {m:.1f} | {p:.1f} | {m / base:.2f} | {e:.3f} |')


if __name__ == '__main__':
    main()
