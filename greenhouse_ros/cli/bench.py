"""`greenhouse-ros bench table`: the paper's Table 5 on our scenarios, beside the paper's own.

Every controller (the oracle, the van Henten MPC24 and the thermostat, then GRU and LSTM at
each horizon) runs on the same scenario through the same in-process loop (`simulate`'s,
bit-identical to the ROS graph). Each run is kept in OUT/<scenario>/<controller>/
(trajectory.csv, scores.json, run.json) and is not rerun when its run.json names the same
controller settings, model files and weather as this run would (`wiring.controller_identity`),
so an interrupted table resumes; a kept run made otherwise (or without run.json) is rerun, and
the table says which and why. A change of code elsewhere is not detected: delete the folder.
Written per scenario: table5.md (ours, then the paper's numbers), table5.json, and figures
(states with bounds, controls, weather; one panel per controller family).

Two columns read each EPI against the baselines: its share of the oracle's (the upper bound),
and its share of MPC24's gain over the thermostat, (EPI - EPI_rule) / (EPI_MPC24 - EPI_rule):
EPI carries a fixed 1.8 Hfl m-2 and the crop grows under any sane control, so plain ratios all
look close to 100 %.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import hashlib
import json
import math
from pathlib import Path
import sys
import time
from typing import Callable, Iterator, Mapping

import numpy as np

from greenhouse_ros.cli._executor import add_executor_arguments, executor_config
from greenhouse_ros.closed_loop import run_closed_loop, Trajectory
from greenhouse_ros.control.prediction import NETWORK_BACKENDS
from greenhouse_ros.errors import ConfigError
from greenhouse_ros.interrupt import Interruptible
from greenhouse_ros.scenarios import load_scenario, ScenarioConfig
from greenhouse_ros.scores import (markdown_table, read_scores_json, score, Scores,
                                   write_scores_json)
from greenhouse_ros.sweeps import ExecutorConfig, run_units, SweepError, Unit
from greenhouse_ros.weather import Weather
from greenhouse_ros.wiring import (controller_identity, controller_name, make_controller,
                                   NEURAL, scenario_name)

HORIZONS = (6, 12, 18, 24, 30)
BASELINES = (('oracle', 0), ('mpc', 24), ('rule', 0))
"""The rows every table starts with: the EPI limit, the paper's MPC24 and the thermostat."""
PAPER_TABLE5 = {   # the paper's Table 5 (its own 7-day scenario): the columns it reports
    'LSTM6': (45.66, 0.93, 1.44, 17.71, 1.70, 1.65, 11.44, 27),
    'GRU6': (49.65, 0.64, 0.99, 15.45, 1.76, 1.63, 11.44, 19),
    'LSTM12': (52.52, 0.78, 1.65, 24.31, 1.80, 1.70, 11.46, 68),
    'GRU12': (59.55, 0.69, 1.34, 16.67, 1.76, 1.68, 11.46, 66),
    'LSTM18': (56.68, 0.83, 1.63, 22.31, 1.68, 1.70, 11.46, 159),
    'GRU18': (61.11, 0.64, 1.39, 16.49, 1.86, 1.69, 11.47, 147),
    'LSTM24': (59.38, 0.77, 1.59, 23.52, 1.61, 1.70, 11.47, 360),
    'GRU24': (62.93, 0.71, 1.47, 17.62, 1.85, 1.71, 11.47, 254),
    'LSTM30': (58.68, 0.82, 1.61, 23.61, 1.48, 1.70, 11.47, 502),
    'GRU30': (63.63, 0.79, 1.50, 17.80, 1.92, 1.70, 11.47, 422),
    'MPC24': (50.61, 1.18, 0.00, 54.77, 0.93, 1.86, 11.44, 0.01),
}
PAPER_COLUMNS = ('Temp viol. [%]', 'Day temp dev. [°C]', 'Night temp dev. [°C]',
                 'Hum viol. [%]', 'Hum mean dev. [%]', 'EPI [Hfl m-2]', 'Dry matter [g m-2]',
                 'Processing time [s]')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('what', choices=('table',), help="table: the paper's Table 5")
    parser.add_argument('--scenario', nargs='+', default=['paper-week', 'season-40'],
                        help='scenario names (config/scenarios) or files')
    parser.add_argument('--models', nargs='*', choices=NEURAL, default=list(NEURAL),
                        help='neural controller families (none: the MPC alone)')
    parser.add_argument('--horizons', type=int, nargs='+', default=list(HORIZONS),
                        help='horizons of the neural controllers [steps of 900 s]')
    parser.add_argument('--backend', choices=NETWORK_BACKENDS, default='casadi',
                        help='network back-end inside the NLP')
    parser.add_argument('--generated-code', action='store_true',
                        help="the MPCs' NLP functions compiled to C for IPOPT (one build per "
                             'controller and horizon on first use, then cached)')
    parser.add_argument('--days', type=float, default=None,
                        help="override every scenario's length [days] (quick looks)")
    parser.add_argument('--out', type=Path, default=Path('results') / 'table5',
                        help='output folder (default results/table5)')
    parser.add_argument('--no-figures', action='store_true', help='skip the PNG figures')
    add_executor_arguments(parser)


