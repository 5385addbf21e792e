"""`greenhouse-ros run`: the four nodes as separate processes over DDS, then the bag's scores.

Starts metrics_recorder, plant_sim, nmpc_controller and weather_replayer, waits for the season
to end (the replayer exits), stops the others with SIGINT (the recorder finalises the bag),
scores the bag and leaves in --out: run.mcap and its rosbag2 metadata.yaml, trajectory.csv,
scores.json, the figures and each node's log under logs/. The four nodes share a run identity
drawn at start (`--run-id`): each sends it in every message and takes only messages that carry
it, so two runs on one ROS domain do not steer each other.
"""

from __future__ import annotations

import argparse
from datetime import datetime
import os
from pathlib import Path
import re
import secrets
import signal
import subprocess
import sys
import time
from typing import Callable, Mapping

from greenhouse_ros.bag import read_bag
from greenhouse_ros.cli.simulate import (add_controller_arguments, add_weather_arguments,
                                         CONTROLLER_HELP)
from greenhouse_ros.errors import GreenhouseError
from greenhouse_ros.graph_config import (MetricsRecorderConfig, MODEL_OF_CONTROLLER,
                                         NMPCControllerConfig, PlantSimConfig,
                                         WeatherReplayerConfig)
from greenhouse_ros.scores import markdown_table, score, write_figures, write_scores_json
from greenhouse_ros.wiring import controller_name, make_weather, scenario_name

_DAY = re.compile(r'day (\d+(?:\.\d+)?) of')
EXECUTABLES = ('module', 'ament')
PACKAGE = 'greenhouse_ros'


class GraphError(GreenhouseError, RuntimeError):
    """A node of the graph failed or the season did not finish in time."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--controller', choices=tuple(MODEL_OF_CONTROLLER), default='mpc',
                        help=CONTROLLER_HELP)
    add_weather_arguments(parser)
    add_controller_arguments(parser)
    parser.add_argument('--out', type=Path, default=None,
                        help='output folder (default bags/<controller>-<wall time>)')
    parser.add_argument('--real-time-factor', type=float, default=0.0,
                        help='simulated seconds per wall second; 0 (default) = lock-step')
    parser.add_argument('--domain-id', type=int, default=None,
                        help="ROS_DOMAIN_ID of the graph (default: the environment's, else 0)")
    parser.add_argument('--run-id', default=None, metavar='ID',
                        help="run identity the nodes send and require (default: 'r' and 16 "
                             'random hex digits; give one to attach a node of your own to the '
                             'run)')
    parser.add_argument('--timeout-s', type=float, default=None,
                        help='give up after this wall time [s] (default: none)')
    parser.add_argument('--no-figures', action='store_true', help='skip the PNG figures')
    parser.add_argument('--single-process', action='store_true',
                        help='the four nodes in one process on one executor (greenhouse_graph, '
                             'as a component container composes nodes): the same topics, '
                             'messages and bag, without the delivery between processes')
    parser.add_argument('--executables', choices=EXECUTABLES, default='module',
                        help="how nodes start: 'module' (python -m, this installation) or "
                        "'ament' (lib/greenhouse_ros/<node> of the package's prefix in "
                        'AMENT_PREFIX_PATH, as `ros2 run` finds them: a colcon install)')


def _ros_args(params: Mapping[str, object]) -> list[str]:
    args = ['--ros-args']
    for name, value in params.items():
        if isinstance(value, bool):
            text = str(value).lower()
        elif isinstance(value, str):   # YAML single quotes: a string, whatever it looks like
            text = "'" + value.replace("'", "''") + "'"
        else:
            text = repr(value)
        args += ['-p', f'{name}:={text}']
    return args


GENERATED_CODE_STARTUP_S = 1800.0
"""The replayer's wait for the graph where the controller compiles its NLP before it
subscribes: a network MPC's first build takes minutes on two cores (then it is cached)."""


def _startup_timeout_s(args: argparse.Namespace) -> float:
    if args.generated_code and args.controller != 'rule':
        return GENERATED_CODE_STARTUP_S
    return WeatherReplayerConfig.startup_timeout_s


