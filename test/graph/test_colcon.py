"""The package as ROS users build it: colcon into a workspace, then the four nodes (or the
process that holds them all, greenhouse_graph) started from its install tree the way `ros2 run
greenhouse_ros <executable>` resolves them."""

import json
import os
from pathlib import Path
import shutil
import subprocess
import sys

from graph_helpers import executable
import pytest

ROOT = Path(__file__).resolve().parents[2]
NODES = ('weather_replayer', 'plant_sim', 'nmpc_controller', 'metrics_recorder')
EXECUTABLES = (*NODES, 'greenhouse_graph')
pytestmark = pytest.mark.ros


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    """`colcon build` of this checkout into a temporary workspace (src/ links to it)."""
    ws = tmp_path_factory.mktemp('ws')
    (ws / 'src').mkdir()
    (ws / 'src' / 'greenhouse_ros').symlink_to(ROOT)
    colcon = shutil.which('colcon', path=str(Path(sys.executable).parent))
    assert colcon, 'colcon is a test dependency (requirements-test.txt)'
    env = dict(os.environ, PATH=f'{Path(sys.executable).parent}{os.pathsep}{os.environ["PATH"]}')
    result = subprocess.run([colcon, 'build', '--base-paths', 'src'], cwd=ws, env=env,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'Finished <<< greenhouse_ros' in result.stdout
    return ws


def test_the_install_tree_has_what_ros2_run_and_launch_need(workspace):
    prefix = workspace / 'install' / 'greenhouse_ros'
    for name in EXECUTABLES:
        assert os.access(prefix / 'lib' / 'greenhouse_ros' / name, os.X_OK), name
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' /
            'greenhouse_ros').is_file()
    share = prefix / 'share' / 'greenhouse_ros'
    assert (share / 'package.xml').is_file()
    assert (share / 'launch' / 'greenhouse.launch.py').is_file()
    assert {p.name for p in (share / 'config').glob('*.yaml')} >= {f'{n}.yaml' for n in NODES}
    assert (share / 'config' / 'foxglove' / 'greenhouse_run.json').is_file()
    site = next((prefix / 'lib').glob('python3*/site-packages/greenhouse_ros'))
    assert (site / 'models' / 'gru_rollout.pt').is_file()   # package data travels too


def test_a_day_from_the_install_tree_scores_like_the_module_run(workspace, ros_env, tmp_path):
    prefix = workspace / 'install' / 'greenhouse_ros'
    site = next((prefix / 'lib').glob('python3*/site-packages'))
    env = dict(ros_env, AMENT_PREFIX_PATH=str(prefix),
               PYTHONPATH=os.pathsep.join([str(site), ros_env.get('PYTHONPATH', '')]))
    scores = {}
    for how, layout in (('ament', []), ('module', []), ('ament', ['--single-process'])):
        out = tmp_path / f'{how}{"".join(layout)}'
        result = subprocess.run([executable('greenhouse-ros'), 'run', '--controller', 'mpc',
                                 '--days', '0.5', '--horizon', '6', '--out', str(out),
                                 '--executables', how, '--no-figures', '--timeout-s', '300',
                                 *layout],
                                env=env, capture_output=True, text=True, timeout=400)
        assert result.returncode == 0, result.stderr + '\n'.join(
            p.read_text() for p in (out / 'logs').glob('*.log'))
        scores[out.name] = json.loads((out / 'scores.json').read_text())
    for key in ('epi_hfl_m2', 'dry_matter_g_m2', 'heating_kwh_m2', 'temp_violation_pct'):
        for run in ('ament', 'ament--single-process'):
            assert scores[run][key] == pytest.approx(scores['module'][key], abs=1e-9), (run, key)
    assert scores['ament']['steps'] == scores['ament--single-process']['steps'] == 48


def test_run_starts_the_install_trees_executables(workspace, monkeypatch, tmp_path):
    from greenhouse_ros.cli.main import build_parser
    from greenhouse_ros.cli.run import node_commands
    prefix = workspace / 'install' / 'greenhouse_ros'
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(prefix))
    args = build_parser().parse_args(['run', '--days', '1', '--executables', 'ament'])
    commands = node_commands(args, tmp_path / 'run.mcap', 'synthetic', 'mpc24', '2014-02-09')
    for node in NODES:
        assert commands[node][0] == str(prefix / 'lib' / 'greenhouse_ros' / node), node
        assert commands[node][1] == '--ros-args'
    args = build_parser().parse_args(['run', '--days', '1', '--executables', 'ament',
                                      '--single-process'])
    commands = node_commands(args, tmp_path / 'run.mcap', 'synthetic', 'mpc24', '2014-02-09')
    assert list(commands) == ['greenhouse_graph']
    assert commands['greenhouse_graph'][:2] == [
        str(prefix / 'lib' / 'greenhouse_ros' / 'greenhouse_graph'), 'metrics_recorder']


def test_ament_executables_name_the_missing_index(ros_env, tmp_path):
    env = {k: v for k, v in ros_env.items() if k != 'AMENT_PREFIX_PATH'}
    result = subprocess.run([executable('greenhouse-ros'), 'run', '--days', '0.1',
                             '--executables', 'ament', '--out', str(tmp_path / 'x')],
                            env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode != 0 and 'AMENT_PREFIX_PATH' in result.stderr
