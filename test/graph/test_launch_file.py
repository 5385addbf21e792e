"""launch/greenhouse.launch.py without ROS 2 launch (not in the PyPI family here): its actions
built against stand-ins for `launch` and `launch_ros`, their substitutions resolved as launch
would, and the resulting command lines run. What launch itself adds (its process handling,
a temporary YAML for each dict of parameters) is not tested here."""

from dataclasses import fields
from datetime import datetime
import importlib.util
from pathlib import Path
import signal
import subprocess
import sys
import types

from graph_helpers import executable
import pytest

from greenhouse_ros import graph_config
from greenhouse_ros.bag.reader import read_bag
from greenhouse_ros.closed_loop import run_closed_loop
from greenhouse_ros.wiring import make_controller, make_weather

ROOT = Path(__file__).resolve().parents[2]
LAUNCH_FILE = ROOT / 'launch' / 'greenhouse.launch.py'


class _Substitution:
    def resolve(self, values: dict[str, str]) -> str:
        raise NotImplementedError


class LaunchConfiguration(_Substitution):
    def __init__(self, name):
        self.name = name

    def resolve(self, values):
        return values[self.name]


class PythonExpression(_Substitution):
    def __init__(self, parts):
        self.parts = parts

    def resolve(self, values):
        return str(eval(resolve(self.parts, values)))   # what launch's PythonExpression does


class _Condition:
    def __init__(self, predicate, negate):
        self.predicate, self.negate = predicate, negate

    def holds(self, values):
        text = resolve(self.predicate, values).strip().lower()
        assert text in ('true', 'false', '1', '0'), f'not a boolean for launch: {text!r}'
        return (text in ('true', '1')) != self.negate


def resolve(value, values) -> str:
    """A SomeSubstitutionsType as launch performs it: text, a substitution, or a list of
    them concatenated."""
    if isinstance(value, str):
        return value
    if isinstance(value, _Substitution):
        return value.resolve(values)
    return ''.join(resolve(part, values) for part in value)


class ParameterValue:
    """launch_ros's typed parameter value: value_type=str keeps the text as it is."""

    def __init__(self, value, value_type):
        assert value_type is str
        self.value = value


