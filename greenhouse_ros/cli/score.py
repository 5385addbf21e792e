"""`greenhouse-ros score BAG [BAG ...]`: the paper's table from bags alone (SPEC §6, §7)."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys

from greenhouse_ros.bag import ON_CONFLICT, read_bag
from greenhouse_ros.scores import markdown_table, score, write_figures


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('bags', nargs='+', type=Path, metavar='BAG',
                        help='MCAP files of runs, or their rosbag2 folders')
    parser.add_argument('--json', type=Path, default=None,
                        help='write the scores of every bag to this JSON file (a list)')
    parser.add_argument('--plot', type=Path, default=None,
                        help="write each bag's figures to DIR/<bag name>/")
    parser.add_argument('--allow-truncated', action='store_true',
                        help='score what a cut-off (unfinalised) bag holds instead of failing')
    parser.add_argument('--on-conflict', choices=ON_CONFLICT, default='refuse',
                        help='two different messages of one topic and step: refuse the bag '
                             "(exit 2, default) or keep each step's first message")
    parser.add_argument('--run', default=None, metavar='ID',
                        help='score the messages of this run identity (default: the run its '
                             "recorder names, else the bag's only one; '' : messages that "
                             'name no run)')


def main(args: argparse.Namespace) -> int:
    rows, names, records = [], [], []
    folders: set[str] = set()
    for path in args.bags:
        bag = read_bag(path, allow_truncated=args.allow_truncated, on_conflict=args.on_conflict,
                       run=args.run)
        scores = score(bag.trajectory)
        name = bag.metadata.get('controller') or path.stem
        rows.append(scores)
        names.append(f'{name} ({path.name})')
        rejected = bag.trajectory.meta.get('rejected_messages', 0)
        conflicts = bag.trajectory.meta.get('conflicting_messages', 0)
        foreign = bag.trajectory.meta.get('foreign_messages', 0)
        records.append({'bag': str(path), **{k: (None if isinstance(v, float) and math.isnan(v)
                                                 else v) for k, v in scores.as_dict().items()},
                        'rejected_messages': rejected, 'conflicting_messages': conflicts,
                        'foreign_messages': foreign, 'run_id': bag.trajectory.meta['run_id'],
                        'truncated': bag.truncated,
                        'diagnostics': {node: h.as_dict() for node, h in bag.health.items()}})
        note = ' (truncated)' if bag.truncated else ''
        health = f'; health: {bag.health_line()}' if bag.health else ''
        kept = f', {conflicts} conflicting messages (the first kept)' if conflicts else ''
        others = f', {foreign} messages of other runs skipped' if foreign else ''
        run = bag.trajectory.meta['run_id']
        print(f'{path}: run {run or "(none)"}: {bag.trajectory.steps} steps{note}, {rejected} '
              f'rejected messages{kept}{others}{health}', file=sys.stderr)
        if args.plot is not None:
            name = path.stem if path.stem not in folders else f'{path.parent.name}-{path.stem}'
            folders.add(name)
            folder = args.plot / name
            folder.mkdir(parents=True, exist_ok=True)
            write_figures(bag.trajectory, folder)
    print(markdown_table(rows, label='Run', names=names))
    if args.json is not None:
        args.json.write_text(json.dumps(records, indent=2) + '\n')
    return 0
