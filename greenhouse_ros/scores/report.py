"""Score tables (Markdown), scores.json, and the figures of a run (states, controls, weather)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from greenhouse_ros.closed_loop import Trajectory
from greenhouse_ros.control.constraints import OutputBounds
from greenhouse_ros.plant.names import axis_label, DISTURBANCE_NAMES, INPUT_NAMES, OUTPUT_NAMES
from greenhouse_ros.scores.metrics import Scores

# (Scores field, column title, format): the paper's Table 5 first, then ours.
TABLE_COLUMNS = (
    ('temp_violation_pct', 'Temp viol. [%]', '.2f'),
    ('day_temp_dev_C', 'Day temp dev. [°C]', '.2f'),
    ('night_temp_dev_C', 'Night temp dev. [°C]', '.2f'),
    ('hum_violation_pct', 'Hum viol. [%]', '.2f'),
    ('hum_dev_pct', 'Hum mean dev. [%]', '.2f'),
    ('epi_hfl_m2', 'EPI [Hfl m-2]', '.3f'),
    ('dry_matter_g_m2', 'Dry matter [g m-2]', '.2f'),
    ('solve_time_total_s', 'Processing time [s]', '.1f'),
    ('solve_time_median_ms', 'Median solve [ms]', '.1f'),
    ('heating_kwh_m2', 'Heating [kWh m-2]', '.2f'),
    ('co2_kg_m2', 'CO2 [kg m-2]', '.3f'),
    ('temp_high_violation_pct', 'Too hot [%]', '.2f'),
    ('co2_high_violation_pct', 'CO2 > 1000 ppm [%]', '.2f'),
    ('fallback_pct', 'Fallbacks [%]', '.2f'),
)


def markdown_table(rows: Iterable[Scores], *, label: str = 'Controller',
                   names: Sequence[str] | None = None,
                   extra: Sequence[tuple[str, Sequence[float], str]] = ()) -> str:
    """A Markdown table with one row per run and the columns of TABLE_COLUMNS; `extra`
    columns (title, one value per row, format) follow the EPI column."""
    rows = list(rows)
    names = list(names) if names is not None else [r.controller for r in rows]
    after = [key for key, _, _ in TABLE_COLUMNS].index('epi_hfl_m2') + 1
    titles = [title for _, title, _ in TABLE_COLUMNS]
    titles[after:after] = [title for title, _, _ in extra]
    head = f'| {label} | ' + ' | '.join(titles) + ' |'
    rule = '|---|' + '|'.join('---:' for _ in titles) + '|'
    body = []
    for i, (name, r) in enumerate(zip(names, rows)):
        cells = [_cell(getattr(r, key), fmt) for key, _, fmt in TABLE_COLUMNS]
        cells[after:after] = [_cell(float(values[i]), fmt) for _, values, fmt in extra]
        body.append(f'| {name} | ' + ' | '.join(cells) + ' |')
    return '\n'.join([head, rule, *body])


def _cell(value: float, fmt: str) -> str:
    return '–' if isinstance(value, float) and math.isnan(value) else format(value, fmt)


def write_scores_json(scores: Scores, path: str | Path) -> None:
    """scores.json (SPEC §8): one object, NaN written as null."""
    data = {k: (None if isinstance(v, float) and math.isnan(v) else v)
            for k, v in scores.as_dict().items()}
    Path(path).write_text(json.dumps(data, indent=2) + '\n')


def read_scores_json(path: str | Path) -> Scores:
    """A scores.json written by write_scores_json (null read back as NaN)."""
    data: dict[str, Any] = json.loads(Path(path).read_text())
    fields: dict[str, Any] = {k: (math.nan if v is None else v) for k, v in data.items()}
    return Scores(**fields)


def _days(trajectory: Trajectory) -> np.ndarray:
    return np.arange(len(trajectory)) * trajectory.step_s / 86400.0


def write_figures(trajectory: Trajectory, out_dir: str | Path,
                  bounds: OutputBounds = OutputBounds()) -> list[Path]:
    """states.png (outputs with their bounds), controls.png, weather.png; returns the paths."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    t = _days(trajectory)
    title = f'{trajectory.controller} — {trajectory.scenario}'.strip(' —')
    t_min, t_max = bounds.temperature(trajectory.d[:, 0])
    paths = []

    fig, axes = plt.subplots(4, 1, figsize=(11, 9), sharex=True)
    for ax, j, name in zip(axes, range(4), OUTPUT_NAMES):
        ax.plot(t, trajectory.y[:, j], lw=1.0, color='tab:green')
        ax.set_ylabel(axis_label(name), fontsize=8)
        ax.grid(alpha=0.3)
    axes[1].axhline(bounds.co2_max_ppm, color='tab:red', ls='--', lw=0.8, label='upper bound')
    axes[2].fill_between(t, t_min, t_max, step='post', color='tab:orange', alpha=0.2,
                         label='bounds (day/night)')
    axes[3].axhline(bounds.rh_max_pct, color='tab:red', ls='--', lw=0.8, label='upper bound')
    axes[3].axhline(bounds.rh_min_pct, color='tab:blue', ls='--', lw=0.8, label='lower bound')
    for ax in axes[1:]:
        ax.legend(loc='upper right', fontsize=7)
    axes[0].set_title(f'Greenhouse climate and crop: {title}')
    axes[-1].set_xlabel('time [days]')
    paths.append(_save(fig, out / 'states.png'))

    fig, axes = plt.subplots(3, 1, figsize=(11, 7), sharex=True)
    n = trajectory.steps
    for ax, j, name in zip(axes, range(3), INPUT_NAMES):
        ax.step(t[:n], trajectory.u[:n, j], where='post', lw=0.9, color='tab:purple')
        ax.set_ylabel(axis_label(name), fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].set_title(f'Control inputs: {title}')
    axes[-1].set_xlabel('time [days]')
    paths.append(_save(fig, out / 'controls.png'))

    fig, axes = plt.subplots(4, 1, figsize=(11, 8), sharex=True)
    for ax, j, name in zip(axes, range(4), DISTURBANCE_NAMES):
        ax.plot(t, trajectory.d[:, j], lw=0.8, color='tab:blue')
        ax.set_ylabel(axis_label(name), fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].set_title(f'Outdoor weather: {trajectory.scenario}')
    axes[-1].set_xlabel('time [days]')
    paths.append(_save(fig, out / 'weather.png'))
    return paths


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt
    fig.align_ylabels()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
