"""`greenhouse-ros crossval`: the paper's 10-fold grid (or any subset), Tables 3-4, Figures 3-4."""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
from typing import Any

from greenhouse_ros.cli._executor import add_executor_arguments, executor_config
from greenhouse_ros.cli.train import add_training_arguments, training_config
from greenhouse_ros.learning.cross_validation import (best, box_plots, cross_validate, grid,
                                                      learning_curve, PAPER_GRID, table3,
                                                      table4)
from greenhouse_ros.sweeps import ExecutorConfig, session


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--data', type=Path, required=True, help='dataset folder')
    parser.add_argument('--out', type=Path, required=True, help='results folder (resumable)')
    parser.add_argument('--arch', nargs='+', default=list(PAPER_GRID['arch']))
    parser.add_argument('--window', nargs='+', type=int, default=list(PAPER_GRID['window']))
    parser.add_argument('--batch', nargs='+', type=int, default=list(PAPER_GRID['batch']))
    parser.add_argument('--folds', type=int, default=10)
    parser.add_argument('--fold', nargs='+', type=int, default=None,
                        help='run only these folds (default: all)')
    parser.add_argument('--max-test-windows', type=int, default=0,
                        help='score each fold on at most this many test windows, evenly '
                             'spread (0: all)')
    parser.add_argument('--learning-curve', action='store_true',
                        help='also Figure 4 for the best GRU and LSTM (5-95 %% of the data)')
    parser.add_argument('--curve-batch', type=int, default=None,
                        help="batch size of the learning curve (default: the best GRU's)")
    add_training_arguments(parser)
    add_executor_arguments(parser, gpus=True)


def main(args: argparse.Namespace) -> int:
    executor = executor_config(args)
    with session(executor):   # one Ray connection for the cells and the learning curve
        return _cross_validate(args, executor)


def _cross_validate(args: argparse.Namespace, executor: ExecutorConfig) -> int:
    folds = args.fold if args.fold is not None else list(range(args.folds))
    cells = grid(args.arch, args.window, args.batch, folds)
    config = training_config(args)
    from tqdm import tqdm
    with tqdm(total=len(cells), unit='cell', file=sys.stderr,
              mininterval=0.5 if sys.stderr.isatty() else 30.0) as bar:
        bar.update(0)

        def progress(row: dict[str, Any]) -> None:
            bar.set_postfix_str(f'{row["arch"]} WS {row["window"]} BS {row["batch"]} '
                                f'fold {row["fold"]}: RMSE {row["rmse"]:.4f}')
            bar.update(1)
        rows = cross_validate(args.data, cells, args.out, config, folds=args.folds,
                              executor=executor, residual=args.residual,
                              max_test_windows=args.max_test_windows, progress=progress)
    rows = [r for r in rows if (r['arch'], r['window'], r['batch'], r['fold'])
            in {c.key for c in cells}]
    t3, t4 = table3(rows), table4(rows)
    (args.out / 'table3.md').write_text(t3 + '\n')
    (args.out / 'table4.md').write_text(t4 + '\n')
    box_plots(rows, args.out / 'figure3_boxplots.png')
    print('Table 3 (scaled outputs, mean ± std over folds)\n' + t3)
    print('\nTable 4 (GRU vs LSTM, RMSE over folds)\n' + t4)
    if args.learning_curve:
        pairs = [(a, best(rows, a)[1]) for a in sorted({str(r['arch']) for r in rows})]
        batch = args.curve_batch or best(rows, pairs[0][0])[0]
        learning_curve(args.data, pairs, batch, config,
                       [0.05, 0.15, 0.3, 0.45, 0.6, 0.75, 0.95],
                       args.out / 'figure4_learning_curve.png', residual=args.residual,
                       executor=executor, progress=lambda text: print(text, file=sys.stderr))
    print(f'\nwrote table3.md, table4.md and the figures to {args.out}/', file=sys.stderr)
    return 0
