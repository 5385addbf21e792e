"""greenhouse_graph: several of the package's nodes in one process, on one executor.

What a ROS 2 component container does for C++ components, for these rclpy nodes: each node
keeps its name, parameters, topics and QoS, but messages between them stay inside one process
(Fast DDS's intra-process delivery, on by default, hands them to the reader without a
transport), and no message waits for another process to be scheduled. `run --single-process`
starts the whole graph this way; `python bench/bench_soak.py` measures what it saves.

Usage: greenhouse_graph [NODE [--ros-args ARG ... [--]] ...]
Each NODE (weather_replayer, plant_sim, nmpc_controller, metrics_recorder; default all four)
takes the `--ros-args` section that follows it, ended by `--` or the next node, e.g.
  greenhouse_graph plant_sim --ros-args -p use_sim_time:=true -- weather_replayer
It spins until the replayer's season is complete and, where the recorder is in the process,
the recorder holds the season's last step and has then been quiet for QUIET_S; or until
SIGINT / SIGTERM.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import sys
import time
from typing import Callable

from rclpy.node import Node

from greenhouse_ros.errors import ConfigError
from greenhouse_ros.nodes._spin import spin_nodes

NODES = ('metrics_recorder', 'plant_sim', 'nmpc_controller', 'weather_replayer')
"""The composable nodes, in the order they are built (the recorder first, so that it matches
every writer before the replayer says step 0)."""

DRAIN_S = 10.0
"""After the replayer's season is complete: the longest wait [s] for the recorder to hold the
season's last step (those messages are in flight inside this process, normally for a ms)."""

QUIET_S = 0.2
"""...and then for this long [s] no further message (the last step's /diagnostics and
controller status), so the bag holds what a recorder in its own process would."""


@dataclass
class NodeSpec:
    name: str
    ros_args: list[str] = field(default_factory=list)
    """The node's own ROS arguments (parameters, remappings), without `--ros-args` and `--`."""

    @property
    def cli_args(self) -> list[str]:
        return ['--ros-args', *self.ros_args] if self.ros_args else []


def parse_nodes(argv: list[str]) -> list[NodeSpec]:
    """The nodes of a command line (see the module's usage); all four with no arguments.

    Raises:
        ConfigError: an unknown or repeated node, or arguments before the first node.
    """
    specs: list[NodeSpec] = []
    in_ros_args = False
    for arg in argv:
        if in_ros_args:
            if arg == '--ros-args':
                continue   # a second section of the same node
            if arg != '--' and arg not in NODES:   # no ROS argument is a bare node name
                specs[-1].ros_args.append(arg)
                continue
            in_ros_args = False   # `--` or the next node ends the section
        if arg == '--ros-args':
            if not specs:
                raise ConfigError('greenhouse_graph: --ros-args before any node; name the node '
                                  f'it belongs to first (one of {", ".join(NODES)})')
            in_ros_args = True
        elif arg == '--':
            continue
        elif arg not in NODES:
            raise ConfigError(f'greenhouse_graph: node={arg!r}: expected one of '
                              f'{", ".join(NODES)}')
        elif any(spec.name == arg for spec in specs):
            raise ConfigError(f'greenhouse_graph: node={arg!r} given twice: one process holds '
                              'one node of each name')
        else:
            specs.append(NodeSpec(arg))
    return specs or [NodeSpec(name) for name in NODES]


def _node_class(name: str) -> Callable[..., Node]:
    # Imported here: the controller's module pulls in CasADi, a recorder-only process need not.
    if name == 'metrics_recorder':
        from greenhouse_ros.nodes.metrics_recorder import MetricsRecorder
        return MetricsRecorder
    if name == 'plant_sim':
        from greenhouse_ros.nodes.plant_sim import PlantSim
        return PlantSim
    if name == 'nmpc_controller':
        from greenhouse_ros.nodes.nmpc_controller import NMPCController
        return NMPCController
    from greenhouse_ros.nodes.weather_replayer import WeatherReplayer
    return WeatherReplayer


def _factory(spec: NodeSpec) -> Callable[[], Node]:
    cls = _node_class(spec.name)
    # cli_args: this node's section only (the process's own arguments hold no ROS arguments).
    return lambda: cls(cli_args=spec.cli_args)


class _SeasonDone:
    """Done when the replayer has finished and the recorder (if here) holds the last step and
    has then recorded nothing for QUIET_S; or DRAIN_S after the replayer finished (with a
    warning that names what the bag lacks)."""

    def __init__(self) -> None:
        self.finished_at: float | None = None
        self.messages = -1
        self.quiet_since = 0.0
        self.nodes: dict[str, Node] | None = None

    def __call__(self, nodes: list[Node]) -> bool:
        if self.nodes is None:   # asked after every callback: look the nodes up once
            self.nodes = {node.get_name(): node for node in nodes}
        replayer = self.nodes.get('weather_replayer')
        if replayer is None or not getattr(replayer, 'finished', False):
            return False
        recorder = self.nodes.get('metrics_recorder')
        if recorder is None:
            return True
        now = time.monotonic()
        self.finished_at = self.finished_at or now
        messages = recorder.recorded_messages()   # type: ignore[attr-defined]
        if messages != self.messages:
            self.messages, self.quiet_since = messages, now
        steps = recorder.recorded_steps()   # type: ignore[attr-defined]
        if steps > replayer.steps and now - self.quiet_since >= QUIET_S:   # type: ignore
            return True
        if now - self.finished_at < DRAIN_S:
            return False
        recorder.get_logger().warn(
            f'the season is complete but after {DRAIN_S:g} s the bag holds steps 0..'
            f'{steps - 1} of 0..{replayer.steps}')   # type: ignore[attr-defined]
        return True


def main(args: list[str] | None = None) -> int:
    argv = sys.argv[1:] if args is None else args
    try:
        specs = parse_nodes(argv)
    except ConfigError as error:
        print(f'[ERROR] {error}', file=sys.stderr)
        return 2
    return spin_nodes([_factory(spec) for spec in specs], ['greenhouse_graph'],
                      done=_SeasonDone(), timeout_s=QUIET_S / 4)


if __name__ == '__main__':
    raise SystemExit(main())