class Record:
    """Any launch action: its keyword arguments kept."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


@pytest.fixture
def launch_file(monkeypatch):
    """The launch file's module, built against the stand-ins; share directory: the checkout."""
    modules = {
        'launch': {'LaunchDescription': Record},
        'launch.actions': {'DeclareLaunchArgument': Record},
        'launch.conditions': {'IfCondition': lambda p: _Condition(p, False),
                              'UnlessCondition': lambda p: _Condition(p, True)},
        'launch.substitutions': {'LaunchConfiguration': LaunchConfiguration,
                                 'PythonExpression': PythonExpression},
        'launch_ros': {}, 'launch_ros.actions': {'Node': Record},
        'launch_ros.parameter_descriptions': {'ParameterValue': ParameterValue},
        'ament_index_python': {},
        'ament_index_python.packages': {'get_package_share_directory': lambda _: str(ROOT)},
    }
    for name, members in modules.items():
        monkeypatch.setitem(sys.modules, name, types.SimpleNamespace(**members))
    spec = importlib.util.spec_from_file_location('greenhouse_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def commands(launch_file, **given) -> list[list[str]]:
    """The command line of each process the launch would start with these arguments."""
    description = launch_file.generate_launch_description().args[0]
    declared = {a.args[0]: a.kwargs['default_value'] for a in description
                if 'default_value' in a.kwargs}
    unknown = set(given) - set(declared)
    assert not unknown, f'not launch arguments: {unknown}'
    values = {**declared, **given}
    out = []
    for node in description:
        if 'executable' not in node.kwargs or not node.kwargs['condition'].holds(values):
            continue
        argv = [executable(node.kwargs['executable'])]
        argv += [resolve(a, values) for a in node.kwargs.get('arguments', [])]
        parameters = node.kwargs.get('parameters', [])
        if parameters:
            argv.append('--ros-args')
            for item in parameters:
                if isinstance(item, str):
                    argv += ['--params-file', item]
                else:
                    for key, value in item.items():   # as rcl's `-p` takes each type
                        text = (f"'{resolve(value.value, values)}'"
                                if isinstance(value, ParameterValue) else
                                str(value).lower() if isinstance(value, bool)
                                else resolve(value, values))
                        argv += ['-p', f'{key}:={text}']
        out.append(argv)
    return out


def test_every_parameter_the_launch_file_sets_is_one_its_node_declares(launch_file):
    config = {'metrics_recorder': graph_config.MetricsRecorderConfig,   # in launch order
              'plant_sim': graph_config.PlantSimConfig,
              'nmpc_controller': graph_config.NMPCControllerConfig,
              'weather_replayer': graph_config.WeatherReplayerConfig}
    [graph] = commands(launch_file, single_process='true', run_id='rsame')
    assert graph[-1] == '--'
    sections, section = [], []
    for token in graph[1:]:
        if token == '--':
            sections.append(section)
            section = []
        else:
            section.append(token)
    own_processes = commands(launch_file, run_id='rsame')
    assert [s[0] for s in sections] == [Path(p[0]).name for p in own_processes] == list(config)
    for own, section in zip(own_processes, sections):
        name = section[0]
        given = dict(own[i + 1].split(':=', 1) for i, a in enumerate(own) if a == '-p')
        declared = {f.name: f.type for f in fields(config[name])} | {'use_sim_time': 'bool'}
        assert given and set(given) <= set(declared), (name, set(given) - set(declared))
        for key, text in given.items():   # strings quoted, so YAML cannot retype them
            assert (text[:1] == text[-1:] == "'") == (declared[key] in (str, 'str')), key
        # One process or four: each node gets the same parameters file and overrides.
        assert own[1:] == section[1:], name
        assert own[1:3] == ['--ros-args', '--params-file'] and Path(own[3]).is_file()


@pytest.mark.parametrize('model, horizon, name', [
    ('van_henten', '24', 'mpc24'), ('gru', '12', 'gru12'), ('lstm', '6', 'lstm6'),
    ('rule', '24', 'rule')])
def test_the_bag_names_the_controller_as_the_cli_does(launch_file, model, horizon, name):
    [recorder, *_] = commands(launch_file, model=model, horizon=horizon)
    assert f"controller:='{name}'" in recorder


@pytest.mark.ros
@pytest.mark.parametrize('single_process', ['false', 'true'])
def test_the_launch_files_processes_run_a_season_as_the_in_process_loop(
        launch_file, ros_env, tmp_path, single_process):
    bag = tmp_path / 'run.mcap'
    argvs = commands(launch_file, model='rule', days='0.5', bag_path=str(bag),
                     start='2014-03-01', single_process=single_process, run_id='rlaunchtest')
    assert len(argvs) == (1 if single_process == 'true' else 4)
    logs = [(tmp_path / f'{i}.log').open('w') for i in range(len(argvs))]
    processes = [subprocess.Popen(argv, env=ros_env, stdout=log, stderr=subprocess.STDOUT,
                                  stdin=subprocess.DEVNULL) for argv, log in zip(argvs, logs)]
    try:
        # The replayer (last of the four, or the one process) ends with the season.
        assert processes[-1].wait(timeout=120) == 0
        for p in processes[:-1]:
            p.send_signal(signal.SIGINT)
            assert p.wait(timeout=30) == 0
    finally:
        for p in processes:
            if p.poll() is None:
                p.kill()
        for log in logs:
            log.close()
    text = '\n'.join(p.read_text() for p in tmp_path.glob('*.log'))
    recorded = read_bag(bag)
    assert recorded.trajectory.meta['run_id'] == 'rlaunchtest', text
    assert recorded.metadata['controller'] == 'rule'
    reference = run_closed_loop(make_controller('rule'), make_weather(
        'synthetic', start=datetime(2014, 3, 1), days=0.5), forecast_steps=24)
    assert len(recorded.trajectory) == len(reference)
    for part in ('d', 'x', 'y'):
        assert abs(getattr(recorded.trajectory, part) - getattr(reference, part)).max() < 1e-9