def node_commands(args: argparse.Namespace, bag: Path, scenario: str, controller: str,
                  start: str, run_id: str = '') -> dict[str, list[str]]:
    """The command line of each process: one per node, parameters validated by their config
    dataclasses; with `--single-process` one, greenhouse_graph, holding the four."""
    how = getattr(args, 'executables', 'module')
    ros_args = node_ros_args(args, bag, scenario, controller, start, run_id)
    if getattr(args, 'single_process', False):
        sections = [arg for name, node_args in ros_args.items()
                    for arg in (name, *node_args, '--')]
        return {GRAPH_PROCESS: [*node_executable(GRAPH_PROCESS, how), *sections]}
    return {name: [*node_executable(name, how), *node_args]
            for name, node_args in ros_args.items()}


GRAPH_PROCESS = 'greenhouse_graph'
"""The executable that holds every node in one process (`--single-process`)."""


def node_ros_args(args: argparse.Namespace, bag: Path, scenario: str, controller: str,
                  start: str, run_id: str = '') -> dict[str, list[str]]:
    """Each node's `--ros-args` section, parameters validated by their config dataclasses."""
    replayer = WeatherReplayerConfig(weather=str(args.weather), start=start,
                                     days=float(args.days), seed=args.seed,
                                     horizon=args.horizon,
                                     real_time_factor=args.real_time_factor,
                                     startup_timeout_s=_startup_timeout_s(args), run_id=run_id)
    nmpc = NMPCControllerConfig(model=MODEL_OF_CONTROLLER[args.controller], horizon=args.horizon,
                                backend=args.backend, checkpoint=args.checkpoint,
                                generated_code=args.generated_code,
                                run_id=run_id)
    recorder = MetricsRecorderConfig(bag_path=str(bag), scenario=scenario,
                                     controller=controller, start=start, run_id=run_id)
    plant = PlantSimConfig(run_id=run_id)
    sim_time = {'use_sim_time': True}   # everyone but the clock's owner
    parameters = {'metrics_recorder': {**sim_time, **vars(recorder)},
                  'plant_sim': {**sim_time, 'run_id': plant.run_id},
                  'nmpc_controller': {**sim_time, **vars(nmpc)},
                  'weather_replayer': vars(replayer)}
    return {name: _ros_args(values) for name, values in parameters.items()}


def node_executable(name: str, how: str = 'module') -> list[str]:
    """The command that starts node (or greenhouse_graph) `name`: this installation's module,
    or the executable that `ros2 run greenhouse_ros <name>` would start (lib/<package>/<name>
    under the package's prefix in the ament index)."""
    if how == 'module':
        return [sys.executable, '-m', f'greenhouse_ros.nodes.{name}']
    try:
        from ament_index_python.packages import get_package_prefix, PackageNotFoundError
    except ImportError as error:
        raise GraphError("executables='ament': needs ament_index_python (a ROS 2 install, "
                         'or pip install ros-jazzy-ament-index-python)') from error
    try:
        prefix = Path(get_package_prefix(PACKAGE))
    except (PackageNotFoundError, OSError) as error:   # OSError: AMENT_PREFIX_PATH unset
        raise GraphError(f"executables='ament': {PACKAGE} is not in the ament index "
                         f"(AMENT_PREFIX_PATH={os.environ.get('AMENT_PREFIX_PATH', '')!r}): "
                         f'{error}') from error
    path = prefix / 'lib' / PACKAGE / name
    if not os.access(path, os.X_OK):
        raise GraphError(f"executables='ament': {path} is missing or not executable")
    return [str(path)]


def _stop(processes: dict[str, subprocess.Popen], grace_s: float = 20.0) -> None:
    for p in processes.values():
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    deadline = time.monotonic() + grace_s
    for p in processes.values():
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def _tail(path: Path, lines: int = 8) -> str:
    text = path.read_text(errors='replace').splitlines() if path.exists() else []
    return '\n'.join(text[-lines:])