def main(args: argparse.Namespace) -> int:
    if any(h < 1 for h in args.horizons):
        raise ConfigError(f'horizons={args.horizons!r}: each must be >= 1')
    runs = list(BASELINES) + [(m, h) for m in args.models for h in args.horizons]
    scenarios = []
    for name in args.scenario:
        scenario = load_scenario(name)
        if args.days is not None:
            scenario = ScenarioConfig(**{**vars(scenario), 'days': args.days})
        scenarios.append(scenario)
    executor = executor_config(args)
    # Every (scenario, controller) run is a unit; runs whose folder is complete are read back.
    done: dict[tuple[str, str], tuple[Trajectory, Scores]] = {}
    todo: list[Unit[RunSpec]] = []
    for scenario in scenarios:
        weather = scenario.make_weather()
        for family, horizon in runs:
            spec = RunSpec(family, horizon, scenario.name, weather, args.backend,
                           args.generated_code)
            loaded = _load_run(args.out / scenario.name, spec)
            if loaded is not None:
                done[spec.key] = loaded
            else:
                todo.append(Unit(f'{spec.controller} on {scenario.name}', spec))
    failed: SweepError | None = None
    try:
        for spec, result in _execute(todo, executor):
            folder = args.out / spec.scenario / spec.controller
            folder.mkdir(parents=True, exist_ok=True)
            result.trajectory.write_csv(folder / 'trajectory.csv')
            write_scores_json(result.scores, folder / 'scores.json')
            (folder / 'run.json').write_text(json.dumps(spec.identity, indent=1) + '\n')
            done[spec.key] = (result.trajectory, result.scores)
    except SweepError as error:   # write the tables that are complete, then report the rest
        failed = error
    for scenario in scenarios:
        keys = [(scenario.name, controller_name(f, h)) for f, h in runs]
        if not all(key in done for key in keys):
            print(f'bench table {scenario.name}: not written, runs failed', file=sys.stderr)
            continue
        out = args.out / scenario.name
        trajectories = [done[key][0] for key in keys]
        rows = [done[key][1] for key in keys]
        text = table_markdown(scenario, rows)
        (out / 'table5.md').write_text(text)
        (out / 'table5.json').write_text(json.dumps(table_json(scenario, rows), indent=1) + '\n')
        written = ['table5.md', 'table5.json']
        if not args.no_figures:
            written += [p.name for p in write_family_figures(trajectories, out)]
        print(text)
        print(f'bench table {scenario.name}: wrote {", ".join(written)} to {out}/',
              file=sys.stderr)
    if failed is not None:
        raise failed
    return 0


@dataclass(frozen=True)
class RunSpec:
    """One row of one table: a controller on a scenario's weather."""

    family: str
    horizon: int
    scenario: str
    weather: Weather
    backend: str
    generated_code: bool = False

    @property
    def controller(self) -> str:
        return controller_name(self.family, self.horizon)

    @property
    def key(self) -> tuple[str, str]:
        return (self.scenario, self.controller)

    @property
    def identity(self) -> dict[str, object]:
        """What the run's result depends on (the README's rule for reading one back)."""
        w = self.weather
        return {**controller_identity(self.family, horizon=self.horizon, backend=self.backend,
                                      generated_code=self.generated_code),
                # The source's file name only: the same file read from another directory is
                # the same weather (its values' digest decides).
                'weather': {'source': Path(w.source).name,
                            'start': w.start.isoformat() if w.start else None,
                            'rows': len(w), 'step_s': w.step_s,
                            'sha256': hashlib.sha256(np.ascontiguousarray(w.d).tobytes())
                            .hexdigest()}}


