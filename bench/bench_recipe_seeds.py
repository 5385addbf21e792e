"""Training recipes compared over seeds: each checkpoint's closed loop on each scenario, each
recipe's mean, and the paired difference by seed.

Usage: python bench/bench_recipe_seeds.py --recipe NAME CKPT [CKPT ...] --recipe NAME CKPT ...
       [--controller gru] [--horizon 24] [--scenarios S ...] [--days D] [--jobs 2]
       [--average]
The i-th checkpoint of every recipe is taken as seed i (the recipe's commands with `--seed`
i), so each recipe after the first is compared with the first seed by seed. Every closed loop
is the neural MPC with the checkpoint's own back-off (NEURAL_MPC as make_controller builds it:
`bench_neural_settings.py ... --checkpoint C -`). Prints one row per checkpoint (EPI per
scenario, with its heating and fallback share), each recipe's mean, and per later recipe the
mean paired difference against the first with the seeds it wins and ties; with --average
also the closed loop of each recipe's checkpoints averaged into one (`greenhouse-ros
average`'s mean of the weights, refused as it refuses), beside that recipe's mean. One run per
setting says little: a seed alone moved a scenario's EPI by up to 0.05 Hfl m-2
(MODEL_CARD.md, "Checks after shipping"), more than most settings did.
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path
import sys
import tempfile

import numpy as np

SCENARIOS = ('paper-week', 'synthetic-40', 'season-40', 'bleiswijk-autumn')
TIE_HFL_M2 = 5e-5
"""A paired difference smaller than this (half the printed last digit) is a tie, not a win."""


@dataclass(frozen=True)
class Loop:
    """One closed loop's result: EPI [Hfl m-2], heating [kWh m-2], fallbacks [% of steps]."""

    epi: float
    heating: float
    fallback_pct: float


def closed_loop(controller: str, horizon: int, checkpoint: str, scenario: str,
                days: float | None) -> Loop:
    # Imported here: each worker process builds its own controller.
    from greenhouse_ros.closed_loop import run_closed_loop
    from greenhouse_ros.scenarios import load_scenario
    from greenhouse_ros.scores import score
    from greenhouse_ros.wiring import make_controller
    spec = load_scenario(scenario)
    weather = (replace(spec, days=days) if days is not None else spec).make_weather()
    # make_controller's default config is neural_mpc_config's: the checkpoint's own back-off
    mpc = make_controller(controller, horizon=horizon, checkpoint=checkpoint)
    s = score(run_closed_loop(mpc, weather, forecast_steps=horizon))
    return Loop(s.epi_hfl_m2, s.heating_kwh_m2, s.fallback_pct)


def average_checkpoint(name: str, checkpoints: list[str], folder: Path) -> str:
    """The recipe's checkpoints averaged into one, written to `folder`; its path."""
    from greenhouse_ros.learning.averaging import average_weights
    from greenhouse_ros.learning.checkpoints import load_checkpoint, save_checkpoint
    average = average_weights([(c, load_checkpoint(c)) for c in checkpoints])
    path = folder / f'{name}_average'
    save_checkpoint(average, path)
    return str(path)


