"""ament_python package, also installable with plain pip (console scripts land in bin/)."""

from glob import glob
import re

from setuptools import find_packages, setup

PACKAGE = 'greenhouse_ros'
VERSION = re.search(r"__version__ = '([^']+)'", open(f'{PACKAGE}/__init__.py').read()).group(1)

setup(
    name=PACKAGE,
    version=VERSION,
    packages=find_packages(exclude=['test', 'test.*', 'bench']),
    package_data={PACKAGE: ['py.typed', 'models/*.pt', 'models/*.json', 'models/*.md']},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', glob('config/*.yaml')),
        (f'share/{PACKAGE}/config/scenarios', glob('config/scenarios/*.yaml')),
        (f'share/{PACKAGE}/config/datasets', glob('config/datasets/*.yaml')),
        (f'share/{PACKAGE}/config/foxglove', glob('config/foxglove/*.json')),
        (f'share/{PACKAGE}/launch', glob('launch/*.py')),
    ],
    python_requires='>=3.10',
    # Pinned versions live in requirements.txt (installed by tools/install.sh); these are the
    # names only, so colcon on a full ROS 2 install resolves them from the system.
    install_requires=['numpy', 'casadi', 'matplotlib', 'tqdm', 'PyYAML'],
    zip_safe=True,
    maintainer='greenhouse_ros maintainers',
    maintainer_email='maintainers@greenhouse-ros.invalid',
    description='Lettuce greenhouse under economic and neural MPC, as ROS 2 nodes',
    license='Apache-2.0',
    extras_require={'test': ['pytest'], 'ray': ['ray']},
    entry_points={
        'console_scripts': [
            'greenhouse-ros = greenhouse_ros.cli.main:main',
            'weather_replayer = greenhouse_ros.nodes.weather_replayer:main',
            'plant_sim = greenhouse_ros.nodes.plant_sim:main',
            'nmpc_controller = greenhouse_ros.nodes.nmpc_controller:main',
            'metrics_recorder = greenhouse_ros.nodes.metrics_recorder:main',
            'greenhouse_graph = greenhouse_ros.nodes.greenhouse_graph:main',
        ],
    },
)
