"""The price of the paper-scale study from measured unit times: its dataset and its 240-cell
cross-validation, in core-hours (or GPU-hours), and its wall time on a cluster.

Usage: python bench/bench_sweep_cost.py [--device cpu|cuda] [--windows 2000] [--mpc-days 2]
    [--plan paper-scale] [--cores 2 16 64]

Dataset: runs one van Henten MPC episode (--mpc-days) and one excitation episode of the same
length in this process, as a `dataset` unit does, and prices every episode of the plan by its
policy's measured steps per core-second (the CPU time of the unit, wherever it runs).
Cross-validation: trains each cell configuration of the paper's grid (GRU/LSTM x windows
6-24 x batches 8-32) for one epoch on --windows windows on --device with one torch thread (as
a `crossval` unit), plus its evaluation, in CPU seconds on a CPU (other load on the machine
does not inflate them) and wall seconds on a GPU, and prices the paper's cell (15 epochs on
the training part of 10 folds of the plan's MPC samples, no early stopping, scored on the
fold's tenth) from that. Assumes cost linear in windows and epochs; the one-epoch time includes
the fixed set-up of a cell, so the price errs high.
"""

import argparse
from dataclasses import replace
import time

import numpy as np
import torch

from greenhouse_ros.learning.cross_validation import PAPER_GRID
from greenhouse_ros.learning.dataset import run_episode
from greenhouse_ros.learning.networks import Architecture
from greenhouse_ros.learning.plans import load_plan, PAPER_SAMPLES
from greenhouse_ros.learning.train import evaluate, fold_split, train, TrainConfig


def episode_rates(days: float) -> dict[str, float]:
    """Steps per core-second of an MPC and an excitation episode on synthetic weather."""
    plan = load_plan('paper-scale')
    first = {s.policy: s for s in replace(plan, weather=('synthetic:1',)).scenarios()}
    rates = {}
    for policy, scenario in sorted(first.items()):
        scenario = replace(scenario, days=days)
        cpu = time.process_time()
        episode = run_episode(scenario)
        rates[policy] = (len(episode.y) - 1) / (time.process_time() - cpu)
    return rates


def cell_costs(windows: int, device: str) -> list[dict[str, float]]:
    """Seconds per window and epoch of training, and per window of scoring, per configuration."""
    plan = load_plan('paper-scale')
    scenario = next(s for s in replace(plan, weather=('synthetic:2',)).scenarios()
                    if s.policy == 'excitation')
    episodes = [run_episode(replace(scenario, days=max(2.0, windows / 96 * 1.3)))]
    torch.set_num_threads(1)
    clock = time.perf_counter if device.startswith('cuda') else time.process_time
    warm = fold_split(episodes, 6, fold=9, folds=10).train[:64]   # first-call costs, untimed
    train(episodes, warm, Architecture(arch='gru', window=6),
          TrainConfig.paper(epochs=1, device=device))
    rows = []
    for arch in PAPER_GRID['arch']:
        for window in PAPER_GRID['window']:
            split = fold_split(episodes, window, fold=9, folds=10)
            index = split.train[:windows]
            for batch in PAPER_GRID['batch']:
                config = TrainConfig.paper(epochs=1, batch=batch, device=device)
                t0 = clock()
                predictor, _ = train(episodes, index, Architecture(arch=arch, window=window),
                                     config)
                training = clock() - t0
                t0 = clock()
                evaluate(predictor, episodes, index)
                scoring = clock() - t0
                rows.append({'arch': arch, 'window': window, 'batch': batch,
                             'train_s': training / len(index), 'score_s': scoring / len(index)})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--device', default='cpu', help='training device: cpu or cuda')
    parser.add_argument('--windows', type=int, default=2000,
                        help='training windows timed per configuration')
    parser.add_argument('--mpc-days', type=float, default=2.0,
                        help='length of the timed MPC and excitation episodes [days]')
    parser.add_argument('--plan', default='paper-scale', help='dataset plan to price')
    parser.add_argument('--cores', type=int, nargs='+', default=[2, 16, 64],
                        help='cluster sizes (cores, or GPUs with --device cuda) to show')
    args = parser.parse_args()
    unit = 'GPU' if args.device.startswith('cuda') else 'core'

    plan = load_plan(args.plan)
    scenarios = plan.scenarios()
    steps = int(round(plan.days * 96))
    rates = episode_rates(args.mpc_days)
    print(f'## Dataset `{args.plan}`: {len(scenarios)} episodes of {steps} steps\n')
    print('| policy | episodes | steps | measured steps per core-second | core-hours |')
    print('|---|---:|---:|---:|---:|')
    data_hours = 0.0
    for policy, rate in rates.items():
        count = sum(s.policy == policy for s in scenarios)
        hours = count * steps / rate / 3600
        data_hours += hours
        print(f'| {policy} | {count} | {count * steps:,} | {rate:.1f} | {hours:.2f} |')
    print(f'| all | {len(scenarios)} | {len(scenarios) * steps:,} | | {data_hours:.2f} |')

    samples = sum(s.policy == 'mpc' for s in scenarios) * steps   # the paper's data: MPC only
    costs = cell_costs(args.windows, args.device)
    epochs, folds = TrainConfig.paper().epochs, 10
    train_windows, test_windows = 0.9 * samples, 0.1 * samples
    print(f"\n## Cross-validation: the paper's grid on {samples:,} samples ({PAPER_SAMPLES:,} "
          f'in the paper), {epochs} epochs, {folds} folds, device {args.device}\n')
    print(f'| model | window | batch | train µs per window-epoch | {unit}-hours per cell | '
          f'{unit}-hours per 10 folds |')
    print('|---|---:|---:|---:|---:|---:|')
    total = 0.0
    for row in costs:
        cell = (row['train_s'] * train_windows * epochs + row['score_s'] * test_windows) / 3600
        total += folds * cell
        print(f"| {row['arch'].upper()} | {row['window']} | {row['batch']} | "
              f"{1e6 * row['train_s']:.0f} | {cell:.2f} | {folds * cell:.1f} |")
    cells = len(costs) * folds
    print(f'\n{cells} cells: {total:,.0f} {unit}-hours of training and scoring; the dataset '
          f'{data_hours:.1f} core-hours.')
    print(f'\n| {unit}s of the cluster | dataset wall [h] | cross-validation wall [h] |')
    print('|---:|---:|---:|')
    longest = max(costs, key=lambda r: r['train_s'])
    longest_cell = (longest['train_s'] * train_windows * epochs
                    + longest['score_s'] * test_windows) / 3600
    for n in args.cores:
        # a unit cannot be split: the wall is at least the longest unit
        dataset_wall = max(data_hours / n, steps / min(rates.values()) / 3600)
        cv_wall = max(total / n, longest_cell)
        print(f'| {n} | {dataset_wall:.1f} | {cv_wall:.1f} |')
    print(f'\n(measured on {args.windows} windows per configuration, one torch thread; '
          f'{np.mean([r["train_s"] for r in costs]) * 1e6:.0f} µs per window-epoch on average)')


if __name__ == '__main__':
    main()
