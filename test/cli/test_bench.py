"""`greenhouse-ros bench table` and the scenario files it reads."""

import json

import pytest

from greenhouse_ros.cli.main import main
from greenhouse_ros.errors import ConfigError
from greenhouse_ros.learning.default_models import DEFAULTS
from greenhouse_ros.scenarios import load_scenario, SCENARIOS


@pytest.mark.parametrize('name', SCENARIOS)
def test_shipped_scenarios_load(name):
    scenario = load_scenario(name)
    assert scenario.days > 0 and scenario.description


def test_paper_week_is_the_papers_week():
    scenario = load_scenario('paper-week')
    assert (scenario.start, scenario.days) == ('2014-01-10', 7.0)
    assert 'WurGlas2014' in scenario.weather


def test_bad_scenario_file_names_the_key(tmp_path):
    path = tmp_path / 'odd.yaml'
    path.write_text("weather: synthetic\nstart: '2014-02-09'\ndays: 3\nlength: 4\n")
    with pytest.raises(ConfigError, match="unknown key 'length'"):
        load_scenario(str(path))
    path.write_text("weather: synthetic\nstart: '9 Feb'\ndays: 3\n")
    with pytest.raises(ConfigError, match="start='9 Feb'"):
        load_scenario(str(path))
    with pytest.raises(ConfigError, match="scenario='nowhere'"):
        load_scenario('nowhere')


def test_bench_table_writes_ours_beside_the_papers_and_resumes(tmp_path, capsys):
    argv = ['bench', 'table', '--scenario', 'synthetic', '--days', '0.25', '--models', 'gru',
            '--horizons', '6', '--out', str(tmp_path)]
    assert main(argv) == 0
    folder = tmp_path / 'synthetic'
    text = (folder / 'table5.md').read_text()
    assert '| MPC24 |' in text and '| GRU6 |' in text and '| ORACLE |' in text
    assert "The paper's Table 5" in text and '| GRU24 | 62.93 |' in text
    assert "EPI of the oracle's [%]" in text and "Gain over rule, of MPC24's [%]" in text
    data = json.loads((folder / 'table5.json').read_text())
    assert [row['controller'] for row in data['ours']] == ['oracle', 'mpc24', 'rule', 'gru6']
    rows = {row['controller']: row for row in data['ours']}
    assert rows['oracle']['epi_share_of_oracle_pct'] == pytest.approx(100.0)
    assert rows['mpc24']['gain_share_of_mpc24_pct'] == pytest.approx(100.0)
    assert rows['rule']['gain_share_of_mpc24_pct'] == pytest.approx(0.0, abs=1e-9)
    gru = rows['gru6']
    assert gru['epi_share_of_oracle_pct'] == pytest.approx(
        100 * gru['epi_hfl_m2'] / rows['oracle']['epi_hfl_m2'])
    assert gru['gain_share_of_mpc24_pct'] == pytest.approx(
        100 * (gru['epi_hfl_m2'] - rows['rule']['epi_hfl_m2'])
        / (rows['mpc24']['epi_hfl_m2'] - rows['rule']['epi_hfl_m2']))
    # Six hours of a young crop leave the oracle nothing to gain beyond its solver's tolerance.
    assert rows['oracle']['epi_hfl_m2'] >= rows['mpc24']['epi_hfl_m2'] - 1e-6
    assert data['paper']['MPC24']['EPI [Hfl m-2]'] == 1.86
    for name in ('table5_states.png', 'table5_controls.png', 'table5_weather.png'):
        assert (folder / name).stat().st_size > 10_000
    # A second call reads the runs back instead of rerunning them: same table.
    stamp = (folder / 'gru6' / 'trajectory.csv').stat().st_mtime_ns
    assert main(argv + ['--no-figures']) == 0
    assert (folder / 'gru6' / 'trajectory.csv').stat().st_mtime_ns == stamp
    again = json.loads((folder / 'table5.json').read_text())
    assert [r['epi_hfl_m2'] for r in again['ours']] == pytest.approx(
        [r['epi_hfl_m2'] for r in data['ours']], rel=1e-9)
    # ... with the solve times and fallbacks of the original runs, which the CSV lacks.
    for key in ('solve_time_median_ms', 'solve_time_total_s', 'fallback_pct'):
        assert [r[key] for r in again['ours']] == [r[key] for r in data['ours']], key
    assert all(r['solve_time_total_s'] > 0 for r in again['ours'])
    # A kept run made otherwise is rerun, and the table says which and why; the others stay.
    kept = json.loads((folder / 'gru6' / 'run.json').read_text())
    assert kept['controller'] == 'gru' and f"{DEFAULTS['gru']}.pt:" in kept['checkpoint']
    assert kept['weather']['rows'] == 24 and len(kept['weather']['sha256']) == 64
    (folder / 'gru6' / 'run.json').write_text(json.dumps({**kept, 'settings': 'older'}))
    (folder / 'rule' / 'run.json').unlink()
    stamps = {c: (folder / c / 'trajectory.csv').stat().st_mtime_ns
              for c in ('oracle', 'mpc24', 'rule', 'gru6')}
    capsys.readouterr()
    assert main(argv + ['--no-figures']) == 0
    err = capsys.readouterr().err
    assert 'rerunning gru6 on synthetic: it was made with other settings' in err
    assert 'rerunning rule on synthetic: it has no run.json' in err
    assert 'oracle' not in err and 'mpc24' not in err
    now = {c: (folder / c / 'trajectory.csv').stat().st_mtime_ns for c in stamps}
    assert [c for c in stamps if now[c] != stamps[c]] == ['rule', 'gru6']
    assert json.loads((folder / 'gru6' / 'run.json').read_text()) == kept


def test_a_run_with_generated_code_is_not_read_back_for_one_without():
    """--generated-code is in each MPC run's identity (the rule has nothing to compile)."""
    from greenhouse_ros.cli.bench import RunSpec
    from greenhouse_ros.wiring import make_weather
    weather = make_weather('synthetic', days=0.25)
    for family, differs in (('mpc', True), ('gru', True), ('rule', False)):
        plain, compiled = (RunSpec(family, 24, 'synthetic', weather, 'casadi', code).identity
                           for code in (False, True))
        assert (plain != compiled) == differs, family
