"""package.xml declares what requirements.txt installs, by rosdep key, so rosdep on a full
ROS 2 install resolves the same dependencies as tools/install.sh here."""

from pathlib import Path
import re
import xml.etree.ElementTree as ElementTree

ROOT = Path(__file__).resolve().parents[1]
ROSDEP_KEYS = {   # pip name -> rosdep key (rosdistro rosdep/python.yaml, base.yaml)
    'torch': 'python3-torch',
    'numpy': 'python3-numpy',
    'scipy': 'python3-scipy',
    'casadi': 'casadi-pip',
    'matplotlib': 'python3-matplotlib',
    'tqdm': 'python3-tqdm',
    'pyyaml': 'python3-yaml',
    'mcap': 'mcap-ros2-support',   # no key of its own; mcap-ros2-support depends on it
    'mcap-ros2-support': 'mcap-ros2-support',
    'ros-jazzy-rclpy': 'rclpy',
    'ros-jazzy-std-msgs': 'std_msgs',
    'ros-jazzy-rosgraph-msgs': 'rosgraph_msgs',
    'ros-jazzy-diagnostic-msgs': 'diagnostic_msgs',
}


def requirements(name):
    names = []
    for line in (ROOT / name).read_text().splitlines():
        line = line.split('#')[0].strip()
        if line:
            names.append(re.split(r'[\[=<>~! ]', line, maxsplit=1)[0].lower())
    return names


def declared(tag):
    tree = ElementTree.parse(ROOT / 'package.xml')
    return [element.text for element in tree.getroot().iter(tag)]


def test_every_runtime_requirement_is_an_exec_depend_and_nothing_else_is():
    pip = requirements('requirements.txt')
    unknown = [name for name in pip if name not in ROSDEP_KEYS]
    assert not unknown, f'requirements.txt: no rosdep key known for {unknown} (ROSDEP_KEYS)'
    expected = {ROSDEP_KEYS[name] for name in pip}
    exec_depends = declared('exec_depend')
    assert len(exec_depends) == len(set(exec_depends)), exec_depends
    assert set(exec_depends) == expected, (
        f'package.xml lacks {sorted(expected - set(exec_depends))}, '
        f'declares beyond requirements.txt {sorted(set(exec_depends) - expected)}')


def test_package_xml_is_format_3_with_the_ament_python_build_type():
    root = ElementTree.parse(ROOT / 'package.xml').getroot()
    assert root.get('format') == '3' and root.findtext('name') == 'greenhouse_ros'
    assert root.find('export').findtext('build_type') == 'ament_python'
    assert 'python3-pytest' in declared('test_depend')
