"""The benchmark scripts in bench/: their arithmetic, and that each runs as documented."""

import importlib.util
from pathlib import Path
import subprocess
import sys

import pytest

BENCH = Path(__file__).resolve().parents[1] / 'bench'


def _bench_module(name):
    spec = importlib.util.spec_from_file_location(name, BENCH / f'{name}.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_profile_components_add_up_to_the_step_without_counting_nested_time_twice():
    profile = _bench_module('bench_mpc_profile')
    # sqpmethod: the line search holds its nlp_fg evaluation
    rti = profile.components({'step': 0.100, 'solver call': 0.080, 'set-up': 0.005,
                              'nlp_jac_fg': 0.030, 'QP': 0.020, 'linesearch': 0.004,
                              'nlp_fg': 0.0039})
    assert rti['solver, own work'] == pytest.approx(0.026)
    assert rti['nlp_fg (in linesearch)'] == 0.0039 and 'nlp_fg' not in rti
    assert rti['Python around'] == pytest.approx(0.015)
    exclusive = sum(v for k, v in rti.items() if k != 'step' and '(in ' not in k)
    assert exclusive == pytest.approx(rti['step'])
    # IPOPT: no line-search entry, so nlp_fg-like functions stand on their own
    ipopt = profile.components({'step': 0.020, 'solver call': 0.018, 'nlp_f': 0.001,
                                'nlp_hess_l': 0.004})
    assert ipopt['solver, own work'] == pytest.approx(0.013)


def test_profile_bench_runs_and_prints_one_table_per_controller():
    result = subprocess.run(
        [sys.executable, str(BENCH / 'bench_mpc_profile.py'), '--controllers', 'mpc6',
         '--scenario', 'synthetic', '--days', '0.05'],
        capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert '### mpc6: 4 steps after the first' in result.stdout and 'fallbacks 0' in result.stdout
    assert '| **step** |' in result.stdout and '| nlp_hess_l |' in result.stdout


@pytest.mark.ros
def test_soak_bench_samples_every_node_and_compares_the_loops():
    result = subprocess.run([sys.executable, str(BENCH / 'bench_soak.py'), '--days', '3',
                             '--controller', 'rule'], capture_output=True, text=True,
                            timeout=600)
    assert result.returncode == 0, result.stderr
    rows = [line for line in result.stdout.splitlines() if line.startswith('| ')][1:]
    assert [row.split(' | ')[0].strip('| ') for row in rows] == [
        'weather_replayer', 'plant_sim', 'nmpc_controller', 'metrics_recorder']
    assert 'not sampled' not in result.stdout
    assert 'trajectories agree' in result.stdout and 'ratio graph / in-process' in result.stdout


@pytest.mark.weather_data
def test_sweep_cost_bench_prices_the_plan_and_every_cell_of_the_grid(shared_weather):
    result = subprocess.run(
        [sys.executable, str(BENCH / 'bench_sweep_cost.py'), '--windows', '32', '--mpc-days',
         '0.05', '--cores', '2', '64'], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert '| mpc | 180 | 691,200 |' in result.stdout
    cells = [line for line in lines if line.startswith(('| GRU |', '| LSTM |'))]
    assert len(cells) == 24 and '240 cells:' in result.stdout
    walls = [line for line in lines if line.startswith(('| 2 |', '| 64 |'))]
    two, many = ([float(v) for v in line.strip('| ').split(' | ')] for line in walls)
    assert two[2] > many[2] > 0   # more cores, less wall time
