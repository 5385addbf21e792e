"""`greenhouse-ros dataset`: closed-loop MPC episodes over weather records, for training."""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import time

from greenhouse_ros.cli._executor import add_executor_arguments, executor_config
from greenhouse_ros.learning.dataset import (generate_dataset, generate_step_responses,
                                             plan_scenarios, StepResponseConfig)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--weather', nargs='+', required=True,
                        help="weather files, 'synthetic' or 'synthetic:SEED' (a year of the "
                             'embedded generator with that seed), each cut into crop cycles')
    parser.add_argument('--out', type=Path, required=True, help='dataset folder')
    parser.add_argument('--days', type=float, default=40.0, help='crop cycle length [days]')
    parser.add_argument('--seed', type=int, default=0, help='seed of the scenario variation')
    parser.add_argument('--perturbation', type=float, default=0.05,
                        help='std of the exploratory input noise, as a fraction of u_max')
    parser.add_argument('--excitation', type=int, nargs='?', const=1, default=0, metavar='N',
                        help='add to every crop cycle N episodes (default 1) of random held '
                             'inputs (no MPC, seconds each): the input responses a neural MPC '
                             'will query')
    parser.add_argument('--step-responses', type=int, default=0, metavar='K',
                        help='after the episodes, K branches per episode with one input '
                             'stepped (DIR/episodes/<id>.steps.npz): the data of the input '
                             'responses (0: none)')
    parser.add_argument('--step-horizon', type=int, default=24,
                        help='steps of 900 s each step-response branch runs (default 24)')
    parser.add_argument('--no-variation', action='store_true',
                        help='SPEC bounds and initial state for every episode, no input noise')
    parser.add_argument('--limit', type=int, default=0,
                        help='generate only the first N episodes of the plan (0: all)')
    add_executor_arguments(parser)


def main(args: argparse.Namespace) -> int:
    scenarios = plan_scenarios(args.weather, days=args.days, seed=args.seed,
                               perturbation=args.perturbation, vary=not args.no_variation,
                               excitation=args.excitation)
    if args.limit:
        scenarios = scenarios[:args.limit]
    from tqdm import tqdm
    existing = args.out / 'episodes'
    have = {p.stem for p in existing.glob('*.npz')} if existing.is_dir() else set()
    todo = sum(1 for s in scenarios if s.episode_id not in have)
    steps = int(round(args.days * 96))
    executor = executor_config(args)
    print(f'{len(scenarios)} episodes of {steps} steps planned, {todo} to generate '
          f'in {executor.describe()}', file=sys.stderr)
    t0 = time.perf_counter()
    with tqdm(total=todo, unit='episode', file=sys.stderr,
              mininterval=0.5 if sys.stderr.isatty() else 30.0) as bar:
        done = generate_dataset(scenarios, args.out, executor=executor,
                                progress=lambda episode_id: bar.update(1))
    wall = time.perf_counter() - t0
    on_disk = sum((existing / f'{s.episode_id}.npz').is_file() for s in scenarios)
    print(f'generated {len(done.ids)} episodes ({done.steps} steps) in {wall:.0f} s; '
          f'{args.out} holds {on_disk} episodes ({on_disk * steps} steps)')
    if done.ids:
        print(f'throughput: {done.steps / wall:.1f} steps per second of wall time, '
              f'{done.steps_per_core_second:.1f} steps per core-second ({done.cpu_s:.0f} CPU s '
              f'in the units)')
    if args.step_responses:
        config = StepResponseConfig(count=args.step_responses, horizon=args.step_horizon,
                                    seed=args.seed)
        with tqdm(total=len(scenarios), unit='episode', desc='step responses', file=sys.stderr,
                  mininterval=0.5 if sys.stderr.isatty() else 30.0) as bar:
            branches = generate_step_responses(args.out, config,
                                               progress=lambda episode_id: bar.update(1))
        print(f'step responses: {len(branches)} episodes got {args.step_responses} branches '
              f'of {args.step_horizon} steps each')
    return 0