def new_run_id() -> str:
    """A run identity no other run on the domain is likely to have: 'r' and 64 random bits in
    hex (the letter first, so that a parameter parser never reads it as a number)."""
    return 'r' + secrets.token_hex(8)


def run_graph(args: argparse.Namespace, out: Path, *,
              progress: Callable[[float], None] | None = None) -> tuple[Path, int]:
    """Run the season through the graph; returns the bag path and the season's steps.
    Raises GraphError."""
    weather = make_weather(args.weather, start=args.start, days=args.days, seed=args.seed)
    scenario = scenario_name(weather)
    start = f'{weather.start:%Y-%m-%d}' if weather.start else ''
    controller = controller_name(args.controller, args.horizon)
    bag = out / 'run.mcap'
    logs = out / 'logs'
    logs.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    if args.domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(args.domain_id)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['PYTHONUNBUFFERED'] = '1'
    processes: dict[str, subprocess.Popen] = {}
    files = []
    t0 = time.monotonic()
    try:
        run_id = getattr(args, 'run_id', None) or new_run_id()
        commands = node_commands(args, bag, scenario, controller, start, run_id)
        for name, command in commands.items():
            log = (logs / f'{name}.log').open('w')
            files.append(log)
            processes[name] = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT,
                                               env=env, stdin=subprocess.DEVNULL)
        # The process that holds the replayer ends when the season is complete.
        last = GRAPH_PROCESS if GRAPH_PROCESS in processes else 'weather_replayer'
        replayer = processes[last]
        while replayer.poll() is None:
            for name, p in processes.items():
                if p.poll() is not None and name != last:
                    raise GraphError(f'{name} exited with {p.returncode}:\n'
                                     f'{_tail(logs / f"{name}.log")}')
            if args.timeout_s is not None and time.monotonic() - t0 > args.timeout_s:
                raise GraphError(f'the season did not finish within {args.timeout_s:g} s')
            if progress is not None:
                days = _DAY.findall((logs / f'{last}.log').read_text(errors='replace'))
                progress(float(days[-1]) if days else 0.0)
            time.sleep(0.2)
        if replayer.returncode != 0:
            raise GraphError(f'{last} exited with {replayer.returncode}:\n'
                             f'{_tail(logs / f"{last}.log")}')
    finally:
        _stop(processes)
        for f in files:
            f.close()
    return bag, len(weather)


def main(args: argparse.Namespace) -> int:
    out = args.out or Path('bags') / f'{args.controller}-{datetime.now():%Y%m%d-%H%M%S}'
    from tqdm import tqdm
    if args.generated_code and args.controller != 'rule':
        print("nmpc_controller compiles its NLP's functions before step 0 (minutes the first "
              'time, then cached)', file=sys.stderr)
    with tqdm(total=float(args.days), unit='day', desc=f'graph {args.controller}',
              file=sys.stderr, mininterval=0.5 if sys.stderr.isatty() else 15.0,
              bar_format='{l_bar}{bar}| {n:.0f}/{total:.0f} days [{elapsed}<{remaining}]') as bar:
        def progress(days: float) -> None:
            bar.update(days - bar.n)
        t0 = time.monotonic()
        bag_path, steps = run_graph(args, out, progress=progress)
        wall_s = time.monotonic() - t0
    bag = read_bag(bag_path)
    trajectory = bag.trajectory
    scores = score(trajectory)
    trajectory.write_csv(out / 'trajectory.csv')
    write_scores_json(scores, out / 'scores.json')
    if not args.no_figures:
        write_figures(trajectory, out)
    print(markdown_table([scores]))
    print(f'health (/diagnostics): {bag.health_line() or "none recorded"}', file=sys.stderr)
    print(f'{trajectory.steps} steps through the graph (run {trajectory.meta["run_id"]}) in '
          f'{wall_s:.1f} s; wrote {out}/', file=sys.stderr)
    if trajectory.steps != steps:   # every node exited 0, but the bag is what counts
        raise GraphError(f"the bag holds {trajectory.steps} of the season's {steps} steps "
                         f'(the files in {out}/ score those; see {out}/logs/)')
    return 0
