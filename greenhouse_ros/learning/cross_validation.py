"""10-fold cross-validation over the paper's grid (SPEC §4), its tables and figures.

Each (arch, window, batch, fold) cell trains one predictor on the fold's training windows and
scores it on the fold's test windows beside the persistence baseline y(t+1) = y(t). Results
go to results.csv one row per cell as soon as it finishes, so a run resumes where it stopped.
Table 3: MSE and RMSE (scaled outputs, as the paper) mean ± std over folds, RMSE per output in
physical units; Table 4: GRU vs LSTM t-tests per (window, batch); Figure 3: box plots of RMSE;
Figure 4: RMSE against the fraction of training data used.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, replace
import itertools
import math
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

import numpy as np

from greenhouse_ros.learning.dataset import Episode, load_dataset
from greenhouse_ros.learning.networks import Architecture
from greenhouse_ros.learning.train import evaluate, fold_split, train, TrainConfig
from greenhouse_ros.sweeps import ExecutorConfig, run_units, Unit

PAPER_GRID = {'arch': ('gru', 'lstm'), 'window': (6, 12, 18, 24), 'batch': (8, 16, 32)}
Row = dict[str, Any]

COLUMNS = ('arch', 'window', 'batch', 'fold', 'mse', 'rmse', 'persistence_rmse',
           'rmse_dw_g_m2', 'rmse_co2_ppm', 'rmse_temp_c', 'rmse_rh_pct', 'train_windows',
           'test_windows', 'epochs', 'seconds')


@dataclass(frozen=True)
class Cell:
    arch: str
    window: int
    batch: int
    fold: int

    @property
    def key(self) -> tuple[str, int, int, int]:
        return (self.arch, self.window, self.batch, self.fold)


def grid(archs: Iterable[str], windows_: Iterable[int], batches: Iterable[int],
         folds: Iterable[int]) -> list[Cell]:
    return [Cell(a, w, b, f) for a, w, b, f in itertools.product(archs, windows_, batches, folds)]


def run_cell(cell: Cell, episodes: list[Episode], config: TrainConfig, folds: int,
             residual: bool = True, max_test_windows: int = 0) -> Row:
    """Train and score one cell (one torch thread: a cell per core)."""
    import torch
    torch.set_num_threads(1)
    split = fold_split(episodes, cell.window, cell.fold, folds)
    architecture = Architecture(arch=cell.arch, window=cell.window, residual=residual)
    predictor, history = train(episodes, split.train, architecture,
                               replace(config, batch=cell.batch, seed=config.seed + cell.fold))
    test = split.test
    if max_test_windows and len(test) > max_test_windows:   # evenly spread over the fold
        test = test[np.linspace(0, len(test) - 1, max_test_windows).round().astype(int)]
    result = evaluate(predictor, episodes, test)
    return {'arch': cell.arch, 'window': cell.window, 'batch': cell.batch, 'fold': cell.fold,
            'mse': result.mse_scaled, 'rmse': result.rmse_scaled,
            'persistence_rmse': result.persistence_rmse_scaled,
            **dict(zip(COLUMNS[7:11], result.rmse_physical)),
            'train_windows': min(len(split.train), config.max_train_windows or len(split.train)),
            'test_windows': result.samples, 'epochs': len(history.train_loss),
            'seconds': history.seconds}


def _cell_unit(args: tuple[Cell, TrainConfig, int, bool, int], episodes: list[Episode]) -> Row:
    """A sweep unit: one cell, on the dataset the driver loaded and shared."""
    cell, config, folds, residual, max_test_windows = args
    return run_cell(cell, episodes, config, folds, residual, max_test_windows)


def _drop_partial_row(path: Path) -> None:
    """A run killed while appending leaves a last line without its newline: that cell is not
    done, so its half row goes and the cell runs again."""
    if not path.exists():
        return
    data = path.read_bytes()
    if data and not data.endswith(b'\n'):
        path.write_bytes(data[:data.rfind(b'\n') + 1])


def read_results(path: Path) -> list[Row]:
    if not path.exists():
        return []
    with path.open(newline='') as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        for key in ('window', 'batch', 'fold', 'train_windows', 'test_windows', 'epochs'):
            row[key] = int(row[key])
        for key in COLUMNS[4:11] + ('seconds',):
            row[key] = float(row[key])
    return rows


def cross_validate(data: str | Path, cells: list[Cell], out: str | Path, config: TrainConfig, *,
                   folds: int = 10, jobs: int = 1, executor: ExecutorConfig | None = None,
                   residual: bool = True, max_test_windows: int = 0,
                   progress: Callable[[Row], None] | None = None
                   ) -> list[Row]:
    """Run every cell not yet in out/results.csv, each a unit of `executor` (default: `jobs`
    local processes); returns all rows. This process appends each row as its cell finishes,
    so an interrupted run resumes; a failed cell does not stop the others (SweepError names it
    once the rest are written)."""
    executor = executor or ExecutorConfig(jobs=jobs)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / 'results.csv'
    _drop_partial_row(path)
    done = {(r['arch'], r['window'], r['batch'], r['fold']) for r in read_results(path)}
    todo = [c for c in cells if c.key not in done]
    if not todo:
        return read_results(path)
    episodes = load_dataset(data)
    new_file = not path.exists()
    with path.open('a', newline='') as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        if new_file:
            writer.writeheader()
        units = [Unit(f'cell {c.arch} window {c.window} batch {c.batch} fold {c.fold}',
                      (c, config, folds, residual, max_test_windows)) for c in todo]
        for _, row in run_units(_cell_unit, units, executor, shared=episodes):
            writer.writerow(row)
            f.flush()
            if progress is not None:
                progress(row)
    return read_results(path)


def _mean_std(values: list[float]) -> tuple[float, float]:
    a = np.asarray(values, dtype=float)
    return float(a.mean()), float(a.std(ddof=1)) if a.size > 1 else 0.0


def table3(rows: list[Row]) -> str:
    """Markdown: per configuration, scaled MSE/RMSE mean ± std and physical RMSE means."""
    lines = ['| Model | BS | WS | folds | MSE | RMSE | persistence RMSE | RMSE dry weight '
             '[g m-2] | RMSE CO2 [ppm] | RMSE temp. [°C] | RMSE RH [%] |',
             '|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|']
    for (arch, batch, window), group in _groups(rows, ('arch', 'batch', 'window')):
        mse, mse_sd = _mean_std([r['mse'] for r in group])
        rmse, rmse_sd = _mean_std([r['rmse'] for r in group])
        pers, pers_sd = _mean_std([r['persistence_rmse'] for r in group])
        physical = [np.mean([r[c] for r in group]) for c in COLUMNS[7:11]]
        lines.append(f'| {arch.upper()} | {batch} | {window} | {len(group)} | '
                     f'{mse:.5f} ± {mse_sd:.5f} | {rmse:.5f} ± {rmse_sd:.5f} | '
                     f'{pers:.5f} ± {pers_sd:.5f} | '
                     + ' | '.join(f'{v:.3f}' for v in physical) + ' |')
    return '\n'.join(lines)


def table4(rows: list[Row]) -> str:
    """Markdown: Welch's and Student's t-test of RMSE, GRU vs LSTM, per (batch, window)."""
    from scipy import stats
    lines = ['| BS | WS | folds | mean RMSE GRU − LSTM | Welch t (df) | p | Student t (df) | p |',
             '|---:|---:|---:|---:|---:|---:|---:|---:|']
    by = {k: g for k, g in _groups(rows, ('arch', 'batch', 'window'))}
    for batch, window in sorted({(r['batch'], r['window']) for r in rows}):
        gru = [r['rmse'] for r in by.get(('gru', batch, window), [])]
        lstm = [r['rmse'] for r in by.get(('lstm', batch, window), [])]
        if len(gru) < 2 or len(lstm) < 2:
            continue
        welch = stats.ttest_ind(gru, lstm, equal_var=False)
        student = stats.ttest_ind(gru, lstm, equal_var=True)
        v1, v2, n1, n2 = np.var(gru, ddof=1), np.var(lstm, ddof=1), len(gru), len(lstm)
        df_welch = (v1 / n1 + v2 / n2) ** 2 / ((v1 / n1) ** 2 / (n1 - 1)
                                               + (v2 / n2) ** 2 / (n2 - 1)) if v1 + v2 else 0
        lines.append(f'| {batch} | {window} | {min(n1, n2)} | {np.mean(gru) - np.mean(lstm):+.5f}'
                     f' | {welch.statistic:.3f} ({df_welch:.1f}) | {welch.pvalue:.3g} | '
                     f'{student.statistic:.3f} ({n1 + n2 - 2}) | {student.pvalue:.3g} |')
    return '\n'.join(lines)


def _groups(rows: list[Row], keys: tuple[str, ...]) -> Iterator[tuple[tuple, list[Row]]]:
    ordered = sorted(rows, key=lambda r: tuple(r[k] for k in keys))
    for key, group in itertools.groupby(ordered, key=lambda r: tuple(r[k] for k in keys)):
        yield key, list(group)


def box_plots(rows: list[Row], path: Path) -> Path:
    """Figure 3: RMSE over folds per configuration, GRU beside LSTM."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    configs = sorted({(r['batch'], r['window']) for r in rows})
    fig, ax = plt.subplots(figsize=(max(6, 1.1 * len(configs)), 4.5))
    for offset, arch, color in ((-0.2, 'gru', 'tab:green'), (0.2, 'lstm', 'tab:purple')):
        data = [[r['rmse'] for r in rows if (r['arch'], r['batch'], r['window']) ==
                 (arch, b, w)] for b, w in configs]
        positions = [i + offset for i in range(len(configs))]
        present = [(p, d) for p, d in zip(positions, data) if d]
        if present:
            box = ax.boxplot([d for _, d in present], positions=[p for p, _ in present],
                             widths=0.35, patch_artist=True)
            for patch in box['boxes']:
                patch.set_facecolor(color)
                patch.set_alpha(0.5)
            ax.plot([], [], color=color, lw=6, alpha=0.5, label=arch.upper())
    ax.set_xticks(range(len(configs)), [f'BS {b}\nWS {w}' for b, w in configs], fontsize=8)
    ax.set_ylabel('RMSE (scaled outputs)')
    ax.set_title('Cross-validation RMSE over folds')
    ax.legend()
    ax.grid(alpha=0.3, axis='y')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _curve_unit(args: tuple[str, int, int, float, TrainConfig, int, int, bool],
                episodes: list[Episode]) -> float:
    """A sweep unit: one point of the learning curve, its test RMSE."""
    import torch
    torch.set_num_threads(1)
    arch, window, batch, fraction, config, fold, folds, residual = args
    split = fold_split(episodes, window, fold, folds)
    n = max(1, int(round(fraction * len(split.train))))
    # The first n windows: the data a grower would have after that share of the time.
    predictor, _ = train(episodes, split.train[:n],
                         Architecture(arch=arch, window=window, residual=residual),
                         replace(config, batch=batch, max_train_windows=0))
    return evaluate(predictor, episodes, split.test).rmse_scaled


