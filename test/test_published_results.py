"""The committed Table 5 (results/table5/, README "Results") is the one this commit's code and
shipped models make, and it holds the issue's targets that the README calls met.

A default switched without Table 5 rerun, or a rerun that loses a met target (a neural row
below the thermostat, as the LSTM seed average of 2026-12-24 did: MODEL_CARD.md), fails here
rather than in a reader's hands."""

import json
from pathlib import Path
import re

import pytest

from greenhouse_ros.wiring import controller_identity

RESULTS = Path(__file__).resolve().parents[1] / 'results' / 'table5'
SCENARIOS = ('paper-week', 'synthetic-40', 'season-40', 'bleiswijk-autumn')
UNSEEN = 'bleiswijk-autumn'
"""The scenario whose weather no model was trained or tuned on: the GRU24 targets below are
unmet there (README, "What is here")."""


def _rows(scenario):
    rows = json.loads((RESULTS / scenario / 'table5.json').read_text())['ours']
    return {row['controller']: row for row in rows}


@pytest.mark.parametrize('scenario', SCENARIOS)
def test_every_kept_run_is_of_this_commits_controller_and_model(scenario):
    runs = sorted((RESULTS / scenario).glob('*/run.json'))
    assert {run.parent.name for run in runs} == set(_rows(scenario))
    for run in runs:
        kept = json.loads(run.read_text())
        family, horizon = re.fullmatch(r'([a-z]+?)(\d*)', run.parent.name).groups()
        identity = controller_identity(family, horizon=int(horizon or 24),
                                       backend=kept.get('backend', 'casadi'))
        assert {key: kept.get(key) for key in identity} == identity, run


@pytest.mark.parametrize('scenario', SCENARIOS)
def test_the_targets_the_readme_calls_met_hold_in_it(scenario):
    rows = _rows(scenario)
    rule, mpc24, gru24 = rows['rule'], rows['mpc24'], rows['gru24']
    neural = {name: row for name, row in rows.items() if name.startswith(('gru', 'lstm'))}
    assert len(neural) >= 4
    for name, row in neural.items():
        assert row['epi_hfl_m2'] > rule['epi_hfl_m2'], name   # every neural row beats it
        assert row['fallback_pct'] == 0, name
    best = max(row['epi_hfl_m2'] for row in neural.values())
    assert best >= 0.98 * mpc24['epi_hfl_m2']
    assert gru24['heating_kwh_m2'] <= 1.25 * mpc24['heating_kwh_m2']
    if scenario != UNSEEN:
        assert gru24['epi_hfl_m2'] >= 0.97 * mpc24['epi_hfl_m2']
        assert gru24['gain_share_of_mpc24_pct'] >= 75
        assert gru24['temp_violation_pct'] <= 1 and gru24['hum_violation_pct'] <= 1


ROOT = RESULTS.parents[1]


def _targets_tool():
    import importlib.util
    spec = importlib.util.spec_from_file_location('issue_targets',
                                                  ROOT / 'tools' / 'issue_targets.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _readme_block(name):
    text = (ROOT / 'README.md').read_text()
    begin, end = f'<!-- issue-targets:{name} -->', f'<!-- /issue-targets:{name} -->'
    assert text.count(begin) == 1 and text.count(end) == 1, name
    return text.split(begin)[1].split(end)[0].strip()


def test_the_readmes_closed_loop_targets_are_the_ones_table5_makes():
    # README "Targets at a glance" is tools/issue_targets.py's output: a Table 5 rerun that
    # moves a number, or a hand edit of the README, fails here until the two agree.
    assert _readme_block('closed-loop') == _targets_tool().closed_loop_markdown()


def test_the_targets_table_marks_what_the_results_miss(tmp_path, monkeypatch):
    tool = _targets_tool()
    assert (tool.SCENARIOS, tool.UNSEEN) == (SCENARIOS, UNSEEN)   # one list of the scenarios
    for scenario in SCENARIOS:
        table = json.loads((RESULTS / scenario / 'table5.json').read_text())
        if scenario == 'synthetic-40':
            rows = {row['controller']: row for row in table['ours']}
            rows['gru24']['gain_share_of_mpc24_pct'] = 74.9
            rows['lstm6']['epi_hfl_m2'] = rows['rule']['epi_hfl_m2'] - 0.01
            rows['gru6']['fallback_pct'] = 0.1
        (tmp_path / scenario).mkdir()
        (tmp_path / scenario / 'table5.json').write_text(json.dumps(table))
    monkeypatch.setattr(tool, 'RESULTS', tmp_path)
    lines = {line.split(' | ')[0][2:]: line.split(' | ')[1:]
             for line in tool.closed_loop_markdown().splitlines()[2:]}
    column = tool.SCENARIOS.index('synthetic-40')
    share = next(cells for target, cells in lines.items() if target.startswith('GRU24 share'))
    assert share[column] == '74.9 % ✗' and share[0].endswith('✓')
    above = next(cells for target, cells in lines.items() if target.startswith('every neural'))
    assert above[column] == 'lstm6 -0.0100 Hfl m-2 ✗'
    fallbacks = next(cells for target, cells in lines.items() if target.startswith('fallbacks'))
    assert fallbacks[column] == '0.10 % ✗' and fallbacks[0] == '0.00 % ✓'


@pytest.mark.slow
def test_the_readmes_model_targets_are_the_ones_the_shipped_defaults_make():
    # The defaults' one-step errors (from their checkpoints) and their input responses (the
    # benchmark run now, about 30 s): a new default without the README's table fails here.
    assert _readme_block('models') == _targets_tool().model_markdown()
