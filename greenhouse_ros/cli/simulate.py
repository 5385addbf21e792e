"""`greenhouse-ros simulate`: an in-process closed loop, its score table, CSV, JSON and figures."""

from __future__ import annotations

import argparse
from datetime import datetime
from pathlib import Path
import sys

from greenhouse_ros.closed_loop import run_closed_loop
from greenhouse_ros.control import Controller
from greenhouse_ros.control.prediction import NETWORK_BACKENDS
from greenhouse_ros.errors import ConfigError
from greenhouse_ros.interrupt import Interruptible
from greenhouse_ros.scores import (markdown_table, score, Scores, write_figures,
                                   write_scores_json)
from greenhouse_ros.weather import Weather
from greenhouse_ros.wiring import (CONTROLLERS, make_controller, make_weather, OFFLINE,
                                   scenario_name)


def parse_date(text: str) -> datetime:
    try:
        return datetime.strptime(text, '%Y-%m-%d')
    except ValueError:
        raise argparse.ArgumentTypeError(f'start={text!r}: expected YYYY-MM-DD') from None


def add_weather_arguments(parser: argparse.ArgumentParser) -> None:
    """--days, --weather, --start, --seed: the scenario, shared by simulate and run."""
    parser.add_argument('--days', type=float, default=40.0, help='season length [days]')
    parser.add_argument('--weather', default='synthetic',
                        help="'synthetic' (embedded default) or a weather file path")
    parser.add_argument('--start', type=parse_date, default=None,
                        help='first day YYYY-MM-DD (default: 2014-02-09 for synthetic weather, '
                             'else the start of the file)')
    parser.add_argument('--seed', type=int, default=0, help='seed of the synthetic weather')


CONTROLLER_HELP = ('mpc: economic MPC on the van Henten model; gru, lstm: the neural MPC with '
                   'the shipped (or --checkpoint) network; rule: thermostat')
ORACLE_HELP = ('; oracle: the whole season as one optimal-control problem with the true model '
               'and weather (the upper bound of EPI)')


def add_controller_arguments(parser: argparse.ArgumentParser) -> None:
    """--horizon, --backend, --checkpoint, --generated-code: shared by simulate and run."""
    parser.add_argument('--horizon', type=int, default=24, help='MPC horizon [steps of 900 s]')
    parser.add_argument('--backend', choices=NETWORK_BACKENDS, default='casadi',
                        help='gru/lstm: the network inside the NLP, written in CasADi symbols '
                             '(default) or the PyTorch module through L4CasADi')
    parser.add_argument('--checkpoint', default='',
                        help='gru/lstm: checkpoint path without suffix (default: shipped model)')
    parser.add_argument('--generated-code', action='store_true',
                        help="mpc/gru/lstm: the NLP's functions compiled to C for IPOPT (built "
                             'on first use: about a minute for mpc, longer for a network; then '
                             'cached in ~/.cache/greenhouse_ros/codegen)')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--controller', choices=CONTROLLERS + OFFLINE, default=['mpc'],
                        nargs='+', help=(CONTROLLER_HELP + ORACLE_HELP
                                         + '; several run one after the other on the same '
                                           'weather'))
    add_weather_arguments(parser)
    add_controller_arguments(parser)
    parser.add_argument('--out', type=Path, default=None,
                        help='output folder (default runs/<controller>; with several '
                             'controllers, one subfolder each)')
    parser.add_argument('--no-figures', action='store_true', help='skip the PNG figures')


def main(args: argparse.Namespace) -> int:
    if args.days <= 0:
        raise ConfigError(f'days={args.days!r}: must be > 0')
    weather = make_weather(args.weather, start=args.start, days=args.days, seed=args.seed)
    scenario = scenario_name(weather)
    controllers = [make_controller(name, horizon=args.horizon, backend=args.backend,
                                   checkpoint=args.checkpoint, weather=weather,
                                   generated_code=args.generated_code)
                   for name in args.controller]
    rows = []
    for controller in controllers:
        if args.out is None:
            out = Path('runs') / controller.name
        else:
            out = args.out / controller.name if len(controllers) > 1 else args.out
        rows.append(_simulate_one(controller, weather, scenario, out, args))
    print(markdown_table(rows))
    return 0


def _simulate_one(controller: Controller, weather: Weather, scenario: str, out: Path,
                  args: argparse.Namespace) -> Scores:
    from tqdm import tqdm
    out.mkdir(parents=True, exist_ok=True)
    with tqdm(total=len(weather), unit='step', desc=f'{controller.name} {scenario}',
              file=sys.stderr, mininterval=0.5 if sys.stderr.isatty() else 15.0) as bar, \
            Interruptible() as interrupt:
        def progress(k: int) -> None:
            bar.update(1)
            interrupt.check()
        trajectory = run_closed_loop(controller, weather, forecast_steps=args.horizon,
                                     scenario=scenario, progress=progress)
    scores = score(trajectory)
    trajectory.write_csv(out / 'trajectory.csv')
    write_scores_json(scores, out / 'scores.json')
    written = ['trajectory.csv', 'scores.json']
    if not args.no_figures:
        written += [p.name for p in write_figures(trajectory, out)]
    print(f'{controller.name} on {scenario}: wrote {", ".join(written)} to {out}/',
          file=sys.stderr)
    return scores
