"""`greenhouse-ros replay BAG`: publish a bag's topics on the live graph with its clock."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import sys

from greenhouse_ros.bag import BagRunError, contract, read_bag
from greenhouse_ros.bag.reader import bag_file


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('bag', type=Path, metavar='BAG',
                        help='MCAP file of a run, or its rosbag2 folder')
    parser.add_argument('--rate', type=float, default=200.0,
                        help='simulated steps (900 s) per wall second (default 200)')
    parser.add_argument('--wait-s', type=float, default=2.0,
                        help='wait this long for subscribers before the first message [s]')
    parser.add_argument('--skip-metrics', action='store_true',
                        help=f'do not republish {contract.METRICS.name} (let a live '
                             'metrics_recorder publish its own)')
    parser.add_argument('--domain-id', type=int, default=None, help='ROS_DOMAIN_ID to use')


def main(args: argparse.Namespace) -> int:
    # A clear error for a foreign or cut-off file, before any publishing; a bag with
    # conflicting messages, or with several runs' messages, is replayed as recorded.
    try:
        bag = read_bag(args.bag, on_conflict='first')
        path, run = bag.path, bag.trajectory.meta['run_id']
    except BagRunError:   # read through: a file of the contract, of more than one run
        path, run = bag_file(args.bag), None
    if args.rate <= 0:
        raise ValueError(f'rate={args.rate!r}: must be > 0')
    if args.domain_id is not None:
        os.environ['ROS_DOMAIN_ID'] = str(args.domain_id)
    from greenhouse_ros.nodes._spin import run_with_node
    from greenhouse_ros.nodes.bag_player import BagPlayer
    skip = (contract.METRICS.name,) if args.skip_metrics else ()
    count = run_with_node(lambda: BagPlayer(path, rate_steps_per_s=args.rate,
                                            wait_s=args.wait_s, skip_topics=skip),
                          lambda node: node.play())
    # The messages name the run that recorded them: a live node takes them only with its id.
    if run is None:
        whose = ' of several runs'
    else:
        whose = f' of run {run} (a live node takes them with run_id:={run})' if run else ''
    print(f'replayed {count} messages{whose} from {args.bag}', file=sys.stderr)
    return 0
