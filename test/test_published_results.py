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
