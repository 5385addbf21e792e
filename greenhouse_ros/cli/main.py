"""`greenhouse-ros`: the command-line entry point; each subcommand lives in its own module."""

from __future__ import annotations

import argparse
import signal
import sys
from types import FrameType

from greenhouse_ros import __version__
from greenhouse_ros.cli import (average, back_off, bench, crossval, dataset, replay, run, score,
                                simulate, train)
from greenhouse_ros.errors import GreenhouseError
from greenhouse_ros.sweeps import SweepError

SUBCOMMANDS = {
    'simulate': (simulate, 'run a closed loop in-process (no ROS) and score it'),
    'run': (run, 'run the season through the ROS 2 graph (four processes) and score its bag'),
    'score': (score, 'score recorded bags (MCAP) from the message contract alone'),
    'replay': (replay, "publish a bag's topics on the live ROS 2 graph with its clock"),
    'dataset': (dataset, 'generate training data from closed-loop MPC runs over weather'),
    'train': (train, 'train one BiGRU/BiLSTM predictor and score it on held-out data'),
    'average': (average, "average the weights of one recipe's runs of several seeds"),
    'crossval': (crossval, "10-fold cross-validation over the paper's grid, tables, figures"),
    'bench': (bench, "the paper's Table 5: every controller and horizon on the same scenarios"),
    'back-off': (back_off, 'show or set the margins a checkpoint carries for its neural MPC'),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='greenhouse-ros',
        description='Lettuce greenhouse (van Henten) under economic and neural MPC.')
    parser.add_argument('--version', action='version', version=f'%(prog)s {__version__}')
    sub = parser.add_subparsers(dest='command', required=True)
    for name, (module, text) in SUBCOMMANDS.items():
        module.add_arguments(sub.add_parser(name, help=text, description=text))
    return parser


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled as SIGINT is (a service manager's stop, or `kill`): the same clean
    stop, the graph's nodes stopped and the bag finalised, then exit status 143."""


_received_sigterm = False
"""Set by SIGTERM: a library that catches the interrupt and raises a plain KeyboardInterrupt
(Ray's wait does) must not turn a termination into an interrupt."""


def _terminate(signum: int, frame: FrameType | None) -> None:
    global _received_sigterm
    _received_sigterm = True
    raise Terminated


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    module, _ = SUBCOMMANDS[args.command]
    global _received_sigterm
    _received_sigterm = False
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        return module.main(args)
    except SweepError as error:   # the other units' results are saved; a rerun redoes these
        print(f'greenhouse-ros {args.command}: {error}', file=sys.stderr)
        return 1
    except (GreenhouseError, FileNotFoundError) as error:
        print(f'greenhouse-ros {args.command}: error: {error}', file=sys.stderr)
        return 2
    except KeyboardInterrupt as stop:
        if isinstance(stop, Terminated) or _received_sigterm:
            print(f'greenhouse-ros {args.command}: terminated', file=sys.stderr)
            return 143
        print(f'greenhouse-ros {args.command}: interrupted', file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)


if __name__ == '__main__':
    sys.exit(main())
