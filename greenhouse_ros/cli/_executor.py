"""The executor options every sweep (`dataset`, `crossval`, `bench table`) takes."""

from __future__ import annotations

import argparse
import os

from greenhouse_ros.sweeps import ExecutorConfig, EXECUTORS


def add_executor_arguments(parser: argparse.ArgumentParser, *, gpus: bool = False) -> None:
    group = parser.add_argument_group(
        'where the units run', 'local worker processes (the default) or tasks on a Ray cluster')
    group.add_argument('--executor', choices=EXECUTORS, default='local',
                       help='local: --jobs processes on this machine; ray: one Ray task per '
                            'unit (needs `tools/install.sh --ray`)')
    group.add_argument('--jobs', type=int, default=1,
                       help='local: parallel processes (one per core); ray without a cluster: '
                            "the local instance's CPUs (default: all)")
    group.add_argument('--address', default=os.environ.get('RAY_ADDRESS'),
                       help='ray: the cluster to join (auto, HOST:PORT or ray://HOST:PORT; '
                            'default $RAY_ADDRESS; none: a local instance)')
    group.add_argument('--retries', type=int, default=2,
                       help='ray: reruns of a unit that raised or whose worker died, before it '
                            'is reported as failed (default 2)')
    group.add_argument('--cpus-per-task', type=float, default=1.0,
                       help='ray: CPUs each unit reserves (default 1)')
    if gpus:
        group.add_argument('--gpus-per-task', type=float, default=0.0,
                           help='ray: GPUs each unit reserves; a cell given one trains on CUDA '
                                '(default 0)')


def executor_config(args: argparse.Namespace) -> ExecutorConfig:
    return ExecutorConfig(kind=args.executor, jobs=args.jobs, address=args.address,
                          retries=args.retries, cpus_per_task=args.cpus_per_task,
                          gpus_per_task=getattr(args, 'gpus_per_task', 0.0))
