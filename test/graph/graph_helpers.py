"""Graph tests: the console scripts as separate processes talking over DDS on this host."""

import itertools
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

import pytest

BIN = Path(sys.executable).parent
_domains = itertools.count(61)


def executable(name: str) -> str:
    path = shutil.which(name, path=str(BIN))
    assert path is not None, f'{name} is not installed next to {sys.executable}'
    return path


def child_pid(parent: int, name: str) -> int:
    """The pid of the child process of `parent` whose command line names `name`."""
    for stat in Path('/proc').glob('[0-9]*/stat'):
        try:
            ppid = int(stat.read_text().rsplit(')', 1)[1].split()[1])
            command = (stat.parent / 'cmdline').read_bytes().decode(errors='replace')
        except (OSError, IndexError, ValueError):
            continue
        if ppid == parent and name in command:
            return int(stat.parent.name)
    raise LookupError(f'no child of {parent} runs {name}')


@pytest.fixture
def ros_env():
    """An environment with a ROS domain of this test's own, so tests cannot hear each other."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(next(_domains)),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
    return env


class Graph:
    """Started node processes, their logs, and a clean stop."""

    def __init__(self, env, logs: Path):
        self.env, self.logs, self.processes = env, logs, {}
        logs.mkdir(parents=True, exist_ok=True)

    def start(self, name: str, *params: str, executable_name: str | None = None):
        args = [executable(executable_name or name)]
        if params:
            args += ['--ros-args', *[a for p in params for a in ('-p', p)]]
        log = (self.logs / f'{name}.log').open('w')
        self.processes[name] = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT,
                                                env=self.env, stdin=subprocess.DEVNULL)
        return self.processes[name]

    def log(self, name: str) -> str:
        return (self.logs / f'{name}.log').read_text(errors='replace')

    def wait(self, name: str, timeout: float) -> int:
        return self.processes[name].wait(timeout=timeout)

    def stop(self, sig=signal.SIGINT, timeout: float = 20.0) -> None:
        for p in self.processes.values():
            if p.poll() is None:
                p.send_signal(sig)
        deadline = time.monotonic() + timeout
        for p in self.processes.values():
            try:
                p.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()


@pytest.fixture
def graph(ros_env, tmp_path):
    g = Graph(ros_env, tmp_path / 'logs')
    yield g
    g.stop()
