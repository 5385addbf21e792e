"""`greenhouse-ros simulate`: an in-process closed loop, its score table, CSV, JSON and figures."""

from __future__ import annotations

import argparse
from datetime import datetime
from pathlib import Path
import sys

from greenhouse_ros.closed_loop import run_closed_loop
from greenhouse_ros.errors import ConfigError
from greenhouse_ros.scores import markdown_table, score, write_figures, write_scores_json
from greenhouse_ros.wiring import CONTROLLERS, make_controller, make_weather, scenario_name


def parse_date(text: str) -> datetime:
    try:
        return datetime.strptime(text, '%Y-%m-%d')
    except ValueError:
        raise argparse.ArgumentTypeError(f'start={text!r}: expected YYYY-MM-DD') from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--controller', choices=CONTROLLERS, default='mpc',
                        help='mpc: economic MPC on the van Henten model; rule: thermostat')
    parser.add_argument('--days', type=float, default=40.0, help='season length [days]')
    parser.add_argument('--weather', default='synthetic',
                        help="'synthetic' (embedded default) or a weather file path")
    parser.add_argument('--start', type=parse_date, default=None,
                        help='first day YYYY-MM-DD (default: 2014-02-09 for synthetic weather, '
                             'else the start of the file)')
    parser.add_argument('--horizon', type=int, default=24, help='MPC horizon [steps of 900 s]')
    parser.add_argument('--seed', type=int, default=0, help='seed of the synthetic weather')
    parser.add_argument('--out', type=Path, default=None,
                        help='output folder (default runs/<controller>)')
    parser.add_argument('--no-figures', action='store_true', help='skip the PNG figures')


def main(args: argparse.Namespace) -> int:
    if args.days <= 0:
        raise ConfigError(f'days={args.days!r}: must be > 0')
    weather = make_weather(args.weather, start=args.start, days=args.days, seed=args.seed)
    controller = make_controller(args.controller, horizon=args.horizon)
    scenario = scenario_name(weather)
    out = args.out or Path('runs') / controller.name
    out.mkdir(parents=True, exist_ok=True)

    from tqdm import tqdm
    with tqdm(total=len(weather), unit='step', desc=f'{controller.name} {scenario}',
              file=sys.stderr, disable=None) as bar:
        trajectory = run_closed_loop(controller, weather, forecast_steps=args.horizon,
                                     scenario=scenario, progress=lambda k: bar.update(1))
    scores = score(trajectory)
    trajectory.write_csv(out / 'trajectory.csv')
    write_scores_json(scores, out / 'scores.json')
    written = ['trajectory.csv', 'scores.json']
    if not args.no_figures:
        written += [p.name for p in write_figures(trajectory, out)]
    print(markdown_table([scores]))
    print(f'\n{scenario}: wrote {", ".join(written)} to {out}/')
    return 0
