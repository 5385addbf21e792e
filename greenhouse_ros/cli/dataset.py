"""`greenhouse-ros dataset`: closed-loop MPC episodes over weather records, for training."""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import time

from greenhouse_ros.cli._executor import add_executor_arguments, executor_config
from greenhouse_ros.learning.dataset import (generate_dataset, generate_step_responses,
                                             NEURAL_POLICIES, Scenario, StepResponseConfig)
from greenhouse_ros.learning.plans import (DatasetPlan, OPTIONS, PAPER_SAMPLES,
                                           plan_from_options)
from greenhouse_ros.sweeps import ExecutorConfig, session


def add_arguments(parser: argparse.ArgumentParser) -> None:
    # Options default to None so that one given beside --plan is seen, and refused.
    parser.add_argument('--plan', default=None,
                        help='a named dataset plan (config/datasets: paper-scale) or a plan '
                             'file, instead of the options below')
    parser.add_argument('--weather', nargs='+', default=None,
                        help="weather files, 'synthetic' or 'synthetic:SEED' (a year of the "
                             'embedded generator with that seed), each cut into crop cycles')
    parser.add_argument('--out', type=Path, required=True, help='dataset folder')
    parser.add_argument('--days', type=float, default=None,
                        help='crop cycle length [days] (default 40)')
    parser.add_argument('--seed', type=int, default=None,
                        help='seed of the scenario variation (default 0)')
    parser.add_argument('--perturbation', type=float, default=None,
                        help='std of the exploratory input noise, as a fraction of u_max '
                             '(default 0.05)')
    parser.add_argument('--excitation', type=int, nargs='?', const=1, default=None, metavar='N',
                        help='add to every crop cycle N episodes (default 1) of random held '
                             'inputs (no MPC, seconds each): the input responses a neural MPC '
                             'will query')
    parser.add_argument('--on-policy', nargs='+', choices=NEURAL_POLICIES, default=None,
                        metavar='NET',
                        help='add to every crop cycle one episode of the neural MPC with this '
                             'network (gru, lstm; the input noise of --perturbation): data on '
                             'the states and inputs that controller itself visits')
    parser.add_argument('--policy-checkpoint', default=None, metavar='PATH',
                        help='the on-policy network (a checkpoint without suffix; default the '
                             'shipped one)')
    parser.add_argument('--step-responses', type=int, default=None, metavar='K',
                        help='after the episodes, K branches per episode with one input '
                             'stepped (DIR/episodes/<id>.steps.npz): the data of the input '
                             'responses (default 0: none)')
    parser.add_argument('--step-horizon', type=int, default=None,
                        help='steps of 900 s each step-response branch runs (default 24)')
    parser.add_argument('--step-night-responses', type=int, default=None, metavar='K',
                        help='with --step-responses: K more branches per episode that start '
                             'at night, where ventilation and heat answer with humidity '
                             '(default 0)')
    parser.add_argument('--no-variation', action='store_true', default=None,
                        help='SPEC bounds and initial state for every episode, no input noise')
    parser.add_argument('--limit', type=int, default=0,
                        help='generate only the first N episodes of the plan (0: all)')
    add_executor_arguments(parser)


def main(args: argparse.Namespace) -> int:
    plan = plan_from_options(args.plan, {name: getattr(args, name) for name in OPTIONS})
    scenarios = plan.scenarios()
    steps = int(round(plan.days * 96))
    mpc = sum(s.policy == 'mpc' for s in scenarios)
    summary = (f'{len(scenarios)} episodes of {steps} steps: {len(scenarios) * steps:,} steps, '
               f'{mpc * steps:,} of them MPC closed loops')
    if plan.name:
        share = 100 * mpc * steps / PAPER_SAMPLES
        summary += f" ({share:.1f} % of the paper's {PAPER_SAMPLES:,})"
    print(f'plan {plan.name or "from the options"}: {summary}', file=sys.stderr)
    if args.limit:
        scenarios = scenarios[:args.limit]
    existing = args.out / 'episodes'
    have = {p.stem for p in existing.glob('*.npz')} if existing.is_dir() else set()
    todo = sum(1 for s in scenarios if s.episode_id not in have)
    executor = executor_config(args)
    print(f'{len(scenarios)} episodes planned, {todo} to generate in {executor.describe()}',
          file=sys.stderr)
    with session(executor):
        return _generate(args, plan, scenarios, todo, steps, executor)


def _generate(args: argparse.Namespace, plan: DatasetPlan, scenarios: list[Scenario], todo: int,
              steps: int, executor: ExecutorConfig) -> int:
    from tqdm import tqdm
    existing = args.out / 'episodes'
    t0 = time.perf_counter()
    with tqdm(total=todo, unit='episode', file=sys.stderr,
              mininterval=0.5 if sys.stderr.isatty() else 30.0) as bar:
        done = generate_dataset(scenarios, args.out, executor=executor,
                                progress=lambda episode_id: bar.update(1))
    wall = time.perf_counter() - t0
    on_disk = sum((existing / f'{s.episode_id}.npz').is_file() for s in scenarios)
    made = sum(done.steps.values())
    print(f'generated {len(done.ids)} episodes ({made} steps) in {wall:.0f} s; '
          f'{args.out} holds {on_disk} episodes ({on_disk * steps} steps)')
    if done.ids:
        print(f'throughput: {made / wall:.1f} steps per second of wall time; per core-second '
              'of the units: ' + ', '.join(
                  f'{policy} {done.steps_per_core_second(policy):.1f} ({done.steps[policy]} '
                  f'steps, {done.cpu_s[policy]:.0f} CPU s)' for policy in sorted(done.steps)))
    if plan.step_responses:
        config = StepResponseConfig(count=plan.step_responses, horizon=plan.step_horizon,
                                    seed=plan.seed, night_count=plan.step_night_responses)
        with tqdm(total=len(scenarios), unit='episode', desc='step responses', file=sys.stderr,
                  mininterval=0.5 if sys.stderr.isatty() else 30.0) as bar:
            branches = generate_step_responses(args.out, config, executor=executor,
                                               progress=lambda episode_id: bar.update(1))
        night = (f' and {plan.step_night_responses} from night rows'
                 if plan.step_night_responses else '')
        drawn = len(branches) * (plan.step_responses + plan.step_night_responses)
        written = sum(branches.values())
        print(f'step responses: {len(branches)} episodes got {plan.step_responses} branches'
              f'{night} of {plan.step_horizon} steps each; {written} written ({drawn - written} '
              'dropped where the plant clamped a state)')
    return 0
