"""The benchmark scripts in bench/: their arithmetic, and that each runs as documented."""

import importlib.util
from pathlib import Path
import re
import subprocess
import sys
import time

import pytest

from greenhouse_ros.learning.default_models import DEFAULTS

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


def test_solve_bench_counts_fallbacks_and_prints_each_variant_beside_the_default(
        monkeypatch, capsys):
    from greenhouse_ros.control import MPCConfig
    solve = _bench_module('bench_mpc_solve')
    failing = solve.measure(MPCConfig(horizon=6, max_iter=0), 0.05)
    assert failing.fallbacks == 5   # every one of the 5 controlled steps
    monkeypatch.setattr(solve, 'VARIANTS', {
        'ipopt': MPCConfig(horizon=6), 'fatrop': MPCConfig(horizon=6, solver='fatrop')})
    monkeypatch.setattr(sys, 'argv', ['bench_mpc_solve.py', '--days', '0.05', '--variants',
                                      '--variant-days', '0.05'])
    solve.main()
    out = capsys.readouterr().out
    assert 'MPC24 on 0.05 synthetic days: median' in out and '0 fallbacks' in out
    rows = {line.split(' | ')[0].strip('| '): line.split(' | ')
            for line in out.splitlines() if line.startswith('| ') and '---' not in line}
    assert set(rows) == {'variant (0.05 days)', 'ipopt', 'fatrop'}
    assert rows['ipopt'][3] == '1.00' and float(rows['ipopt'][4]) >= 1


