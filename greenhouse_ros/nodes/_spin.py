"""The one way every node starts, spins and stops (the Jazzy idiom of ros2/demos)."""

from __future__ import annotations

import os
import sys
from typing import Callable, Sequence, TypeVar

# The PyPI ROS 2 wheels do not set AMENT_PREFIX_PATH; their share/ lives in this prefix.
os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)
# Discovery stays on this host unless the user opens it (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET).
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import rclpy  # noqa: E402
from rclpy.exceptions import ParameterException  # noqa: E402
from rclpy.executors import (Executor, ExternalShutdownException,  # noqa: E402
                             SingleThreadedExecutor)
from rclpy.node import Node  # noqa: E402

from greenhouse_ros.errors import GreenhouseError  # noqa: E402


EXECUTOR_VARIABLE = 'GREENHOUSE_ROS_EXECUTOR'
"""'events' (the default) or 'single': which executor the nodes spin on."""


def make_executor() -> Executor:
    """rclpy's EventsExecutor (C++, Jazzy's rclpy.experimental) where it exists: it spends
    0.35-0.6 of the CPU per message of the SingleThreadedExecutor (`GREENHOUSE_ROS_EXECUTOR=single
    python bench/bench_soak.py --days 3 --controller rule` against the same without it), and
    the graph is mostly message handling; else, or when asked, the SingleThreadedExecutor."""
    choice = os.environ.get(EXECUTOR_VARIABLE, 'events')
    if choice not in ('events', 'single'):
        raise GreenhouseError(f'{EXECUTOR_VARIABLE}={choice!r}: expected events or single')
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        return SingleThreadedExecutor()
    return EventsExecutor() if choice == 'events' else SingleThreadedExecutor()


T = TypeVar('T')
N = TypeVar('N', bound=Node)


def spin_node(factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """Init, build the node, spin until shutdown or the node finishes; exit code 0 or 2."""
    return spin_nodes([factory], args)


def spin_nodes(factories: Sequence[Callable[[], Node]], args: list[str] | None = None, *,
               done: Callable[[list[Node]], bool] | None = None, timeout_s: float = 0.5) -> int:
    """Init, build the nodes in order, spin them on one executor until shutdown or `done`
    (default: a node says it has `finished`; asked at least every `timeout_s`); destroy them
    in reverse order. Exit code 0, or 2 with the error on stderr when a node cannot start or
    fails."""
    rclpy.init(args=args)
    nodes: list[Node] = []
    code = 0
    finished = done or (lambda ns: any(getattr(n, 'finished', False) for n in ns))
    try:
        for factory in factories:
            nodes.append(factory())
        executor = make_executor()
        for node in nodes:
            executor.add_node(node)
        while rclpy.ok() and not finished(nodes):
            executor.spin_once(timeout_sec=timeout_s)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (GreenhouseError, FileNotFoundError, ParameterException) as error:
        print(f'[ERROR] {error}', file=sys.stderr)
        code = 2
    finally:
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def run_with_node(factory: Callable[[], N], work: Callable[[N], T]) -> T:
    """Init, build the node, run `work(node)` to completion, clean up (for one-shot tools)."""
    rclpy.init()
    node = factory()
    try:
        return work(node)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
