"""Node parameters: declared from the config dataclasses, and config/*.yaml matches them."""

from dataclasses import asdict, fields
from pathlib import Path

import pytest
import yaml

from greenhouse_ros import graph_config
from greenhouse_ros.cli.run import _ros_args
from greenhouse_ros.errors import ConfigError

CONFIG = Path(__file__).resolve().parents[2] / 'config'
NODES = {'weather_replayer': graph_config.WeatherReplayerConfig,
         'plant_sim': graph_config.PlantSimConfig,
         'nmpc_controller': graph_config.NMPCControllerConfig,
         'metrics_recorder': graph_config.MetricsRecorderConfig}


@pytest.mark.parametrize('node', NODES)
def test_config_yaml_lists_every_parameter_with_its_default(node):
    data = yaml.safe_load((CONFIG / f'{node}.yaml').read_text())
    assert data[node]['ros__parameters'] == asdict(NODES[node]())


@pytest.mark.parametrize('node', NODES)
def test_every_parameter_is_described(node):
    for f in fields(NODES[node]):
        assert f.metadata.get('description'), f'{node}.{f.name} has no description'


@pytest.mark.parametrize('make, message', [
    (lambda: graph_config.WeatherReplayerConfig(horizon=0), 'horizon=0'),
    (lambda: graph_config.WeatherReplayerConfig(start='9 Feb'), "start='9 Feb'"),
    (lambda: graph_config.NMPCControllerConfig(model='tcn'), "model='tcn'"),
    (lambda: graph_config.NMPCControllerConfig(backend='onnx'), "backend='onnx'"),
    (lambda: graph_config.PlantSimConfig(initial_state=[1.0]), r'initial_state=\[1.0\]'),
    (lambda: graph_config.MetricsRecorderConfig(metrics_period_steps=0),
     'metrics_period_steps=0'),
])
def test_bad_configuration_names_the_field(make, message):
    with pytest.raises(ConfigError, match=message):
        make()


@pytest.mark.parametrize('flag, controller', [([], 'gru'), (['--generated-code'], 'gru'),
                                              (['--generated-code'], 'rule')])
def test_run_passes_generated_code_to_the_controller_and_waits_for_its_build(
        flag, controller, tmp_path):
    from greenhouse_ros.cli.main import build_parser
    from greenhouse_ros.cli.run import GENERATED_CODE_STARTUP_S, node_commands
    args = build_parser().parse_args(['run', '--controller', controller, '--days', '1', *flag])
    commands = node_commands(args, tmp_path / 'run.mcap', 'synthetic', controller, '')
    compiles = bool(flag) and controller != 'rule'
    assert f'generated_code:={str(bool(flag)).lower()}' in commands['nmpc_controller']
    startup = GENERATED_CODE_STARTUP_S if compiles else \
        graph_config.WeatherReplayerConfig().startup_timeout_s
    assert f'startup_timeout_s:={startup!r}' in commands['weather_replayer']


def test_ros_args_quote_strings_so_yaml_keeps_them_strings():
    args = _ros_args({'start': '2014-02-09', 'days': 7.0, 'use_sim_time': True, 'name': "it's"})
    assert args == ['--ros-args', '-p', "start:='2014-02-09'", '-p', 'days:=7.0',
                    '-p', 'use_sim_time:=true', '-p', "name:='it''s'"]


@pytest.mark.ros
def test_declare_config_accepts_an_integer_for_a_float_and_validates():
    import rclpy
    from rclpy.parameter import Parameter

    from greenhouse_ros.nodes._params import declare_config

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('probe', context=context, parameter_overrides=[
            Parameter('days', value=7), Parameter('horizon', value=12)])
        config = declare_config(node, graph_config.WeatherReplayerConfig)
        assert config.days == 7.0 and isinstance(config.days, float) and config.horizon == 12
        descriptor = node.describe_parameter('horizon')
        assert descriptor.read_only and descriptor.integer_range[0].to_value == 96
        assert 'steps of 900 s' in descriptor.description
        node.destroy_node()
        bad = rclpy.create_node('probe2', context=context, parameter_overrides=[
            Parameter('days', value=-1.0)])
        with pytest.raises(ConfigError, match='days=-1.0'):
            declare_config(bad, graph_config.WeatherReplayerConfig)
        bad.destroy_node()
    finally:
        context.try_shutdown()


