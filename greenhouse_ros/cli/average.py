"""`greenhouse-ros average`: one checkpoint whose weights are the mean of several seeds' runs.

For the runs of one recipe that differ in `--seed` alone, each fine-tuned from the same
`--init` checkpoint (learning/averaging.py: why, and what is refused). The average is scored
on the same held-out fold of `--data` as `train` scores a run, and carries the members'
common back-off; the members' own records are kept under 'average_of' in its JSON.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from greenhouse_ros.errors import ConfigError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('checkpoints', metavar='CHECKPOINT', nargs='+',
                        help='the runs to average (paths without suffix), at least two')
    parser.add_argument('--data', type=Path, nargs='+', required=True,
                        help="dataset folders to score the average on (the members' own)")
    parser.add_argument('--out', type=Path, required=True,
                        help='checkpoint path (writes OUT.pt and OUT.json)')
    parser.add_argument('--no-response-report', action='store_true',
                        help='skip the input-response benchmark (about 30 s)')


def main(args: argparse.Namespace) -> int:
    from greenhouse_ros.cli.train import load_data, report_and_save
    from greenhouse_ros.learning.averaging import average_weights, largest_weight_spread
    from greenhouse_ros.learning.checkpoints import checkpoint_files, load_checkpoint
    from greenhouse_ros.learning.train import fold_split
    # Resolved: 'models/x' and './models/x' are one file.
    out_files = [f.resolve() for f in checkpoint_files(args.out)]
    for path in args.checkpoints:
        if [f.resolve() for f in checkpoint_files(path)] == out_files:
            raise ConfigError(f'out={str(args.out)!r}: is one of the checkpoints to average')
    members = [(str(path), load_checkpoint(path)) for path in args.checkpoints]
    average = average_weights(members)
    fold = members[0][1].info.get('fold')
    if not isinstance(fold, int):
        raise ConfigError(f'{members[0][0]}: fold={fold!r} in its record; the held-out fold '
                          'it was trained without is needed to score the average')
    episodes, steps = load_data(args.data)
    split = fold_split(episodes, average.architecture.window, fold)
    start = average.info['init']['checkpoint']
    print(f'average of {len(members)} checkpoints fine-tuned from {start}; largest '
          f'difference of one weight between two of them '
          f'{largest_weight_spread([m for _, m in members]):.4g}; fold {fold} held out\n')
    report_and_save(average, episodes, steps, split.test, fold,
                    {'data': [str(d) for d in args.data], 'fold': fold,
                     'train_windows': len(split.train)}, args.out,
                    response_report=not args.no_response_report)
    return 0
