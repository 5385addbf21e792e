"""`greenhouse-ros simulate` as a user runs it: files left behind, table, errors, exit codes."""

import json
import os
from pathlib import Path
import shutil
import subprocess
import sys

import numpy as np
import pytest

from greenhouse_ros.closed_loop import CSV_COLUMNS, Trajectory

EXE = shutil.which('greenhouse-ros', path=str(Path(sys.executable).parent))


def run(*args, cwd=None):
    return subprocess.run([EXE, *args], capture_output=True, text=True, cwd=cwd, timeout=300)


def test_console_script_is_installed():
    assert EXE is not None, 'pip install should put greenhouse-ros next to the interpreter'
    assert run('--version').stdout.startswith('greenhouse-ros ')


def test_simulate_leaves_the_spec_files_and_prints_the_table(tmp_path):
    out = tmp_path / 'run'
    result = run('simulate', '--controller', 'mpc', '--days', '0.5', '--horizon', '8',
                 '--out', str(out))
    assert result.returncode == 0, result.stderr
    assert {p.name for p in out.iterdir()} == {
        'trajectory.csv', 'scores.json', 'states.png', 'controls.png', 'weather.png'}
    scores = json.loads((out / 'scores.json').read_text())
    assert scores['steps'] == 48 and scores['controller'] == 'mpc8'
    assert scores['scenario'] == 'synthetic(seed=0) 2014-02-09 +0.5 d'
    header = (out / 'trajectory.csv').read_text().splitlines()[0]
    assert tuple(header.split(',')) == CSV_COLUMNS
    assert '| mpc8 |' in result.stdout and 'EPI [Hfl m-2]' in result.stdout
    trajectory = Trajectory.read_csv(out / 'trajectory.csv')
    assert len(trajectory) == 49 and np.isfinite(trajectory.y).all()
    assert (out / 'states.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_simulate_on_a_weather_file_with_a_start_date(tmp_path, shared_weather):
    out = tmp_path / 'rule'
    path = shared_weather / 'WurGlas2014' / 'outdoorWeatherWurGlas2014.csv'
    result = run('simulate', '--controller', 'rule', '--days', '1', '--weather', str(path),
                 '--start', '2014-02-09', '--out', str(out), '--no-figures')
    assert result.returncode == 0, result.stderr
    scores = json.loads((out / 'scores.json').read_text())
    assert scores['scenario'] == 'outdoorWeatherWurGlas2014.csv 2014-02-09 +1 d'
    assert not (out / 'states.png').exists()


def test_errors_name_the_problem_and_exit_2(tmp_path):
    missing = run('simulate', '--weather', str(tmp_path / 'none.csv'), '--out', str(tmp_path))
    assert missing.returncode == 2 and 'weather file not found' in missing.stderr
    bad = tmp_path / 'bad.csv'
    bad.write_text('0,0,7.5,74.1,10,437\n300,0,7.5,74.1\n')
    corrupt = run('simulate', '--weather', str(bad), '--out', str(tmp_path))
    assert corrupt.returncode == 2 and 'bad.csv:2: 4 columns, expected 6' in corrupt.stderr
    horizon = run('simulate', '--horizon', '0', '--out', str(tmp_path))
    assert horizon.returncode == 2 and 'horizon=0' in horizon.stderr
    date = run('simulate', '--start', '2014-13-01')
    assert date.returncode == 2 and "start='2014-13-01'" in date.stderr


@pytest.mark.slow   # three C builds of a few seconds each
def test_simulate_with_generated_code_builds_and_steers_as_the_vm(tmp_path):
    cache = tmp_path / 'cache'
    scores = {}
    for flag in ([], ['--generated-code']):
        out = tmp_path / ('c' if flag else 'vm')
        result = subprocess.run(
            [EXE, 'simulate', '--controller', 'mpc', '--days', '0.25', '--horizon', '4',
             '--out', str(out), '--no-figures', *flag], capture_output=True, text=True,
            timeout=300, env={**os.environ, 'GREENHOUSE_ROS_CACHE': str(cache)})
        assert result.returncode == 0, result.stderr
        scores[bool(flag)] = json.loads((out / 'scores.json').read_text())
    assert sorted(p.name.split('-')[0] for p in (cache / 'codegen').glob('*.so')) == [
        'nlp_grad_f', 'nlp_hess_l', 'nlp_jac_g']
    for key in ('epi_hfl_m2', 'dry_matter_g_m2', 'heating_kwh_m2', 'temp_violation_pct'):
        assert scores[True][key] == pytest.approx(scores[False][key], rel=1e-9, abs=1e-12), key
