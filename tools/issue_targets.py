"""Issue 11's targets at a glance: each one beside what the committed files measure.

The README's "Targets at a glance" is this script's output; `test/test_published_results.py`
holds the README's copy to it, so the table cannot drift from results/table5/ or from the
shipped defaults. Two tables:
- closed loop, from Table 5's committed rows (results/table5/<scenario>/table5.json): GRU24's
  targets, the best and the worst neural row, fallbacks and the oracle's limit per scenario;
- the shipped defaults (greenhouse_ros/models/): one step ahead against persistence on the
  held-out tenth of each one's own data (stored in its checkpoint when it was made) and the
  input-response benchmark run on it now (`learning.response`, about 25 s).

Usage: python tools/issue_targets.py [--closed-loop-only]   (Markdown on stdout)
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any, Callable

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / 'results' / 'table5'
SCENARIOS = ('paper-week', 'synthetic-40', 'season-40', 'bleiswijk-autumn')
UNSEEN = 'bleiswijk-autumn'
"""The scenario whose weather no model was trained or tuned on (the issue asks the same
targets there)."""

MET, UNMET = '✓', '✗'
OUTPUTS = ('dry weight', 'CO2', 'temperature', 'RH')


def _mark(ok: bool) -> str:
    return MET if ok else UNMET


def _rows(scenario: str) -> dict[str, dict[str, Any]]:
    rows = json.loads((RESULTS / scenario / 'table5.json').read_text())['ours']
    return {row['controller']: row for row in rows}


Cell = Callable[[dict[str, dict[str, Any]]], str]


def _closed_loop_targets() -> list[tuple[str, Cell]]:
    """(target, the cell of one scenario's rows) in the issue's order."""
    def ratio(key: str, of: str = 'gru24') -> Callable[[dict], float]:
        return lambda r: r[of][key] / r['mpc24'][key]

    def neural(r: dict) -> dict[str, dict[str, Any]]:
        return {name: row for name, row in r.items() if name.startswith(('gru', 'lstm'))}

    def best(r: dict) -> str:
        name, row = max(neural(r).items(), key=lambda item: item[1]['epi_hfl_m2'])
        share = row['epi_hfl_m2'] / r['mpc24']['epi_hfl_m2']
        return f'{100 * share:.1f} % ({name}) {_mark(share >= 0.98)}'

    def worst(r: dict) -> str:
        name, row = min(neural(r).items(), key=lambda item: item[1]['epi_hfl_m2'])
        margin = row['epi_hfl_m2'] - r['rule']['epi_hfl_m2']
        return f'{name} {margin:+.4f} Hfl m-2 {_mark(margin > 0)}'

    def fallbacks(r: dict) -> str:
        worst_pct = max(row['fallback_pct'] for row in neural(r).values())
        return f'{worst_pct:.2f} % {_mark(worst_pct == 0)}'

    def oracle(r: dict) -> str:
        mpc24, gru24 = (r[name]['epi_share_of_oracle_pct'] for name in ('mpc24', 'gru24'))
        return f"{r['oracle']['epi_hfl_m2']:.3f}; MPC24 {mpc24:.1f} %, GRU24 {gru24:.1f} %"

    def at_most(key: str, limit: float) -> Cell:
        return lambda r: f"{r['gru24'][key]:.2f} % {_mark(r['gru24'][key] <= limit)}"

    def rh(r: dict) -> str:
        beside = ', '.join(f"{r[name]['hum_violation_pct']:.2f}" for name in ('mpc24', 'oracle'))
        return f'{at_most("hum_violation_pct", 1)(r)} ({beside})'

    def epi(r: dict) -> str:
        share = ratio('epi_hfl_m2')(r)
        return f'{100 * share:.1f} % {_mark(share >= 0.97)}'

    def share(r: dict) -> str:
        pct = r['gru24']['gain_share_of_mpc24_pct']
        return f'{pct:.1f} % {_mark(pct >= 75)}'

    def heating(r: dict) -> str:
        times = ratio('heating_kwh_m2')(r)
        return f'{times:.2f} {_mark(times <= 1.25)}'

    return [
        ("GRU24 EPI / MPC24's (≥ 97 %)", epi),
        ("GRU24 share of MPC24's gain over the thermostat (≥ 75 %)", share),
        ('GRU24 temperature violations (≤ 1 % of the steps)', at_most('temp_violation_pct', 1)),
        ("GRU24 RH violations (≤ 1 %; MPC24's and the oracle's beside)", rh),
        ("GRU24 heating / MPC24's (≤ 1.25)", heating),
        ("best neural row's EPI / MPC24's (≥ 98 %)", best),
        ("every neural row above the thermostat's EPI (the lowest row's margin)", worst),
        ('fallbacks, the most of any neural row (none)', fallbacks),
        ("the oracle's EPI [Hfl m-2] (the limit); its share in MPC24 and GRU24 (reported)",
         oracle),
    ]


def closed_loop_markdown() -> str:
    """Issue 11's closed-loop targets, one row each, one column per Table 5 scenario."""
    rows = {scenario: _rows(scenario) for scenario in SCENARIOS}
    header = ' | '.join(f'`{s}`' + (' (unseen)' if s == UNSEEN else '') for s in SCENARIOS)
    lines = [f'| target | {header} |', '|---|' + '---:|' * len(SCENARIOS)]
    for target, cell in _closed_loop_targets():
        lines.append(f'| {target} | ' + ' | '.join(cell(rows[s]) for s in SCENARIOS) + ' |')
    return '\n'.join(lines)


def model_markdown() -> str:
    """The shipped defaults' one-step and input-response targets, one column per default."""
    from greenhouse_ros.learning.default_models import DEFAULTS, load_default
    from greenhouse_ros.learning.neural_prediction import NeuralPrediction
    from greenhouse_ros.learning.response import response_report
    columns = []
    for arch, name in DEFAULTS.items():
        predictor = load_default(arch)
        test = predictor.info['test']
        ratios = [p / n for p, n in zip(test['persistence_rmse_physical'], test['rmse_physical'])]
        report = response_report(NeuralPrediction(predictor), arch)
        summary = report.summary()
        checks = report.true.size
        right = round(summary['sign_agreement'] * checks)
        errors = summary['key_errors']
        cells = [f'{ratio:.1f} {_mark(ratio >= 3)}' for ratio in ratios]
        cells.append(f'{right} of {checks} {_mark(right == checks)}')
        cells += [f'{100 * errors[key]:.1f} % {_mark(errors[key] <= 0.3)}'
                  for key in ('dw_co2_day_3h', 'dw_co2_day_6h', 'dw_heat_night_3h',
                              'dw_heat_night_6h')]
        columns.append((f'`{name}` ({arch.upper()})', cells))
    targets = [f"one step ahead, persistence's RMSE / the network's: {output} (≥ 3)"
               for output in OUTPUTS]
    targets += ['signs right, every input → output pair at every benchmark state and horizon',
                "dry weight's answer to CO2 by day, 3 h, off van Henten's by (≤ 30 %)",
                '... after 6 h (≤ 30 %)',
                "dry weight's answer to heating at night, 3 h (≤ 30 %)",
                '... after 6 h (≤ 30 %)']
    lines = ['| target | ' + ' | '.join(title for title, _ in columns) + ' |',
             '|---|' + '---:|' * len(columns)]
    for i, target in enumerate(targets):
        lines.append(f'| {target} | ' + ' | '.join(cells[i] for _, cells in columns) + ' |')
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--closed-loop-only', action='store_true',
                        help='only the table from results/table5 (no model is loaded)')
    args = parser.parse_args(argv)
    print(closed_loop_markdown())
    if not args.closed_loop_only:
        print()
        print(model_markdown())
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
