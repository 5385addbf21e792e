"""The graph of `greenhouse-ros run`, for full ROS 2 installs: `ros2 launch greenhouse_ros
greenhouse.launch.py [model:=van_henten|gru|lstm|rule] [days:=40] [weather:=synthetic|PATH]
[single_process:=true] ...`.

Each node reads config/<node>.yaml, then the launch arguments override single parameters.
The four nodes share a run identity (`run_id`, drawn anew at each launch unless given), so two
launches on one ROS domain do not steer each other. `single_process:=true` starts the four in
one process on one executor (`greenhouse_graph`, as `run --single-process`), each with the same
parameters as on its own.
"""

import os
import secrets

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

PACKAGE = 'greenhouse_ros'
NODES = ('metrics_recorder', 'plant_sim', 'nmpc_controller', 'weather_replayer')
"""In greenhouse_graph's order of construction: the recorder first, so that it matches every
writer before the replayer says step 0."""
TEXT = ('run_id', 'bag_path', 'start', 'controller', 'model', 'weather')
"""The string parameters among the overrides: typed as strings, not read as YAML (an empty
`start` is no value to YAML, `2014-02-09` a date, and a run identity of digits a number)."""


def generate_launch_description():
    config = os.path.join(get_package_share_directory(PACKAGE), 'config')
    arguments = {
        'model': ('van_henten', "prediction model: 'van_henten' (MPC), 'gru', 'lstm' or 'rule'"),
        'days': ('40.0', 'season length [days]'),
        'weather': ('synthetic', "'synthetic' or a weather file path"),
        'start': ('', 'first day YYYY-MM-DD'),
        'horizon': ('24', 'horizon [steps of 900 s]'),
        'real_time_factor': ('0.0', '0 = lock-step'),
        'bag_path': ('', 'MCAP file (default bags/run-<time>/run.mcap)'),
        # A letter first, so that no parameter parser reads the identity as a number.
        'run_id': ('r' + secrets.token_hex(8), 'run identity every node sends and requires'),
        'single_process': ('false', 'true: the four nodes in one process (greenhouse_graph)'),
    }
    actions = [DeclareLaunchArgument(name, default_value=default, description=text)
               for name, (default, text) in arguments.items()]
    arg = LaunchConfiguration
    model = arg('model')
    sim_time = {'use_sim_time': True, 'run_id': arg('run_id')}
    overrides = {
        # The bag's controller name, as the CLI's (wiring.controller_name): mpc24, gru24, rule.
        'metrics_recorder': {**sim_time, 'bag_path': arg('bag_path'), 'start': arg('start'),
                             'controller': PythonExpression([
                                 "('mpc' if '", model, "' == 'van_henten' else '", model,
                                 "') + ('' if '", model, "' == 'rule' else '",
                                 arg('horizon'), "')"])},
        'plant_sim': sim_time,
        'nmpc_controller': {**sim_time, 'model': model, 'horizon': arg('horizon')},
        'weather_replayer': {'run_id': arg('run_id'), 'days': arg('days'),
                             'weather': arg('weather'), 'start': arg('start'),
                             'horizon': arg('horizon'),
                             'real_time_factor': arg('real_time_factor')},
    }

    def params_file(name):
        return os.path.join(config, f'{name}.yaml')

    separate = UnlessCondition(arg('single_process'))
    actions += [Node(package=PACKAGE, executable=name, name=name, output='screen',
                     parameters=[params_file(name), {
                         key: ParameterValue(value, value_type=str) if key in TEXT else value
                         for key, value in overrides[name].items()}], condition=separate)
                for name in NODES]
    # One process: each node's section of greenhouse_graph's command line carries what its own
    # process would get (no `name`: a remapping of __node would rename all four). rcl reads a
    # `-p` value as YAML: the strings go quoted.
    sections = []
    for name in NODES:
        sections += [name, '--ros-args', '--params-file', params_file(name)]
        for key, value in overrides[name].items():
            parts = (["'", value, "'"] if key in TEXT else
                     [str(value).lower()] if isinstance(value, bool) else [value])
            sections += ['-p', [f'{key}:=', *parts]]
        sections.append('--')
    actions.append(Node(package=PACKAGE, executable='greenhouse_graph', output='screen',
                        arguments=sections, condition=IfCondition(arg('single_process'))))
    return LaunchDescription(actions)
