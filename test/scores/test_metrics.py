"""Scores on hand-made trajectories with known answers (SPEC §6)."""

import dataclasses
import json
import math

import numpy as np
import pytest

from greenhouse_ros.closed_loop import Trajectory
from greenhouse_ros.scores import markdown_table, score, write_scores_json
from greenhouse_ros.scores.metrics import RunningScores

SPEC_KEYS = {'temp_violation_pct', 'night_temp_dev_C', 'day_temp_dev_C', 'hum_violation_pct',
             'hum_dev_pct', 'epi_hfl_m2', 'dry_matter_g_m2', 'heating_kwh_m2', 'co2_kg_m2',
             'solve_time_median_ms', 'solve_time_p95_ms', 'solve_time_total_s', 'steps',
             'controller', 'scenario'}


def hand_made(rad, temp, rh, u, dry_matter_g_m2, solve_time_s=None, co2=500.0):
    rows = len(rad)
    y = np.column_stack([np.linspace(3.5, dry_matter_g_m2, rows), np.full(rows, co2),
                         temp, rh])
    d = np.column_stack([rad, np.full(rows, 7.5e-4), np.full(rows, 5.0), np.full(rows, 5e-3)])
    u_rows = np.vstack([np.asarray(u, float), np.full((1, 3), np.nan)])
    times = np.r_[solve_time_s if solve_time_s is not None else np.zeros(rows - 1), np.nan]
    return Trajectory(d=d, u=u_rows, x=np.zeros((rows, 4)), y=y, solve_time_s=times,
                      iterations=np.zeros(rows, int), status=[''] * rows,
                      ok=np.ones(rows, bool), clamped=[''] * rows, controller='hand',
                      scenario='made')


def test_violations_and_deviations():
    # rows: night 9 °C (viol 1), night 12 °C, day 14 °C (viol 1), day 13 °C (viol 2), day 16 °C
    t = hand_made(rad=[0, 5, 100, 200, 300], temp=[9, 12, 14, 13, 16],
                  rh=[80, 90, 86, 85, 70], u=np.zeros((4, 3)), dry_matter_g_m2=10.0)
    s = score(t)
    assert s.temp_violation_pct == pytest.approx(60.0)
    assert s.night_temp_dev_C == pytest.approx(1.0)
    assert s.day_temp_dev_C == pytest.approx(1.5)
    assert s.hum_violation_pct == pytest.approx(40.0)    # 90 and 86; 85 is not above 85
    assert s.hum_dev_pct == pytest.approx(3.0)
    assert s.temp_high_violation_pct == pytest.approx(0.0)
    assert s.steps == 4


def test_no_violation_gives_zero_deviations_and_upper_bounds_count():
    t = hand_made(rad=[0, 0, 500], temp=[16, 12, 21], rh=[60, 60, 60], u=np.zeros((2, 3)),
                  dry_matter_g_m2=5.0, co2=1100.0)
    s = score(t)
    assert s.temp_violation_pct == 0 and s.night_temp_dev_C == 0 and s.day_temp_dev_C == 0
    assert s.temp_high_violation_pct == pytest.approx(200 / 3)   # 16 > 15 at night, 21 > 20
    assert s.co2_high_violation_pct == pytest.approx(100.0)


def test_epi_energy_and_co2_from_known_inputs():
    # 4 steps of 900 s with 100 W m-2 heating and 1 mg m-2 s-1 CO2; final dry matter 20 g m-2.
    u = np.tile([1.0, 0.0, 100.0], (4, 1))
    s = score(hand_made(rad=[100] * 5, temp=[16] * 5, rh=[70] * 5, u=u, dry_matter_g_m2=20.0,
                        solve_time_s=[0.01, 0.02, 0.03, 0.04]))
    heat_j = 4 * 900 * 100.0
    co2_kg = 4 * 900 * 1e-6
    assert s.heating_kwh_m2 == pytest.approx(heat_j / 3.6e6)
    assert s.co2_kg_m2 == pytest.approx(co2_kg)
    assert s.epi_hfl_m2 == pytest.approx(1.8 + 16 * 0.020 - 6.35e-9 * heat_j - 0.42 * co2_kg)
    assert s.dry_matter_g_m2 == 20.0
    assert s.solve_time_median_ms == pytest.approx(25.0)
    assert s.solve_time_total_s == pytest.approx(0.1)
    assert s.solve_time_p95_ms == pytest.approx(38.5)


def test_paper_mpc24_epi_is_consistent_with_its_dry_matter():
    # Table 5: MPC24 reached 11.44 g m-2 and EPI 1.86, so it spent 1.8 + 0.183 - 1.86 Hfl m-2.
    s = score(hand_made(rad=[0, 0], temp=[12, 12], rh=[70, 70], u=np.zeros((1, 3)),
                        dry_matter_g_m2=11.44))
    assert s.epi_hfl_m2 - 1.86 == pytest.approx(0.123, abs=1e-3)


def test_json_has_the_spec_keys_and_the_table_a_row_per_run(tmp_path):
    s = score(hand_made(rad=[0, 0, 0], temp=[12] * 3, rh=[70] * 3, u=np.zeros((2, 3)),
                        dry_matter_g_m2=4.0))
    path = tmp_path / 'scores.json'
    write_scores_json(s, path)
    data = json.loads(path.read_text())
    assert SPEC_KEYS <= set(data)
    assert data['controller'] == 'hand' and data['steps'] == 2
    table = markdown_table([s, s], names=['a', 'b']).splitlines()
    assert len(table) == 4 and table[2].startswith('| a |') and 'EPI [Hfl m-2]' in table[0]
    assert not any(isinstance(v, float) and math.isnan(v) for v in data.values())


def first_rows(t, n):
    u = t.u[:n].copy()
    u[-1] = np.nan   # the last row has no applied input
    return dataclasses.replace(t, d=t.d[:n], u=u, x=t.x[:n], y=t.y[:n],
                               solve_time_s=t.solve_time_s[:n], iterations=t.iterations[:n],
                               status=t.status[:n], ok=t.ok[:n], clamped=t.clamped[:n])


def test_running_scores_equal_the_batch_scores_at_every_step():
    """The recorder's running metrics, fed one row at a time, are score() of the rows so far."""
    rng = np.random.default_rng(3)
    rows = 60
    t = hand_made(rad=rng.choice([0.0, 300.0], rows), temp=rng.uniform(8, 22, rows),
                  rh=rng.uniform(60, 95, rows), u=rng.uniform(0, [1.2, 7.5, 150], (rows - 1, 3)),
                  dry_matter_g_m2=80.0)
    running = RunningScores(step_s=t.step_s)
    for k in range(rows):
        running.add(t.d[k], t.y[k], t.u[k - 1] if k else None)
        batch = score(first_rows(t, k + 1)).as_dict()
        for name, value in running.metrics().items():
            assert value == pytest.approx(batch[name], rel=1e-12, abs=1e-12), (k, name)