def learning_curve(data: str | Path, arch_windows: list[tuple[str, int]], batch: int,
                   config: TrainConfig, fractions: Iterable[float], path: Path, *, fold: int = 0,
                   folds: int = 10, residual: bool = True,
                   executor: ExecutorConfig | None = None,
                   progress: Callable[[str], None] | None = None) -> Path:
    """Figure 4: test RMSE against the fraction of the fold's training windows used; each
    point a unit of `executor` (default: this process)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    episodes = load_dataset(data)
    fractions = list(fractions)
    units = [Unit(f'curve {arch}{window} {100 * fraction:.0f} %',
                  (arch, window, batch, fraction, config, fold, folds, residual))
             for arch, window in arch_windows for fraction in fractions]
    rmse: dict[tuple[str, int, float], float] = {}
    for unit, value in run_units(_curve_unit, units, executor or ExecutorConfig(),
                                 shared=episodes):
        arch, window, _, fraction = unit.args[:4]
        rmse[(arch, window, fraction)] = value
        if progress is not None:
            progress(f'{unit.name[6:]}: RMSE {value:.4f}')
    fig, ax = plt.subplots(figsize=(7, 4.5))
    rows = []
    for arch, window in arch_windows:
        ys = [rmse[(arch, window, fraction)] for fraction in fractions]
        rows += [(arch, window, fraction, y) for fraction, y in zip(fractions, ys)]
        ax.plot([100 * f for f in fractions], ys, marker='o',
                label=f'{arch.upper()} (WS {window}, BS {batch})')
    ax.set_xlabel('training data used [%]')
    ax.set_ylabel('test RMSE (scaled outputs)')
    ax.set_title(f'Learning curve (fold {fold})')
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    with path.with_suffix('.csv').open('w', newline='') as f:
        writer = csv.writer(f)
        writer.writerow(['arch', 'window', 'fraction', 'rmse'])
        writer.writerows(rows)
    return path


def best(rows: list[Row], arch: str) -> tuple[int, int, float]:
    """(batch, window, mean RMSE) of the best configuration of `arch`."""
    scored = [((b, w), np.mean([r['rmse'] for r in g]))
              for (a, b, w), g in _groups(rows, ('arch', 'batch', 'window')) if a == arch]
    (b, w), rmse = min(scored, key=lambda s: s[1])
    return int(b), int(w), float(rmse) if not math.isnan(rmse) else rmse