@pytest.mark.ros
def test_latency_bench_times_round_trips_between_two_processes():
    result = subprocess.run([sys.executable, str(BENCH / 'bench_message_latency.py'),
                             '--round-trips', '50'], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    assert 'Traceback' not in result.stderr, result.stderr
    median = float(result.stdout.split('median ')[1].split(' ms')[0])
    assert result.stdout.startswith('50 round trips') and 0 < median < 1000


@pytest.mark.ros
def test_soak_bench_samples_every_process_of_both_layouts_and_compares_the_loops():
    result = subprocess.run([sys.executable, str(BENCH / 'bench_soak.py'), '--days', '3',
                             '--controller', 'rule', '--rounds', '2'], capture_output=True,
                            text=True, timeout=900)
    assert result.returncode == 0, result.stderr
    cells = [[c.strip() for c in line.strip('|').split('|')]
             for line in result.stdout.splitlines() if line.startswith('| ')]
    processes = [c[:2] for c in cells if c[0] in LAYOUT_NAMES and len(c) == 7]
    assert processes == [['processes', 'weather_replayer'], ['processes', 'plant_sim'],
                         ['processes', 'nmpc_controller'], ['processes', 'metrics_recorder'],
                         ['single-process', 'greenhouse_graph']]
    assert 'not sampled' not in result.stdout
    loops = {c[0]: c for c in cells if c[0].startswith(('in-process', 'graph'))}
    assert list(loops) == ['in-process (simulate)', 'graph, processes', 'graph, single-process']
    assert loops['in-process (simulate)'][3] == '1.00'
    assert len(loops['in-process (simulate)'][4].split(', ')) == 2   # each round's time
    for layout in ('graph, processes', 'graph, single-process'):   # each its own ratio
        # (wall times print to the second, so a 3-day ratio cannot be checked from them)
        assert float(loops[layout][1]) > 0 and float(loops[layout][3]) > 0, loops[layout]
        rounds = [float(r) for r in loops[layout][4].split(', ')]
        assert len(rounds) == 2 and abs(sum(rounds) / 2 - float(loops[layout][3])) <= 0.011
        assert loops[layout][6].startswith('agrees'), loops[layout]
    # Where the last round's wall time went, from the replayer's log stamps: 3 days, 288 steps.
    split = {c[0]: [float(v) for v in c[1:]] for c in cells if c[0] in LAYOUT_NAMES and
             len(c) == 5}
    assert list(split) == LAYOUT_NAMES
    for start_up, stepping, per_step, after in split.values():
        assert start_up > 0 and stepping > 0 and after > 0
        assert abs(per_step - 1e3 * stepping / 288) <= 0.005 + 0.005 * 1e3 / 288   # rounding


LAYOUT_NAMES = ['processes', 'single-process']


def test_the_soak_bench_counts_a_node_that_exited_as_ended_not_as_an_error():
    # A node that has exited but is not yet reaped by `run` is a zombie whose status has no
    # VmRSS line; sampling it once crashed the bench (one of three full test runs).
    import os
    soak = _bench_module('bench_soak')
    rss_mib, cpu_s = soak.sample(os.getpid())
    assert rss_mib > 1.0 and cpu_s > 0.0
    child = os.fork()
    if child == 0:
        os._exit(0)
    try:
        for _ in range(1000):   # until the child has exited (a zombie until waited for)
            if 'Z' in Path(f'/proc/{child}/stat').read_text().rsplit(')', 1)[1].split()[0]:
                break
            time.sleep(0.01)
        assert soak.sample(child) is None
    finally:
        os.waitpid(child, 0)
    assert soak.sample(child) is None   # reaped: no /proc entry at all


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


def test_habits_bench_means_inputs_and_climate_by_day_and_by_night(tmp_path):
    import numpy as np

    from greenhouse_ros.closed_loop import Trajectory
    habits_bench = _bench_module('bench_closed_loop_habits')
    n = 96 * 2   # two days; the first has radiation only in its rows 40-60
    d = np.zeros((n + 1, 4))
    d[40:60, 0] = 300.0
    u = np.column_stack([np.full(n + 1, 0.5), np.arange(n + 1.0), np.full(n + 1, 20.0)])
    u[-1] = np.nan
    y = np.column_stack([np.ones(n + 1), np.full(n + 1, 800.0), np.arange(n + 1.0) / 10,
                         np.full(n + 1, 80.0)])
    trajectory = Trajectory(d=d, u=u, x=np.zeros((n + 1, 4)), y=y,
                            solve_time_s=np.zeros(n + 1), iterations=np.zeros(n + 1, dtype=int),
                            status=[''] * (n + 1), ok=np.ones(n + 1, dtype=bool),
                            clamped=[''] * (n + 1))
    means = habits_bench.habits(trajectory, days=1.0)   # rows 0..95
    night = [k for k in range(96) if not 40 <= k < 60]
    assert means['day'] == pytest.approx([49.5, 20.0, 0.5, 4.95, 800.0, 80.0])
    assert means['night'] == pytest.approx([np.mean(night), 20.0, 0.5, np.mean(night) / 10,
                                            800.0, 80.0])
    folder = tmp_path / 'synthetic-40' / 'gru24'
    folder.mkdir(parents=True)
    trajectory.write_csv(folder / 'trajectory.csv')
    result = subprocess.run([sys.executable, str(BENCH / 'bench_closed_loop_habits.py'),
                             '--results', str(tmp_path), '--scenario', 'synthetic-40',
                             '--days', '1'], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert '| gru24 | day | 49.50 | 20.0 | 0.500 | 4.95 | 800 | 80.0 |' in result.stdout
    assert '| mpc24 |' not in result.stdout   # a row without a run is left out
    missing = subprocess.run([sys.executable, str(BENCH / 'bench_closed_loop_habits.py'),
                              '--results', str(tmp_path), '--scenario', 'paper-week'],
                             capture_output=True, text=True, timeout=120)
    assert missing.returncode == 1 and 'bench table --scenario paper-week' in missing.stderr


def test_habits_bench_counts_the_humid_steps_by_night_and_their_temperature(tmp_path):
    import numpy as np

    from greenhouse_ros.closed_loop import Trajectory
    habits_bench = _bench_module('bench_closed_loop_habits')
    n = 96   # one day; radiation in rows 40-60, so y rows 41-60 follow daylight
    d = np.zeros((n + 1, 4))
    d[40:60, 0] = 300.0
    y = np.column_stack([np.ones(n + 1), np.full(n + 1, 800.0), np.full(n + 1, 14.0),
                         np.full(n + 1, 80.0)])
    y[[5, 6, 50], 3] = 86.0    # two humid night steps and one by day
    y[[5, 6, 50], 2] = [14.5, 14.9, 18.0]
    y[7, 3] = 85.0             # at the maximum is not above it
    trajectory = Trajectory(d=d, u=np.zeros((n + 1, 3)), x=np.zeros((n + 1, 4)), y=y,
                            solve_time_s=np.zeros(n + 1), iterations=np.zeros(n + 1, dtype=int),
                            status=[''] * (n + 1), ok=np.ones(n + 1, dtype=bool),
                            clamped=[''] * (n + 1))
    above, night, mean, low = habits_bench.humid_steps(trajectory, days=1.0)
    assert (above, night) == (3, 2)
    assert mean == pytest.approx(14.7) and low == pytest.approx(14.5)
    folder = tmp_path / 'bleiswijk-autumn' / 'gru24'
    folder.mkdir(parents=True)
    trajectory.write_csv(folder / 'trajectory.csv')
    result = subprocess.run([sys.executable, str(BENCH / 'bench_closed_loop_habits.py'),
                             '--results', str(tmp_path), '--scenario', 'bleiswijk-autumn',
                             '--days', '1', '--humid'], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    assert '| gru24 | 3 | 2 | 14.70 | 14.50 |' in result.stdout


def test_habits_bench_splits_the_epi_gap_by_where_it_is_earned_or_paid(tmp_path):
    """--gap: a controller's EPI less MPC24's, as the crop's worth and each period's heat and
    CO2 bills (night; day below and above 100 W m-2), summing to the scores' EPI difference."""
    import numpy as np

    from greenhouse_ros.closed_loop import Trajectory
    from greenhouse_ros.scores import metrics, score
    habits_bench = _bench_module('bench_closed_loop_habits')
    n = 96   # one day: rows 30-39 dim (50 W m-2), 40-59 bright (300 W m-2), the rest night
    d = np.zeros((n + 1, 4))
    d[30:40, 0], d[40:60, 0] = 50.0, 300.0

    def run(co2, heat, final_dw):
        u = np.column_stack([np.full(n + 1, co2), np.ones(n + 1), np.full(n + 1, heat)])
        u[-1] = np.nan
        y = np.column_stack([np.linspace(50.0, final_dw, n + 1), np.full(n + 1, 800.0),
                             np.full(n + 1, 15.0), np.full(n + 1, 80.0)])
        return Trajectory(d=d, u=u, x=np.zeros((n + 1, 4)), y=y,
                          solve_time_s=np.zeros(n + 1), iterations=np.zeros(n + 1, dtype=int),
                          status=[''] * (n + 1), ok=np.ones(n + 1, dtype=bool),
                          clamped=[''] * (n + 1))
    mpc, gru = run(0.5, 20.0, 60.0), run(0.6, 30.0, 59.0)
    parts = habits_bench.epi_parts(gru)
    h = 900.0
    assert parts[0] == pytest.approx(metrics.C_PRI2 * 59.0e-3)
    assert parts[1] == pytest.approx(-h * metrics.C_HEAT * 30.0 * 66)     # 66 night steps
    assert parts[2] == pytest.approx(-h * metrics.C_HEAT * 30.0 * 10)     # 10 dim ones
    assert parts[6] == pytest.approx(-h * metrics.C_CO2 * 1e-6 * 0.6 * 20)   # 20 bright ones
    assert parts.sum() == pytest.approx(score(gru).epi_hfl_m2 - metrics.C_PRI1)
    for row, trajectory in (('mpc24', mpc), ('gru24', gru)):
        folder = tmp_path / 'paper-week' / row
        folder.mkdir(parents=True)
        trajectory.write_csv(folder / 'trajectory.csv')
    result = subprocess.run([sys.executable, str(BENCH / 'bench_closed_loop_habits.py'),
                             '--results', str(tmp_path), '--scenario', 'paper-week', '--gap'],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    rows = [line for line in result.stdout.splitlines() if line.startswith('| gru24 | ')
            and line.count('|') == 10]
    assert len(rows) == 1, result.stdout
    total, *gaps = (float(v) for v in rows[0].strip('| ').split(' | ')[1:])
    assert total == pytest.approx(score(gru).epi_hfl_m2 - score(mpc).epi_hfl_m2, abs=1e-4)
    assert total == pytest.approx(sum(gaps), abs=5e-4)
    assert gaps[0] == pytest.approx(-metrics.C_PRI2 * 1e-3, abs=1e-4)   # 1 g m-2 less crop
    gap_rows = [line for line in result.stdout.splitlines() if line.count('|') == 10]
    assert not [line for line in gap_rows if line.startswith('| mpc24 | ')]   # the reference


def test_settings_bench_reads_margins_along_the_horizon():
    from dataclasses import replace

    from greenhouse_ros.control import BoundTightening
    settings = _bench_module('bench_neural_settings')
    config = settings.config_from('tighten_temp=0.1:0.5,tighten_rh=0.4:1,tighten_profile=linear')
    assert config.tightening == replace(settings.NEURAL_MPC.tightening, temp_c=(0.1, 0.5),
                                        rh_pct=(0.4, 1.0), profile='linear')
    assert config.bounds == settings.NEURAL_MPC.bounds   # the scored bounds are untouched
    none = settings.config_from('tighten_temp=0:0,tighten_rh=0:0,tighten_temp_high=0:0,'
                                'tighten_co2=0:0,move_weight=10')
    assert none.tightening == BoundTightening(temp_high_at_night=False)
    assert none.move_weight == 10.0
    assert not settings.NEURAL_MPC.tightening.temp_high_at_night   # the Tmax margin by day
    assert settings.config_from('tighten_temp_high_night=1').tightening.temp_high_at_night
    upper = settings.config_from('day_high=19.5,night_high=14.5,co2_max=980')
    assert upper.bounds.day_temp_c == (15.0, 19.5) and upper.bounds.night_temp_c == (10.0, 14.5)
    assert upper.bounds.co2_max_ppm == 980.0 and upper.tightening == settings.NEURAL_MPC.tightening
    high = settings.config_from('tighten_temp_high=0.2:0.3,tighten_co2=15:15')
    assert (high.tightening.temp_high_c, high.tightening.co2_ppm) == ((0.2, 0.3), (15.0, 15.0))
    assert settings.config_from('-') == settings.NEURAL_MPC
    with pytest.raises(SystemExit, match=r"unknown \['tighten'\]"):
        settings.config_from('tighten=1')


@pytest.mark.slow
def test_errors_by_policy_bench_splits_the_held_out_pairs_by_episode_policy(tmp_path):
    from greenhouse_ros.learning.dataset import (generate_dataset, generate_step_responses,
                                                 plan_scenarios, StepResponseConfig)
    folder = tmp_path / 'mixed'
    generate_dataset(plan_scenarios(['synthetic'], days=1.0, excitation=1)[:4], folder)
    generate_step_responses(folder, StepResponseConfig(count=200))
    # Four equal episodes (mpc, excitation, mpc, excitation): fold 1 lies in the first, fold 3
    # in the second, so each fold's pairs have one policy.
    for fold, policy in (('1', 'mpc'), ('3', 'excitation')):
        result = subprocess.run([sys.executable, str(BENCH / 'bench_errors_by_policy.py'),
                                 '--data', str(folder), '--horizon', '4', '--fold', fold],
                                capture_output=True, text=True, timeout=300)
        assert result.returncode == 0, result.stderr
        body = [line for line in result.stdout.splitlines() if line.startswith('| mixed |')]
        assert [line.split(' | ')[2] for line in body] == [policy], result.stdout
        values = [float(v) for v in body[0].strip('| ').split(' | ')[3:]]
        assert len(values) == 13 and values[0] > 0 and all(v >= 0 for v in values[1:])


@pytest.mark.slow
def test_jacobian_fidelity_bench_prints_every_output_of_every_model(tmp_path):
    from greenhouse_ros.learning.dataset import generate_dataset, plan_scenarios
    folder = tmp_path / 'mpc'
    generate_dataset(plan_scenarios(['synthetic'], days=2.0)[:2], folder)
    result = subprocess.run([sys.executable, str(BENCH / 'bench_jacobian_fidelity.py'),
                             '--data', str(folder), '--windows', '50'],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    derivatives, *stages = result.stdout.split("one step ahead, dry weight's change by crop")
    errors, signs = derivatives.split("where the plant's derivative has its rarer sign")

    def rows(text):
        body = [line for line in text.splitlines() if line.startswith('| ')
                and line.split(' | ')[0][2:] in DEFAULTS.values()]
        assert [line.split(' | ')[:2] for line in body] == [
            [f'| {DEFAULTS[m]}', o] for m in ('gru', 'lstm')
            for o in ('dry weight', 'CO2', 'temperature', 'RH')]
        return [line.strip('| ').split(' | ')[2:] for line in body]
    for cells in rows(errors):
        pairs = [[float(v) for v in cell.split(' \\| ')] for cell in cells]
        assert len(pairs) == 7 and all(v >= 0 for pair in pairs for v in pair)
    for o, cells in enumerate(rows(signs)):
        assert len(cells) == 7
        for cell in cells:   # 'right % (share %)', or none with the rarer sign
            if cell != '–':
                right, share = (float(v.strip('()%')) for v in cell.split())
                assert 0 <= right <= 100 and 0 < share <= 50
        if o % 4 == 2:   # CO2 dosing does not heat the air: no sign to get right
            assert cells[0] == '–'
    # The one-step table by crop stage, one per model: two days from planting hold only the
    # young crop, which loses weight by night (the held-out tenth may hold no day).
    assert [derivatives.splitlines()[-1]] + [s.splitlines()[-1] for s in stages[:-1]] == [
        f'{DEFAULTS[m]}: ' for m in ('gru', 'lstm')]
    for table in stages:
        rows = [line.strip('| ').split(' | ') for line in table.splitlines()
                if line.startswith('| day') or line.startswith('| night')]
        assert rows and {row[1] for row in rows} == {'0-60'}
        assert [row[0] for row in rows] in (['day', 'night'], ['day'], ['night'])
        for row in rows:
            windows, true_change, predicted = int(row[2]), float(row[3]), float(row[4])
            assert windows > 0 and (true_change < 0 or row[0] == 'day')
            model, persistence = (float(v) for v in row[6].split(' \\| '))
            assert model > 0 and persistence > 0 and predicted == predicted


def test_model_gates_bench_marks_the_gate_a_model_fails_and_exits_1():
    # The candidate GRU lost the young crop (README, Neural MPC): under the measured outdoor
    # CO2 its dry weight is no better than persistence; the default passes every gate.
    from greenhouse_ros.learning.default_models import default_checkpoint, MODELS
    result = subprocess.run([sys.executable, str(BENCH / 'bench_model_gates.py'),
                             '--checkpoint', str(default_checkpoint('gru')),
                             str(MODELS / 'gru_jacobian'), '--no-response'],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 1, result.stdout + result.stderr
    rows = [line.strip('| ').split(' | ') for line in result.stdout.splitlines()
            if line.startswith('| ')]
    assert rows[0] == ['gate', DEFAULTS['gru'], 'gru_jacobian']
    body = {row[0]: row[1:] for row in rows[1:]}
    assert len(body) == 8 and not any('✗' in row[0] for row in body.values())
    assert '✗' in body['measured CO2: dry weight (< 1.00)'][1]
    assert float(body['measured CO2: dry weight (< 1.00)'][1].rstrip(' ✗')) >= 1.0


def test_stage_networks_bench_times_every_composition_and_finds_them_equal():
    result = subprocess.run([sys.executable, str(BENCH / 'bench_stage_networks.py'), '--arch',
                             'gru', '--horizon', '4', '--repeat', '2'],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    rows = [line for line in result.stdout.splitlines() if line.startswith('| casadi')]
    assert len(rows) == 4, result.stdout
    assert any('(default)' in row and '| 1.00 |' in row for row in rows), rows
    for row in rows:   # every composition gives the mapped network's values and Jacobian
        values, jacobian = (float(v) for v in row.rstrip(' |').rsplit('|', 1)[1].split(','))
        assert values <= 1e-12 and jacobian <= 1e-12, row


@pytest.mark.ros
def test_codec_bench_times_both_paths_of_every_message_it_checked_equal():
    result = subprocess.run([sys.executable, str(BENCH / 'bench_message_codec.py'), '--number',
                             '200'], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    rows = [[c.strip() for c in line.strip('|').split('|')]
            for line in result.stdout.splitlines() if line.startswith('| /')]
    assert [row[:2] for row in rows] == [
        ['/greenhouse/measurement', 'read'], ['/greenhouse/measurement', 'write'],
        ['/greenhouse/weather_forecast', 'read'], ['/greenhouse/weather_forecast', 'write'],
        ['/diagnostics', 'write']]
    for row in rows:
        slow, fast, ratio = (float(v) for v in row[2:])
        assert slow > 0 and fast > 0 and abs(slow / fast - ratio) < 0.06 + 0.05 * ratio, row
    read = re.search(r'mcap_ros2 from the schema ([\d.]+) us, cdr.decode_diagnostic_array '
                     r'([\d.]+) us \(([\d.]+) times faster\)', result.stdout)
    assert read, result.stdout
    slow, fast, ratio = (float(v) for v in read.groups())
    assert slow > 0 and fast > 0 and abs(slow / fast - ratio) < 0.06 + 0.05 * ratio


def test_recipe_seeds_bench_averages_each_recipe_and_pairs_the_later_ones_by_seed():
    seeds = _bench_module('bench_recipe_seeds')
    Loop = seeds.Loop
    loops = {('a1', 'x'): Loop(1.0, 5.0, 0.0), ('a2', 'x'): Loop(2.0, 5.0, 0.0),
             ('a1', 'y'): Loop(3.0, 5.0, 0.0), ('a2', 'y'): Loop(4.0, 5.0, 0.0),
             ('b1', 'x'): Loop(1.5, 6.0, 2.0), ('b2', 'x'): Loop(1.0, 6.0, 0.0),
             ('b1', 'y'): Loop(3.00001, 6.0, 0.0), ('b2', 'y'): Loop(3.0, 6.0, 0.0)}
    text = seeds.summary({'a': ['a1', 'a2'], 'b': ['b1', 'b2']}, loops, ('x', 'y'))
    assert '| b | b1 | 1.5000 (6.00 kWh m-2, 2.0 % fallbacks) | 3.0000 (6.00 kWh m-2) |' in text
    assert '| **a: mean of 2** | | **1.5000** | **3.5000** |' in text
    assert '| **b: mean of 2** | | **1.2500** | **3.0000** |' in text
    # x: b1 - a1 = +0.5 (won), b2 - a2 = -1.0; y: +1e-5 (a tie) and -1.0
    assert '| b | -0.2500 (1 won, 0 tied of 2) | -0.5000 (0 won, 1 tied of 2) |' in text
    # An average's row beside its recipe's mean; it is no seed, so not in the paired table.
    loops.update({('avg_a', 'x'): Loop(1.6, 5.5, 0.0), ('avg_a', 'y'): Loop(3.4, 5.5, 1.0)})
    text = seeds.summary({'a': ['a1', 'a2'], 'b': ['b1', 'b2']}, loops, ('x', 'y'),
                         {'a': 'avg_a'})
    assert ('| **a: average of 2** | avg_a | **1.6000** (+0.1000 on the mean, 5.50 kWh m-2) '
            '| **3.4000** (-0.1000 on the mean, 5.50 kWh m-2, 1.0 % fallbacks) |') in text
    assert text.count('avg_a') == 1


SEED_AVERAGE = 'gru_seed_average'
"""The GRU default of 2026-12-24 (a shipped average of seeds fine-tuned from the first model of
`gru_corrected_rollout`)."""


def test_recipe_seeds_bench_runs_each_checkpoint_on_each_scenario():
    models = Path(__file__).resolve().parents[1] / 'greenhouse_ros' / 'models'
    result = subprocess.run(
        [sys.executable, str(BENCH / 'bench_recipe_seeds.py'), '--horizon', '4', '--days',
         '0.05', '--scenarios', 'paper-week', '--jobs', '2',
         '--recipe', 'old', str(models / 'gru_corrected_rollout'),
         '--recipe', 'new', str(models / SEED_AVERAGE),
         '--recipe', 'both', str(models / 'gru_corrected_rollout'), str(models / SEED_AVERAGE),
         '--average'],
        capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert '[3/3]' in result.stderr   # two checkpoints, each once, and one average
    rows = {line.split('|')[1].strip(): line for line in result.stdout.splitlines()
            if line.startswith('| ')}
    assert 'gru_corrected_rollout' in rows['old'] and '**old: mean of 1**' in rows
    assert rows['new'].endswith(' tied of 1) |')   # the paired row
    # Both shipped GRUs were fine-tuned from one first model, so they average into one (the
    # GRU default since 2026-12-25 descends from another: `average` refuses to mix the two).
    assert ' on the mean, ' in rows['**both: average of 2**']
    assert 'both_average' in rows['**both: average of 2**']


def test_casadi_gil_bench_prints_each_call_beside_a_busy_thread():
    result = subprocess.run([sys.executable, str(BENCH / 'bench_casadi_gil.py'), '--size', '30',
                             '--map', '200'], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    rows = [[c.strip() for c in line.strip('|').split('|')]
            for line in result.stdout.splitlines() if line.startswith('| ') and '---' not in line]
    assert [row[0] for row in rows[1:]] == ['CasADi Function call (mapped)', 'IPOPT solve']
    for row in rows[1:]:
        alone, beside, rate, short, slowdown, slowdown_short = (float(v) for v in row[1:])
        assert rate > 0, row   # the counting thread ran while CasADi worked
        # The ratios are of the printed times, up to their rounding (0.05 ms each).
        for ratio, time_ms in ((slowdown, beside), (slowdown_short, short)):
            bound = time_ms / alone * (0.05 / alone + 0.05 / time_ms) + 0.005
            assert abs(ratio - time_ms / alone) <= bound, row
    assert re.search(r'IPOPT iterations a solve: \d+', result.stdout), result.stdout
