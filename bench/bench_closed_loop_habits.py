"""What each controller of a Table 5 run does by day and by night: mean inputs and climate.

Usage: python bench/bench_closed_loop_habits.py [--results results/table5] [--days 10]
       [--scenario synthetic-40 season-40 ...] [--rows mpc24 gru24 ...] [--humid] [--gap]
Reads OUT/<scenario>/<row>/trajectory.csv of `greenhouse-ros bench table` (nothing is rerun)
and prints, per scenario, one markdown row per controller and period (day: d_rad >= 10 W m-2)
over the first --days: mean ventilation [mm s-1], heating [W m-2], CO2 supply [mg m-2 s-1],
temperature [°C], CO2 [ppm] and RH [%]. Scores say how much a controller loses; this says how:
a neural MPC that heats and ventilates at once, or doses CO2 that its vents let out, is paying
for a response its network gets wrong (README, Neural MPC, "What this shows").
With --humid, a second table per scenario: the steps above the RH maximum (85 %), how many of
them fall at night, and the house's mean and lowest temperature over those night steps (a
house held just under the night's Tmax on a humid night is venting humid air in: README,
"Back-off").
With --gap, a third table per scenario, over the whole run (not --days): each controller's EPI
less MPC24's, in Hfl m-2, split into what its crop is worth more or less (final dry weight)
and what it pays more or less for heat and CO2 at night, by a dim day (radiation below
DIM_DAY, 100 W m-2) and by a bright one; the parts sum to the difference. Where a neural
MPC's loss lies, in money: heat for RH on humid nights, CO2 in dim light, a smaller crop.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.closed_loop import Trajectory
from greenhouse_ros.control import OutputBounds
from greenhouse_ros.scores import metrics
from greenhouse_ros.weather import NIGHT_RADIATION

DEFAULT_ROWS = ('oracle', 'mpc24', 'rule', 'gru6', 'gru24', 'lstm6', 'lstm24')
DIM_DAY = 100.0
"""Outdoor radiation [W m-2] below which a day step counts as dim in the --gap table."""
GAP_COLUMNS = ('crop', 'heat at night', 'heat, dim day', 'heat, bright day', 'CO2 at night',
               'CO2, dim day', 'CO2, bright day')
COLUMNS = ('ventilation [mm s-1]', 'heating [W m-2]', 'CO2 supply [mg m-2 s-1]',
           'temperature [°C]', 'CO2 [ppm]', 'RH [%]')


def habits(trajectory: Trajectory, days: float) -> dict[str, list[float]]:
    """{'day': [...], 'night': [...]}: the means of COLUMNS over the first `days` (the rows
    with an input; the last row has none)."""
    rows = min(trajectory.steps, int(round(days * 86400 / trajectory.step_s)))
    u, y, rad = trajectory.u[:rows], trajectory.y[:rows], trajectory.d[:rows, 0]
    values = np.column_stack([u[:, 1], u[:, 2], u[:, 0], y[:, 2], y[:, 1], y[:, 3]])
    night = rad < NIGHT_RADIATION
    return {period: values[mask].mean(axis=0).tolist() if mask.any() else [np.nan] * 6
            for period, mask in (('day', ~night), ('night', night))}


def humid_steps(trajectory: Trajectory, days: float) -> tuple[int, int, float, float]:
    """(steps with y_rh above the RH maximum, of them at night, the mean and the lowest
    temperature [°C] over those night steps; nan without any) over the first `days`. A step's
    period is that of the radiation its output follows."""
    rows = min(trajectory.steps, int(round(days * 86400 / trajectory.step_s)))
    y, rad = trajectory.y[1:rows + 1], trajectory.d[:rows, 0]
    above = y[:, 3] > OutputBounds().rh_max_pct
    night = above & (rad < NIGHT_RADIATION)
    temps = y[night, 2]
    return (int(above.sum()), int(night.sum()), float(temps.mean()) if temps.size else np.nan,
            float(temps.min()) if temps.size else np.nan)


def humid_table(results: Path, scenario: str, rows: list[str], days: float) -> str:
    lines = [f'`{scenario}`, first {days:g} days, steps above the RH maximum:', '',
             '| controller | steps | at night | temperature then, mean [°C] | lowest [°C] |',
             '|---|---:|---:|---:|---:|']
    for row in rows:
        path = results / scenario / row / 'trajectory.csv'
        if path.is_file():
            above, night, mean, low = humid_steps(Trajectory.read_csv(path), days)
            lines.append(f'| {row} | {above} | {night} | {mean:.2f} | {low:.2f} |')
    return '\n'.join(lines)


def epi_parts(trajectory: Trajectory) -> NDArray[np.float64]:
    """The EPI [Hfl m-2] of a run as GAP_COLUMNS' parts (less the constant C_PRI1): the crop's
    worth, then heat's and CO2's cost (negative) by period. They sum to its EPI - C_PRI1."""
    u = np.nan_to_num(trajectory.u[:trajectory.steps])
    rad = trajectory.d[:trajectory.steps, 0]
    night = rad < NIGHT_RADIATION
    periods = (night, ~night & (rad < DIM_DAY), ~night & (rad >= DIM_DAY))
    h = trajectory.step_s

    def part(dry_matter: float = 0.0, heat: float = 0.0, co2: float = 0.0) -> float:
        return metrics.epi(dry_matter, heat, co2, h) - metrics.C_PRI1   # the scores' formula
    crop = part(dry_matter=float(trajectory.y[-1, 0]))
    heat = [part(heat=float(u[mask, 2].sum())) for mask in periods]
    co2 = [part(co2=float(u[mask, 0].sum())) for mask in periods]
    return np.array([crop, *heat, *co2])


def gap_table(results: Path, scenario: str, rows: list[str], reference: str = 'mpc24') -> str:
    path = results / scenario / reference / 'trajectory.csv'
    if not path.is_file():
        return f'`{scenario}`: no {reference} row to compare with'
    base = epi_parts(Trajectory.read_csv(path))
    lines = [f"`{scenario}`, whole run, EPI less {reference}'s by where it is earned or paid "
             '[Hfl m-2]:', '',
             '| controller | EPI difference | ' + ' | '.join(GAP_COLUMNS) + ' |',
             '|---|---:|' + '---:|' * len(GAP_COLUMNS)]
    for row in rows:
        path = results / scenario / row / 'trajectory.csv'
        if row == reference or not path.is_file():
            continue
        parts = epi_parts(Trajectory.read_csv(path)) - base
        lines.append(f'| {row} | {parts.sum():+.4f} | '
                     + ' | '.join(f'{v:+.4f}' for v in parts) + ' |')
    return '\n'.join(lines)


def table(results: Path, scenario: str, rows: list[str], days: float) -> str:
    lines = [f'`{scenario}`, first {days:g} days:', '',
             '| controller | period | ' + ' | '.join(COLUMNS) + ' |',
             '|---|---|' + '---:|' * len(COLUMNS)]
    for row in rows:
        path = results / scenario / row / 'trajectory.csv'
        if not path.is_file():
            continue
        for period, means in habits(Trajectory.read_csv(path), days).items():
            digits = (2, 1, 3, 2, 0, 1)
            lines.append(f'| {row} | {period} | '
                         + ' | '.join(f'{v:.{n}f}' for v, n in zip(means, digits)) + ' |')
    return '\n'.join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--results', type=Path, default=Path('results') / 'table5')
    parser.add_argument('--scenario', nargs='+', default=['synthetic-40', 'season-40'])
    parser.add_argument('--rows', nargs='+', default=list(DEFAULT_ROWS))
    parser.add_argument('--days', type=float, default=10.0)
    parser.add_argument('--humid', action='store_true',
                        help='also the steps above the RH maximum, by night, and the '
                             'temperature then')
    parser.add_argument('--gap', action='store_true',
                        help="also each controller's EPI less MPC24's, split by where it is "
                             'earned or paid')
    args = parser.parse_args()
    for scenario in args.scenario:
        if not (args.results / scenario).is_dir():
            raise SystemExit(f'{args.results / scenario}: no such table; run '
                             f'`greenhouse-ros bench table --scenario {scenario}` first')
        print(table(args.results, scenario, args.rows, args.days) + '\n')
        if args.humid:
            print(humid_table(args.results, scenario, args.rows, args.days) + '\n')
        if args.gap:
            print(gap_table(args.results, scenario, args.rows) + '\n')


if __name__ == '__main__':
    main()
