"""How the networks answer a change of input, against the van Henten model they stand in for.

Usage: python bench/bench_model_response.py [--checkpoint PATH ...] [--full]
       [--seasons cold warm mild]
Scores each model (default: the shipped GRU and LSTM) on the fixed input-response benchmark of
`greenhouse_ros.learning.response` (24 van Henten MPC states: day and night, cold and warm,
young and grown crop; a step in each input; the change of every output after 3 h and 6 h), and
prints a summary row per model, then with --full each model's table beside van Henten's. The
economic MPC sums dry weight over its horizon, so the dry-weight columns are what it pays or
saves for: growth from CO2 by day, and the loss (respiration) from heating at night. The last
columns put what each input's step is worth to the MPC's objective (q_y times the summed
dry-weight response over 6 h) against that step's own cost: where the model's value errs by more
than 1, the optimiser buys or refuses the input for growth that is not there. `--seasons` picks
the stretches (default cold and warm, the gates' benchmark; `mild` adds mid-October's humid
nights at the RH bound and its dim days, 12 states more).
"""

import argparse

from greenhouse_ros.learning.checkpoints import load_checkpoint, Predictor
from greenhouse_ros.learning.default_models import load_default
from greenhouse_ros.learning.neural_prediction import NeuralPrediction
from greenhouse_ros.learning.response import (EXTRA_SEASONS, response_report, ResponseReport,
                                              SEASONS)


PERIODS = ('day', 'night')


def summary_row(name: str, report: ResponseReport) -> str:
    errors = report.key_errors()
    checks = report.true.size
    day = report.pair('u_co2', 'y_dw', 12, 'day')
    night = report.pair('u_heat', 'y_dw', 12, 'night')
    return (f'| {name} | {checks - len(report.sign_failures())} / {checks} | '
            f'{day.model_mean:+.4f} ({day.true_mean:+.4f}) | '
            f'{night.model_mean:+.4f} ({night.true_mean:+.4f}) | '
            + ' | '.join(f'{v:.0%}' for v in errors.values()) + ' | '
            + ' | '.join(', '.join(f'{v["error_over_cost"]:.1f}'
                                   for v in report.values(period).values())
                         for period in PERIODS) + ' |')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--checkpoint', nargs='*', default=[],
                        help='checkpoints to score (default: the shipped GRU and LSTM)')
    parser.add_argument('--full', action='store_true', help="every model's whole table")
    parser.add_argument('--seasons', nargs='+', choices=SEASONS + EXTRA_SEASONS,
                        default=list(SEASONS), help='stretches of the benchmark states '
                        '(default: cold warm)')
    args = parser.parse_args()
    models: dict[str, Predictor] = ({name: load_default(name) for name in ('gru', 'lstm')}
                                    if not args.checkpoint else
                                    {path: load_checkpoint(path) for path in args.checkpoint})
    reports = {name: response_report(NeuralPrediction(p), name, tuple(args.seasons))
               for name, p in models.items()}
    print(f'states: {", ".join(args.seasons)}\n')
    first = next(iter(reports.values()))
    keys = list(first.key_errors())
    print('| model | signs right | dw from CO2 by day, 3 h [g m-2] (van Henten) | dw from '
          'heating at night, 3 h (van Henten) | ' + ' | '.join(keys)
          + ''.join(f' | value error / step cost, CO2, vent, heat, {p}' for p in PERIODS) + ' |')
    print('|---|---:|---:|---:|' + '---:|' * (len(keys) + len(PERIODS)))
    for name, report in reports.items():
        print(summary_row(name, report))
    if args.full:
        for report in reports.values():
            print('\n' + report.markdown())


if __name__ == '__main__':
    main()