@dataclass(frozen=True)
class RunResult:
    trajectory: Trajectory
    scores: Scores
    wall_s: float


def _load_run(out: Path, spec: RunSpec) -> tuple[Trajectory, Scores] | None:
    """A run read back when its folder holds its files and its run.json is this run's
    identity (the CSV carries no solve times or fallbacks, so the scores come from its
    scores.json); None, with a line on stderr saying why, where a kept run does not match."""
    folder = out / spec.controller
    if not ((folder / 'trajectory.csv').is_file() and (folder / 'scores.json').is_file()):
        return None
    kept = (json.loads((folder / 'run.json').read_text())
            if (folder / 'run.json').is_file() else None)
    if kept != spec.identity:
        why = ('it has no run.json' if kept is None else 'it was made with other ' + ', '.join(
            k for k in spec.identity if kept.get(k) != spec.identity[k]))
        print(f'bench table: rerunning {spec.controller} on {spec.scenario}: {why}',
              file=sys.stderr)
        return None
    return (Trajectory.read_csv(folder / 'trajectory.csv', controller=spec.controller,
                                scenario=scenario_name(spec.weather)),
            read_scores_json(folder / 'scores.json'))


def _simulate(spec: RunSpec, progress: Callable[[int], None] | None = None) -> RunResult:
    controller = make_controller(spec.family, horizon=spec.horizon, backend=spec.backend,
                                 weather=spec.weather, generated_code=spec.generated_code)
    t0 = time.perf_counter()
    trajectory = run_closed_loop(controller, spec.weather, forecast_steps=spec.horizon or 24,
                                 scenario=scenario_name(spec.weather), progress=progress)
    return RunResult(trajectory, score(trajectory), time.perf_counter() - t0)


def _run_unit(spec: RunSpec, shared: object) -> RunResult:
    """A sweep unit: one run, in a worker process or on a cluster."""
    return _simulate(spec)


def _execute(todo: list[Unit[RunSpec]],
             executor: ExecutorConfig) -> Iterator[tuple[RunSpec, RunResult]]:
    """The runs of `todo` as they finish. In this process (the default) one at a time with a
    bar of steps, stopping at the next step on Ctrl-C; otherwise as units of the executor, a bar
    of runs (their processing times then include sharing the cores)."""
    from tqdm import tqdm
    interval = 0.5 if sys.stderr.isatty() else 30.0
    if executor.kind == 'local' and executor.jobs <= 1:
        for unit in todo:
            spec = unit.args
            with tqdm(total=len(spec.weather), unit='step', desc=unit.name, file=sys.stderr,
                      mininterval=interval) as bar, Interruptible() as interrupt:
                def progress(k: int) -> None:
                    bar.update(1)
                    interrupt.check()
                result = _simulate(spec, progress)
            print(f'{unit.name}: {result.wall_s:.0f} s', file=sys.stderr)
            yield spec, result
        return
    with tqdm(total=len(todo), unit='run', file=sys.stderr, mininterval=interval) as bar:
        for unit, result in run_units(_run_unit, todo, executor):
            bar.set_postfix_str(f'{unit.name}: {result.wall_s:.0f} s')
            bar.update(1)
            yield unit.args, result


SHARE_COLUMNS = ("EPI of the oracle's [%]", "Gain over rule, of MPC24's [%]")


def epi_shares(rows: list[Scores]) -> dict[str, list[float]]:
    """Per row: its EPI as a share of the oracle's, and its gain over the thermostat as a share
    of MPC24's [%] (NaN where a baseline is missing)."""
    epi = {r.controller: r.epi_hfl_m2 for r in rows}
    oracle, mpc, rule = (epi.get(name, math.nan) for name in ('oracle', 'mpc24', 'rule'))
    return {'epi_share_of_oracle_pct': [100.0 * r.epi_hfl_m2 / oracle for r in rows],
            'gain_share_of_mpc24_pct': [100.0 * (r.epi_hfl_m2 - rule) / (mpc - rule)
                                        if mpc != rule else math.nan for r in rows]}


