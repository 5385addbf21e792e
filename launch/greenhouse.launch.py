"""The graph of `greenhouse-ros run`, for full ROS 2 installs: `ros2 launch greenhouse_ros
greenhouse.launch.py [controller:=mpc|rule] [days:=40] [weather:=synthetic|PATH] ...`.

Each node reads config/<node>.yaml, then the launch arguments override single parameters.
The four nodes share a run identity (`run_id`, drawn anew at each launch unless given), so two
launches on one ROS domain do not steer each other.
"""

import os
import secrets

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node


def generate_launch_description():
    config = os.path.join(get_package_share_directory('greenhouse_ros'), 'config')
    arguments = {
        'model': ('van_henten', "prediction model: 'van_henten' (MPC) or 'rule'"),
        'days': ('40.0', 'season length [days]'),
        'weather': ('synthetic', "'synthetic' or a weather file path"),
        'start': ('', 'first day YYYY-MM-DD'),
        'horizon': ('24', 'horizon [steps of 900 s]'),
        'real_time_factor': ('0.0', '0 = lock-step'),
        'bag_path': ('', 'MCAP file (default bags/run-<time>/run.mcap)'),
        # A letter first, so that no parameter parser reads the identity as a number.
        'run_id': ('r' + secrets.token_hex(8), 'run identity every node sends and requires'),
    }
    actions = [DeclareLaunchArgument(name, default_value=default, description=text)
               for name, (default, text) in arguments.items()]
    arg = LaunchConfiguration
    sim_time = {'use_sim_time': True, 'run_id': arg('run_id')}

    def node(name, overrides):
        return Node(package='greenhouse_ros', executable=name, name=name, output='screen',
                    parameters=[os.path.join(config, f'{name}.yaml'), overrides])

    actions += [
        node('metrics_recorder', {**sim_time, 'bag_path': arg('bag_path'),
                                  'start': arg('start'),
                                  'controller': PythonExpression(
                                      ["'mpc' + '", arg('horizon'), "' if '", arg('model'),
                                       "' == 'van_henten' else 'rule'"])}),
        node('plant_sim', sim_time),
        node('nmpc_controller', {**sim_time, 'model': arg('model'),
                                 'horizon': arg('horizon')}),
        node('weather_replayer', {'run_id': arg('run_id'), 'days': arg('days'),
                                  'weather': arg('weather'),
                                  'start': arg('start'), 'horizon': arg('horizon'),
                                  'real_time_factor': arg('real_time_factor')}),
    ]
    return LaunchDescription(actions)