def summary(recipes: dict[str, list[str]], loops: dict[tuple[str, str], Loop],
            scenarios: tuple[str, ...], averages: dict[str, str] | None = None) -> str:
    """The markdown tables: a row per checkpoint, a mean per recipe (and the closed loop of
    its checkpoints averaged, where `averages` names one), paired differences."""
    averages = averages or {}
    head = '| recipe | checkpoint | ' + ' | '.join(f'`{s}`' for s in scenarios) + ' |'
    rule = '|---|---|' + '---:|' * len(scenarios)
    rows = [head, rule]
    epi = {name: np.array([[loops[c, s].epi for s in scenarios] for c in checkpoints])
           for name, checkpoints in recipes.items()}
    for name, checkpoints in recipes.items():
        for c in checkpoints:
            cells = (f'{loops[c, s].epi:.4f} ({loops[c, s].heating:.2f} kWh m-2'
                     + (f', {loops[c, s].fallback_pct:.1f} % fallbacks'
                        if loops[c, s].fallback_pct else '') + ')' for s in scenarios)
            rows.append(f'| {name} | {c} | ' + ' | '.join(cells) + ' |')
        rows.append(f'| **{name}: mean of {len(checkpoints)}** | | '
                    + ' | '.join(f'**{v:.4f}**' for v in epi[name].mean(axis=0)) + ' |')
        if name in averages:
            a = averages[name]
            rows.append(f'| **{name}: average of {len(checkpoints)}** | {a} | ' + ' | '.join(
                f'**{loops[a, s].epi:.4f}** ({loops[a, s].epi - mean:+.4f} on the mean, '
                f'{loops[a, s].heating:.2f} kWh m-2'
                + (f', {loops[a, s].fallback_pct:.1f} % fallbacks'
                   if loops[a, s].fallback_pct else '') + ')'
                for s, mean in zip(scenarios, epi[name].mean(axis=0))) + ' |')
    first, *others = recipes
    if others:
        rows += ['', f'Paired by seed against `{first}` (mean EPI difference [Hfl m-2]; seeds '
                 f'won and tied, within {TIE_HFL_M2:g}, of those paired):', '',
                 head.replace('| checkpoint ', ''),
                 rule.replace('|---|---|', '|---|')]
        for name in others:
            n = min(len(epi[first]), len(epi[name]))
            diff = epi[name][:n] - epi[first][:n]
            rows.append(f'| {name} | ' + ' | '.join(
                f'{d:+.4f} ({int((col >= TIE_HFL_M2).sum())} won, '
                f'{int((abs(col) < TIE_HFL_M2).sum())} tied of {n})'
                for d, col in zip(diff.mean(axis=0), diff.T)) + ' |')
    return '\n'.join(rows)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--recipe', nargs='+', action='append', required=True,
                        metavar=('NAME', 'CHECKPOINT'),
                        help='a name, then its checkpoints (paths without suffix) by seed')
    parser.add_argument('--controller', choices=('gru', 'lstm'), default='gru')
    parser.add_argument('--horizon', type=int, default=24)
    parser.add_argument('--scenarios', nargs='+', default=list(SCENARIOS))
    parser.add_argument('--days', type=float, help="override each scenario's length")
    parser.add_argument('--jobs', type=int, default=2)
    parser.add_argument('--average', action='store_true',
                        help="also each recipe's checkpoints averaged into one (at least two)")
    args = parser.parse_args(argv)
    recipes: dict[str, list[str]] = {}
    for name, *checkpoints in args.recipe:
        if not checkpoints or name in recipes:
            parser.error(f'--recipe {name}: needs a new name and at least one checkpoint')
        recipes[name] = checkpoints
    # The averages live as long as the closed loops that load them.
    with tempfile.TemporaryDirectory(prefix='recipe_averages_') as folder:
        averages = ({name: average_checkpoint(name, checkpoints, Path(folder))
                     for name, checkpoints in recipes.items() if len(checkpoints) > 1}
                    if args.average else {})
        # A checkpoint named in two recipes runs once on each scenario.
        tasks = list(dict.fromkeys((c, s) for checkpoints in [*recipes.values(),
                                                              list(averages.values())]
                                   for c in checkpoints for s in args.scenarios))
        loops: dict[tuple[str, str], Loop] = {}
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            futures = {task: pool.submit(closed_loop, args.controller, args.horizon, *task,
                                         args.days) for task in tasks}
            for i, (task, future) in enumerate(futures.items(), 1):
                loops[task] = future.result()
                print(f'[{i}/{len(tasks)}] {task[0]} on {task[1]}: EPI '
                      f'{loops[task].epi:.4f}', file=sys.stderr, flush=True)
    print(f'{args.controller.upper()}{args.horizon}, each checkpoint with its own back-off; '
          'EPI [Hfl m-2] (heating):')
    print(summary(recipes, loops, tuple(args.scenarios), averages))


if __name__ == '__main__':
    main()
