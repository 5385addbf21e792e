"""A network's one-step errors along a recorded closed loop, by day and by night, beside the
drift of its roll-out from daytime starts: is the roll-out's drift its one-step bias times the
steps (what the window correction of the neural MPC corrects, MPCConfig.correction_mode)?

Usage: python bench/bench_closed_loop_bias.py TRAJECTORY_CSV [--controller gru|lstm]
       [--checkpoint PATH] [--steps 6 12]
e.g. results/table5/paper-week/gru24/trajectory.csv (a `bench table` run). Each window of the
network ends at a recorded step k (u(k), y(k), d(k): the columns as the neural MPC builds
them) and predicts y(k+1); a roll-out replaces the predicted outputs in the windows after it
and keeps the recorded u and d. Prints markdown tables: the mean and RMSE of the one-step
error (measured - predicted) by part of the day, and the mean roll-out error after each of
--steps from daytime starts beside that many times the daytime one-step bias.
"""

import argparse

import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.learning.checkpoints import load_checkpoint, Predictor
from greenhouse_ros.learning.dataset import FEATURES, TARGETS
from greenhouse_ros.learning.default_models import default_checkpoint
from greenhouse_ros.weather.weather import NIGHT_RADIATION

RADIATION = FEATURES.index('d_rad')
Y_COLUMNS = [FEATURES.index(name) for name in TARGETS]


def columns(path: str) -> NDArray[np.float64]:
    """The recorded feature columns (steps, 11) in FEATURES' order; the last row, which has
    no input, is left out."""
    table = np.genfromtxt(path, delimiter=',', names=True)
    return np.stack([table[name] for name in FEATURES], axis=1)[:-1]


def one_step_errors(predictor: Predictor, data: NDArray, window: int
                    ) -> tuple[NDArray, NDArray]:
    """(errors (M, 4) of y(k+1), night (M,) by d(k)) for every k with a full window."""
    ends = np.arange(window - 1, len(data) - 1)
    windows = np.stack([data[k - window + 1:k + 1] for k in ends])
    predicted = predictor.predict(windows)
    return data[ends + 1][:, Y_COLUMNS] - predicted, data[ends, RADIATION] < NIGHT_RADIATION


def roll_out_errors(predictor: Predictor, data: NDArray, window: int, steps: int
                    ) -> NDArray[np.float64]:
    """Errors (starts, steps, 4) of the roll-out from every daytime step, all starts at once."""
    starts = np.array([k for k in range(window - 1, len(data) - steps - 1)
                       if data[k, RADIATION] >= NIGHT_RADIATION])
    windows = np.stack([data[k - window + 1:k + 1] for k in starts])
    errors = []
    for j in range(1, steps + 1):
        predicted = predictor.predict(windows)
        errors.append(data[starts + j][:, Y_COLUMNS] - predicted)
        following = data[starts + j].copy()
        following[:, Y_COLUMNS] = predicted
        windows = np.concatenate([windows[:, 1:], following[:, None]], axis=1)
    return np.stack(errors, axis=1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('trajectory')
    parser.add_argument('--controller', choices=('gru', 'lstm'), default='gru')
    parser.add_argument('--checkpoint', default='', help='default: the shipped one')
    parser.add_argument('--steps', type=int, nargs='+', default=[6, 12])
    args = parser.parse_args()
    predictor = load_checkpoint(args.checkpoint or default_checkpoint(args.controller))
    window = predictor.architecture.window
    data = columns(args.trajectory)
    errors, night = one_step_errors(predictor, data, window)
    header = ' | '.join(f'{name} [{unit}]' for name, unit in
                        zip(TARGETS, ('g m-2', 'ppm', '°C', '%')))
    print(f'One step ahead along {args.trajectory} (measured - predicted):\n')
    print(f'| steps | statistic | {header} |\n|---|---|' + '---:|' * 4)
    for part, rows in (('all', slice(None)), ('day', ~night), ('night', night)):
        e = errors[rows]
        for statistic, value in (('mean', e.mean(axis=0)),
                                 ('RMSE', np.sqrt((e ** 2).mean(axis=0)))):
            print(f'| {part} ({len(e)}) | {statistic} | '
                  + ' | '.join(f'{v:.4g}' for v in value) + ' |')
    day_bias = errors[~night].mean(axis=0)
    rolled = roll_out_errors(predictor, data, window, max(args.steps))
    print(f'\nRoll-out from the {len(rolled)} daytime starts (measured - predicted), beside '
          'the steps times the daytime one-step bias:\n')
    print(f'| after | statistic | {header} |\n|---|---|' + '---:|' * 4)
    for steps in args.steps:
        for statistic, value in (('mean error', rolled[:, steps - 1].mean(axis=0)),
                                 (f'{steps} × day bias', steps * day_bias)):
            print(f'| {steps} steps | {statistic} | '
                  + ' | '.join(f'{v:.4g}' for v in value) + ' |')


if __name__ == '__main__':
    main()