@pytest.mark.ros
@pytest.mark.parametrize('model, line', [
    ('lstm', 'lstm6: model lstm, horizon 6, backend casadi, back-off Tmin +0.15->0.5 °C, '
             'RH max -0.5->1 %, Tmax -0.2->0.2 °C by day, CO2 max -15->15 ppm\n'),
    ('gru', 'gru6: model gru, horizon 6, backend casadi, back-off Tmin +0.15->0.5 °C, '
            'RH max -0.5->1 %, Tmax -0.2->0.2 °C by day, CO2 max -15->15 ppm, '
            'output correction 0.25 (window)\n')])
def test_the_controller_node_logs_the_back_off_it_plans_with(capfd, model, line):
    # Each default carries its own back-off (the LSTM's 0.15 °C, the GRU's 0.15 with its
    # output correction; NEURAL_MPC has 0.22 and none): a run's log says which.
    import rclpy
    from rclpy.parameter import Parameter

    from greenhouse_ros.nodes.nmpc_controller import NMPCController

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = NMPCController(context=context, parameter_overrides=[
            Parameter('model', value=model), Parameter('horizon', value=6)])
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    assert line in capfd.readouterr().err


def test_single_process_run_gives_greenhouse_graph_each_nodes_own_parameters(tmp_path):
    from greenhouse_ros.cli.main import build_parser
    from greenhouse_ros.cli.run import GRAPH_PROCESS, node_commands
    from greenhouse_ros.nodes.greenhouse_graph import parse_nodes
    parse = build_parser().parse_args
    separate = node_commands(parse(['run', '--days', '2']), tmp_path / 'run.mcap', 'synthetic',
                             'mpc24', '', 'r1')
    single = node_commands(parse(['run', '--days', '2', '--single-process']),
                           tmp_path / 'run.mcap', 'synthetic', 'mpc24', '', 'r1')
    assert list(single) == [GRAPH_PROCESS]
    assert single[GRAPH_PROCESS][:3] == [separate['plant_sim'][0], '-m',
                                         'greenhouse_ros.nodes.greenhouse_graph']
    specs = parse_nodes(single[GRAPH_PROCESS][3:])
    assert [s.name for s in specs] == list(separate)   # the recorder first, the replayer last
    for spec in specs:   # exactly what the node's own process gets after its executable
        assert spec.cli_args == separate[spec.name][3:], spec.name


def test_greenhouse_graph_parses_sections_and_refuses_unknown_or_repeated_nodes():
    from greenhouse_ros.nodes.greenhouse_graph import NODES, parse_nodes
    assert [s.name for s in parse_nodes([])] == list(NODES)
    assert all(s.cli_args == [] for s in parse_nodes([]))
    specs = parse_nodes(['plant_sim', '--ros-args', '-p', 'run_id:=r1', '--', 'weather_replayer',
                         '--ros-args', '-p', 'days:=2.0', '--ros-args', '-r', 'a:=b',
                         'nmpc_controller', '--ros-args', '-p', 'model:=rule', 'metrics_recorder'])
    assert [(s.name, s.cli_args) for s in specs] == [   # a section ends at `--` or a node name
        ('plant_sim', ['--ros-args', '-p', 'run_id:=r1']),
        ('weather_replayer', ['--ros-args', '-p', 'days:=2.0', '-r', 'a:=b']),
        ('nmpc_controller', ['--ros-args', '-p', 'model:=rule']), ('metrics_recorder', [])]
    with pytest.raises(ConfigError, match="node='plant'"):
        parse_nodes(['plant'])
    with pytest.raises(ConfigError, match="node='plant_sim' given twice"):
        parse_nodes(['plant_sim', '--ros-args', '-p', 'x:=1', '--', 'plant_sim'])
    with pytest.raises(ConfigError, match='--ros-args before any node'):
        parse_nodes(['--ros-args', '-p', 'x:=1'])


@pytest.mark.ros
def test_greenhouse_graph_refuses_an_unknown_node_by_name():
    import subprocess
    import sys
    result = subprocess.run([sys.executable, '-m', 'greenhouse_ros.nodes.greenhouse_graph',
                             'plant_sim', 'planner'], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert "node='planner': expected one of metrics_recorder, plant_sim" in result.stderr