def table_markdown(scenario: ScenarioConfig, rows: list[Scores]) -> str:
    paper_head = '| Model | ' + ' | '.join(PAPER_COLUMNS) + ' |'
    paper_rule = '|---|' + '|'.join('---:' for _ in PAPER_COLUMNS) + '|'
    paper_rows = [f'| {name} | ' + ' | '.join(f'{v:g}' for v in values) + ' |'
                  for name, values in PAPER_TABLE5.items()]
    shares = epi_shares(rows)
    return '\n'.join([
        f'## Table 5 on {scenario.name}: {scenario.description or scenario_label(scenario)}',
        '',
        markdown_table(rows, label='Model', names=[r.controller.upper() for r in rows],
                       extra=[(title, values, '.1f') for title, values
                              in zip(SHARE_COLUMNS, shares.values())]),
        '',
        "## The paper's Table 5 (its own 7-day scenario, its machine)",
        '',
        paper_head, paper_rule, *paper_rows, ''])


def scenario_label(scenario: ScenarioConfig) -> str:
    return f'{scenario.weather}, {scenario.start} + {scenario.days:g} days'


def table_json(scenario: ScenarioConfig, rows: list[Scores]) -> dict[str, object]:
    def clean(data: Mapping[str, object]) -> dict[str, object]:
        return {k: (None if isinstance(v, float) and math.isnan(v) else v)
                for k, v in data.items()}
    shares = epi_shares(rows)
    return {'scenario': vars(scenario),
            'ours': [clean({**r.as_dict(), **{key: values[i] for key, values in shares.items()}})
                     for i, r in enumerate(rows)],
            'paper': {name: dict(zip(PAPER_COLUMNS, values))
                      for name, values in PAPER_TABLE5.items()}}


def write_family_figures(trajectories: list[Trajectory], out: Path) -> list[Path]:
    """table5_states.png, table5_controls.png, table5_weather.png: one column of panels per
    controller family (MPC, GRU, LSTM), every horizon of a family overlaid."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from greenhouse_ros.control.constraints import OutputBounds
    from greenhouse_ros.plant.names import axis_label, DISTURBANCE_NAMES, INPUT_NAMES, \
        OUTPUT_NAMES

    families: dict[str, list[Trajectory]] = {}
    for t in trajectories:
        family = t.controller.rstrip('0123456789') or t.controller
        families.setdefault('baselines' if family in ('oracle', 'mpc', 'rule') else family,
                            []).append(t)
    bounds = OutputBounds()
    paths = []
    for what, names, rows in (('states', OUTPUT_NAMES, 4), ('controls', INPUT_NAMES, 3)):
        fig, axes = plt.subplots(rows, len(families), figsize=(5 * len(families), 2.2 * rows),
                                 sharex=True, squeeze=False)
        for col, (family, members) in enumerate(families.items()):
            for t in members:
                days = np.arange(len(t)) * t.step_s / 86400.0
                series = t.y if what == 'states' else t.u
                for j in range(rows):
                    axes[j, col].plot(days, series[:, j], lw=0.8, label=t.controller)
            first = members[0]
            days = np.arange(len(first)) * first.step_s / 86400.0
            if what == 'states':
                low, high = bounds.temperature(first.d[:, 0])
                axes[2, col].fill_between(days, low, high, step='post', color='tab:orange',
                                          alpha=0.2, label='bounds')
                axes[3, col].axhline(bounds.rh_max_pct, color='tab:red', ls='--', lw=0.8)
                axes[1, col].axhline(bounds.co2_max_ppm, color='tab:red', ls='--', lw=0.8)
            axes[0, col].set_title(family.upper())
            axes[0, col].legend(fontsize=6, loc='upper left')
            axes[-1, col].set_xlabel('time [days]')
        for j, name in enumerate(names):
            axes[j, 0].set_ylabel(axis_label(name), fontsize=8)
        for ax in axes.ravel():
            ax.grid(alpha=0.3)
        fig.tight_layout()
        paths.append(out / f'table5_{what}.png')
        fig.savefig(paths[-1], dpi=100)
        plt.close(fig)
    first = trajectories[0]
    days = np.arange(len(first)) * first.step_s / 86400.0
    fig, axes = plt.subplots(4, 1, figsize=(10, 7), sharex=True)
    for j, (ax, name) in enumerate(zip(axes, DISTURBANCE_NAMES)):
        ax.plot(days, first.d[:, j], lw=0.8, color='tab:blue')
        ax.set_ylabel(axis_label(name), fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].set_title(f'Weather: {first.scenario}')
    axes[-1].set_xlabel('time [days]')
    fig.tight_layout()
    paths.append(out / 'table5_weather.png')
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    return paths
