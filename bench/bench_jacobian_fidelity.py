"""How far a network's one-step derivative is from the plant's, per output and window column.

Usage: python bench/bench_jacobian_fidelity.py --data DIR [DIR ...] [--checkpoint PATH ...]
       [--fold 9] [--windows 2000]
For each checkpoint (default: the shipped GRU and LSTM), at up to --windows windows of the
held-out fold of the datasets (as `train` holds it out), the network's derivative of y(t+1) by
each u and y of the window against van Henten's exact one (`learning.jacobians`): the error of
the last row's derivative, and the effect that a change held over the older rows has (the plant
has none), both over the size of the true derivative (`rollout_training.jacobian_scales`). The
neural MPC's QP sees the network only through this derivative, so this is the model error that
the optimiser acts on, one step at a time. A second table gives, per entry, the windows where
the plant's derivative has its rarer sign and how many of them the network's shares: where the
true derivative is small, an error of the usual size turns it (ventilation's answer on RH,
positive on humid mild nights only: MODEL_CARD.md, "Ventilation on mild humid nights").

Then each model's one-step dry-weight change by crop stage, by day and by night: the true
and predicted mean change, the share of it the network predicts, its RMSE beside
persistence's. A model can fit the derivative on average and lose the young crop, whose
changes are small (the Jacobian phase did: README, Neural MPC; the GRU default predicts a
quarter of the day's growth of a crop under 60 g m-2: MODEL_CARD.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from greenhouse_ros.cli.train import load_data
from greenhouse_ros.learning.checkpoints import load_checkpoint
from greenhouse_ros.learning.default_models import DEFAULTS, load_default
from greenhouse_ros.learning.jacobians import JACOBIAN_LABELS
from greenhouse_ros.learning.rollout_training import (jacobian_fidelity, OUTPUT_NAMES,
                                                      rarer_sign_cell)
from greenhouse_ros.learning.train import (evaluate_growth_by_stage, fold_split,
                                           growth_by_stage_markdown)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--data', type=Path, nargs='+', required=True)
    parser.add_argument('--checkpoint', nargs='+', default=[],
                        help='checkpoints without suffix (default: the shipped GRU and LSTM)')
    parser.add_argument('--fold', type=int, default=9)
    parser.add_argument('--windows', type=int, default=2000)
    args = parser.parse_args()
    models = ([(Path(c).name, load_checkpoint(c)) for c in args.checkpoint]
              or [(DEFAULTS[a], load_default(a)) for a in ('gru', 'lstm')])
    episodes, _ = load_data(args.data)
    print('error / size of the true derivative: last row | older rows '
          f'(held-out fold {args.fold} of {", ".join(d.name for d in args.data)})\n')
    print('| model | output | ' + ' | '.join(JACOBIAN_LABELS) + ' |')
    print('|---|---|' + '---:|' * len(JACOBIAN_LABELS))
    fidelities = {}
    for name, predictor in models:
        test = fold_split(episodes, predictor.architecture.window, args.fold).test
        if not len(test):
            raise SystemExit(f'--data: fold {args.fold} holds no window of '
                             f'{predictor.architecture.window} steps')
        fidelity = fidelities[name] = jacobian_fidelity(
            predictor, episodes, test[::max(1, len(test) // args.windows)])
        for o, output in enumerate(OUTPUT_NAMES):
            cells = [f"{fidelity['last_row_error'][o][c]:.2f} \\| "
                     f"{fidelity['older_rows_effect'][o][c]:.2f}"
                     for c in range(len(JACOBIAN_LABELS))]
            print(f'| {name} | {output} | ' + ' | '.join(cells) + ' |', flush=True)
    print("\nwhere the plant's derivative has its rarer sign: the network's sign right on how "
          "many of those windows (their share of all; –: the plant's keeps one sign)\n")
    print('| model | output | ' + ' | '.join(JACOBIAN_LABELS) + ' |')
    print('|---|---|' + '---:|' * len(JACOBIAN_LABELS))
    for name, fidelity in fidelities.items():
        for o, output in enumerate(OUTPUT_NAMES):
            agreement, share = (fidelity[k][o] for k in ('rarer_sign_agreement',
                                                         'rarer_sign_share'))
            print(f'| {name} | {output} | ' + ' | '.join(
                rarer_sign_cell(a, f) for a, f in zip(agreement, share))
                + ' |')
    for name, predictor in models:
        test = fold_split(episodes, predictor.architecture.window, args.fold).test
        print(f"\n{name}: one step ahead, dry weight's change by crop stage "
              '[g m-2 per 900 s] (`learning.train.growth_by_stage`)\n')
        print(growth_by_stage_markdown(evaluate_growth_by_stage(predictor, episodes, test)),
              flush=True)


if __name__ == '__main__':
    main()
