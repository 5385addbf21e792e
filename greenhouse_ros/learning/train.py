"""Training and evaluation of the predictors (SPEC §4): windows, folds, fitting, scores.

Samples are windows of `window` consecutive rows of one episode (features u, y, d, scaled)
with the next row's y as target; a window never crosses an episode boundary. Folds are
contiguous blocks of the concatenated rows; a training window may not touch its fold's test
block (its rows and its target stay outside), and the scalers are fitted on training rows only.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
import math
import time
from typing import Callable

import numpy as np
from numpy.typing import NDArray
import torch

from greenhouse_ros.errors import require
from greenhouse_ros.learning.checkpoints import Predictor
from greenhouse_ros.learning.dataset import Episode, FEATURES, TARGETS
from greenhouse_ros.learning.networks import (Architecture, OUTDOOR_HUMIDITY_COLUMN,
                                              RecurrentPredictor, RH_COLUMN, TEMP_COLUMN)
from greenhouse_ros.learning.scaling import MinMaxScaler
from greenhouse_ros.weather.weather import NIGHT_RADIATION

Y_COLUMNS = [FEATURES.index(t) for t in TARGETS]


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings; `paper()` and `ours()` are the documented presets."""

    epochs: int = 15
    batch: int = 8
    lr: float = 3e-5
    """Adam learning rate."""
    lr_step_epochs: int = 5
    """StepLR: multiply the learning rate by lr_gamma every this many epochs."""
    lr_gamma: float = 0.5
    patience: int = 0
    """Early stopping: stop after this many epochs without a better validation loss (0: off)."""
    validation_fraction: float = 0.0
    """Last part of the training windows held out for early stopping."""
    seed: int = 0
    device: str = 'auto'
    """'auto' (CUDA when present), 'cpu' or 'cuda'."""
    max_train_windows: int = 0
    """Use at most this many training windows, evenly spread (0: all)."""
    standardize_change: bool = False
    """Residual networks: fit Architecture.change_scale (the standard deviation of each
    output's one-step change on the training windows) and measure the loss in those units."""
    output_weights: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    """Factor on each output's squared error (dry weight, CO2, temperature, humidity): more
    weight on dry weight asks for its small responses (e.g. to heating at night) to be right,
    which the economic objective sums over the horizon."""
    dry_weight_relative: bool = False
    """Residual networks: dry weight's change proportional to the crop
    (Architecture.dry_weight_relative, fitted on the training windows)."""
    vapour_head: bool = False
    """Residual networks: RH through the air's vapour density (Architecture.vapour_head)."""
    vapour_input: bool = False
    """The indoor-outdoor vapour density difference as one more input of every window row
    (Architecture.vapour_input, its scaling the feature scaler's)."""

    def __post_init__(self) -> None:
        require(self.epochs >= 1, 'epochs', self.epochs, '>= 1')
        require(self.batch >= 1, 'batch', self.batch, '>= 1')
        require(self.lr > 0, 'lr', self.lr, '> 0')
        require(0 <= self.validation_fraction < 0.5, 'validation_fraction',
                self.validation_fraction, 'in [0, 0.5)')
        require(len(self.output_weights) == 4 and all(w > 0 for w in self.output_weights),
                'output_weights', self.output_weights, 'four values > 0')

    @classmethod
    def paper(cls, **overrides: object) -> TrainConfig:
        """Adam 3e-5, StepLR, 15 epochs, MSE (SPEC §4)."""
        return cls(**{'epochs': 15, 'lr': 3e-5, **overrides})  # type: ignore[arg-type]

    @classmethod
    def ours(cls, **overrides: object) -> TrainConfig:
        """A larger learning rate with early stopping on a validation split."""
        return cls(**{'epochs': 30, 'lr': 2e-3, 'patience': 4, 'validation_fraction': 0.1,
                      **overrides})  # type: ignore[arg-type]


@dataclass
class Split:
    """Window indices (episode, t) of a fold's training and test parts."""

    train: NDArray[np.int64]
    test: NDArray[np.int64]
    test_rows: tuple[int, int]
    """[first, last) global row index of the test block."""


def episode_offsets(episodes: list[Episode]) -> NDArray[np.int64]:
    return np.cumsum([0] + [len(e.y) for e in episodes])


def windows(episodes: list[Episode], window: int) -> NDArray[np.int64]:
    """(n, 2) of (episode, t): rows t-window+1..t as input, row t+1 as target."""
    parts = [np.column_stack([np.full(len(e.y) - window, i), np.arange(window - 1,
                                                                       len(e.y) - 1)])
             for i, e in enumerate(episodes) if len(e.y) > window]
    return np.vstack(parts).astype(np.int64) if parts else np.zeros((0, 2), np.int64)


def fold_split(episodes: list[Episode], window: int, fold: int, folds: int = 10) -> Split:
    """Contiguous fold `fold` of `folds` as test; training windows never touch it."""
    require(0 <= fold < folds, 'fold', fold, f'in [0, {folds})')
    offsets = episode_offsets(episodes)
    total = int(offsets[-1])
    first, last = fold * total // folds, (fold + 1) * total // folds
    index = windows(episodes, window)
    start = offsets[index[:, 0]] + index[:, 1] - (window - 1)   # first row of the window
    end = offsets[index[:, 0]] + index[:, 1] + 1                 # target row
    in_test = (start >= first) & (end < last)
    touches = (end >= first) & (start < last)
    return Split(train=index[~touches], test=index[in_test], test_rows=(first, last))


def _rows(episodes: list[Episode], index: NDArray[np.int64], window: int
          ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Physical windows (n, window, 11), targets (n, 4) and the current y (n, 4)."""
    feats = [e.features() for e in episodes]
    x = np.stack([feats[e][t - window + 1:t + 1] for e, t in index]) if len(index) else \
        np.zeros((0, window, len(FEATURES)))
    target = np.stack([episodes[e].y[t + 1] for e, t in index]) if len(index) else \
        np.zeros((0, 4))
    current = x[:, -1, Y_COLUMNS] if len(index) else np.zeros((0, 4))
    return x, target, current


def fit_scalers(episodes: list[Episode], index: NDArray[np.int64], window: int
                ) -> tuple[MinMaxScaler, MinMaxScaler]:
    """Scalers from the rows the training windows use (inputs and targets) and nothing else."""
    used = [np.zeros(len(e.y), dtype=bool) for e in episodes]
    for e, t in index:
        used[e][t - window + 1:t + 2] = True
    data = np.vstack([e.features()[mask] for e, mask in zip(episodes, used) if mask.any()])
    features = MinMaxScaler.fit(data)
    # Targets are scaled as the same quantities among the inputs, so that a residual network
    # adds its change to the last input row.
    return features, MinMaxScaler(features.low[Y_COLUMNS], features.high[Y_COLUMNS])


def change_scale(episodes: list[Episode], index: NDArray[np.int64], window: int,
                 target_scaler: MinMaxScaler) -> tuple[float, ...]:
    """Standard deviation of each output's one-step change over the windows `index`, in the
    target scaler's units (floored at 1e-6 of the range: a constant output stays finite)."""
    _, target, current = _rows(episodes, index, window)
    change = target_scaler.transform(target) - target_scaler.transform(current)
    return tuple(float(max(v, 1e-6)) for v in np.std(change, axis=0))


def dry_weight_relative(episodes: list[Episode], index: NDArray[np.int64], window: int,
                        target_scaler: MinMaxScaler) -> tuple[float, float]:
    """Architecture.dry_weight_relative's (a, b) for the windows `index`: a + b * y0 is dry
    weight over a reference weight chosen so that the relative change, measured in the
    reference's units, spreads as far as the absolute one (its standard deviation equal), and
    change_scale and the loss weights keep their meaning."""
    _, target, current = _rows(episodes, index, window)
    change = (target_scaler.transform(target) - target_scaler.transform(current))[:, 0]
    dry_weight = current[:, 0]
    require(bool(np.all(dry_weight > 0)), 'dry weight', float(dry_weight.min()),
            '> 0 in every window (a relative change needs a crop)')
    reference = float(np.std(change)) / max(float(np.std(change / dry_weight)), 1e-300)
    low, span = target_scaler.low[0], target_scaler.high[0] - target_scaler.low[0]
    return float(low / reference), float(span / reference)


def vapour_head(target_scaler: MinMaxScaler) -> tuple[float, float, float, float]:
    """Architecture.vapour_head for a target scaler: its temperature's and RH's low and span."""
    low, span = target_scaler.low, target_scaler.high - target_scaler.low
    return float(low[2]), float(span[2]), float(low[3]), float(span[3])


def with_vapour_head(predictor: Predictor) -> Predictor:
    """`predictor` with Architecture.vapour_head and its weights kept: at
    networks.VAPOUR_REFERENCE_C and a held temperature it predicts as before; elsewhere its
    RH now also answers the predicted temperature, which the fine-tuning that follows has to
    take out of what it had learnt."""
    a = predictor.architecture
    require(a.residual, 'residual', a.residual, 'True for vapour_head')
    require(a.vapour_head is None, 'vapour_head', a.vapour_head, 'None (not converted yet)')
    model = RecurrentPredictor(replace(a, vapour_head=vapour_head(predictor.target_scaler)))
    model.load_state_dict(predictor.model.state_dict())
    return replace(predictor, model=model.eval())


def vapour_input(feature_scaler: MinMaxScaler) -> tuple[float, ...]:
    """Architecture.vapour_input for a feature scaler: its indoor temperature's, RH's and
    outdoor humidity's low and span."""
    low, span = feature_scaler.low, feature_scaler.high - feature_scaler.low
    return tuple(float(v) for c in (TEMP_COLUMN, RH_COLUMN, OUTDOOR_HUMIDITY_COLUMN)
                 for v in (low[c], span[c]))


def with_vapour_input(predictor: Predictor) -> Predictor:
    """`predictor` with Architecture.vapour_input, its weights kept and the first layer's
    weights of the new input zero: it predicts as before, and the fine-tuning that follows
    learns what the feature is worth."""
    a = predictor.architecture
    require(a.vapour_input is None, 'vapour_input', a.vapour_input, 'None (not converted yet)')
    model = RecurrentPredictor(replace(a, vapour_input=vapour_input(predictor.feature_scaler)))
    state = predictor.model.state_dict()
    for key in [k for k in state if k.startswith(f'{a.arch}.weight_ih_l0')]:
        state[key] = torch.cat([state[key], torch.zeros_like(state[key][:, :1])], dim=1)
    model.load_state_dict(state)
    return replace(predictor, model=model.eval())


def with_relative_dry_weight(predictor: Predictor, episodes: list[Episode],
                             index: NDArray[np.int64], max_windows: int = 100_000,
                             saturation_g_m2: float | None = None) -> Predictor:
    """`predictor` with Architecture.dry_weight_relative fitted on (at most `max_windows`,
    evenly spread, of) the windows `index` and its weights kept: at the reference weight it
    predicts as before, elsewhere the fine-tuning that follows has to learn the relative rate.
    `saturation_g_m2`: the crop factor saturates at that dry weight
    (Architecture.dry_weight_saturation); None: linear."""
    a = predictor.architecture
    require(a.residual, 'residual', a.residual, 'True for dry_weight_relative')
    if len(index) > max_windows:
        index = index[np.linspace(0, len(index) - 1, max_windows).round().astype(int)]
    relative = dry_weight_relative(episodes, index, a.window, predictor.target_scaler)
    saturation = None
    if saturation_g_m2 is not None:
        require(saturation_g_m2 > 0, 'saturation_g_m2', saturation_g_m2, '> 0 [g m-2]')
        span = predictor.target_scaler.high[0] - predictor.target_scaler.low[0]
        saturation = float(span / relative[1]) / saturation_g_m2   # reference / saturation
    architecture = replace(a, dry_weight_relative=relative, dry_weight_saturation=saturation)
    model = RecurrentPredictor(architecture)
    model.load_state_dict(predictor.model.state_dict())
    return replace(predictor, model=model.eval())


@dataclass
class Evaluation:
    """One-step-ahead errors on a set of windows."""

    mse_scaled: float
    rmse_scaled: float
    rmse_physical: list[float]
    """Per output [g m-2, ppm, °C, %]."""
    persistence_rmse_scaled: float
    persistence_rmse_physical: list[float]
    samples: int

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def evaluate(predictor: Predictor, episodes: list[Episode], index: NDArray[np.int64]
             ) -> Evaluation:
    window = predictor.architecture.window
    x, target, current = _rows(episodes, index, window)
    predicted = predictor.predict(x)
    scale = predictor.target_scaler
    z_err = scale.transform(predicted) - scale.transform(target)
    p_err = scale.transform(current) - scale.transform(target)
    mse = float(np.mean(z_err ** 2))
    return Evaluation(
        mse_scaled=mse, rmse_scaled=math.sqrt(mse),
        rmse_physical=np.sqrt(np.mean((predicted - target) ** 2, axis=0)).tolist(),
        persistence_rmse_scaled=float(np.sqrt(np.mean(p_err ** 2))),
        persistence_rmse_physical=np.sqrt(np.mean((current - target) ** 2, axis=0)).tolist(),
        samples=len(index))


CROP_STAGES_G_M2 = ((0.0, 60.0), (60.0, 150.0), (150.0, math.inf))
"""Dry-weight bands [g m-2] of `growth_by_stage`: the young crop first."""
RADIATION_COLUMN = FEATURES.index('d_rad')


def growth_by_stage(predicted: NDArray[np.float64], target: NDArray[np.float64],
                    current: NDArray[np.float64], radiation_w_m2: NDArray[np.float64],
                    stages: tuple[tuple[float, float], ...] = CROP_STAGES_G_M2
                    ) -> list[dict[str, float | str | int | None]]:
    """One step ahead, dry weight's change by crop stage and by day and night (radiation
    below NIGHT_RADIATION, the night of the scores and the MPC's bounds): per band the
    windows, the mean true and predicted change [g m-2 per 900 s], their ratio (`share`: the
    part of the growth, or of the night's loss, the network predicts) and the RMSE beside
    persistence's. Arrays (n, 4) of y [g m-2, ...] and (n,) of radiation; a band
    without windows is left out; the last band's open upper end and a share of no change are
    None (JSON has no infinity). The RMSE over all windows hides a bias of the young crop,
    whose changes are the smallest and whose growth the MPC buys first."""
    true_change = target[:, 0] - current[:, 0]
    error = predicted[:, 0] - target[:, 0]
    rows: list[dict[str, float | str | int | None]] = []
    night = radiation_w_m2 < NIGHT_RADIATION
    for period, in_period in (('day', ~night), ('night', night)):
        for low, high in stages:
            band = in_period & (current[:, 0] >= low) & (current[:, 0] < high)
            if not band.any():
                continue
            mean_true = float(np.mean(true_change[band]))
            mean_predicted = float(np.mean(predicted[band, 0] - current[band, 0]))
            rows.append({
                'period': period, 'low_g_m2': low,
                'high_g_m2': high if math.isfinite(high) else None,
                'windows': int(band.sum()), 'true_change': mean_true,
                'predicted_change': mean_predicted,
                'share': mean_predicted / mean_true if mean_true != 0 else None,
                'rmse': float(np.sqrt(np.mean(error[band] ** 2))),
                'persistence_rmse': float(np.sqrt(np.mean(true_change[band] ** 2)))})
    return rows


def growth_by_stage_markdown(rows: list[dict[str, float | str | int | None]]) -> str:
    """`growth_by_stage` as a Markdown table."""
    lines = ['| period | dry weight [g m-2] | windows | true change | predicted | share | '
             'RMSE \\| persistence |', '|---|---|---:|---:|---:|---:|---:|']
    for r in rows:
        high = '' if r['high_g_m2'] is None else f"{r['high_g_m2']:g}"
        share = '–' if r['share'] is None else f"{r['share']:.0%}"
        lines.append(f"| {r['period']} | {r['low_g_m2']:g}-{high} | {r['windows']} | "
                     f"{r['true_change']:.4f} | {r['predicted_change']:.4f} | "
                     f"{share} | {r['rmse']:.4f} \\| "
                     f"{r['persistence_rmse']:.4f} |")
    return '\n'.join(lines)


def evaluate_growth_by_stage(predictor: Predictor, episodes: list[Episode],
                             index: NDArray[np.int64]
                             ) -> list[dict[str, float | str | int | None]]:
    """`growth_by_stage` of `predictor` on the windows `index`."""
    x, target, current = _rows(episodes, index, predictor.architecture.window)
    return growth_by_stage(predictor.predict(x), target, current, x[:, -1, RADIATION_COLUMN])


@dataclass
class History:
    train_loss: list[float] = field(default_factory=list)
    validation_loss: list[float] = field(default_factory=list)
    best_epoch: int = 0
    seconds: float = 0.0


def _device(name: str) -> torch.device:
    if name == 'auto':
        return torch.device('cuda' if torch.cuda.is_available() else 'cpu')
    return torch.device(name)


def train(episodes: list[Episode], index: NDArray[np.int64], architecture: Architecture,
          config: TrainConfig, *, progress: Callable[[int, int, float], None] | None = None
          ) -> tuple[Predictor, History]:
    """Fit a predictor on the windows `index`; deterministic for a given seed on CPU.

    progress(epoch, batches_done, running_loss) is called after every 50 batches and at the
    end of each epoch.
    """
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    if config.max_train_windows and len(index) > config.max_train_windows:
        keep = np.linspace(0, len(index) - 1, config.max_train_windows).round().astype(int)
        index = index[keep]
    n_val = int(round(len(index) * config.validation_fraction))
    train_index, val_index = index[:len(index) - n_val], index[len(index) - n_val:]
    feature_scaler, target_scaler = fit_scalers(episodes, train_index, architecture.window)
    if config.standardize_change and architecture.residual and architecture.change_scale is None:
        architecture = replace(architecture, change_scale=change_scale(
            episodes, train_index, architecture.window, target_scaler))
    require(architecture.residual or not config.dry_weight_relative, 'dry_weight_relative',
            config.dry_weight_relative, 'False for a network that is not residual')
    if config.dry_weight_relative and architecture.dry_weight_relative is None:
        architecture = replace(architecture, dry_weight_relative=dry_weight_relative(
            episodes, train_index, architecture.window, target_scaler))
    require(architecture.residual or not config.vapour_head, 'vapour_head',
            config.vapour_head, 'False for a network that is not residual')
    if config.vapour_head and architecture.vapour_head is None:
        architecture = replace(architecture, vapour_head=vapour_head(target_scaler))
    if config.vapour_input and architecture.vapour_input is None:
        architecture = replace(architecture, vapour_input=vapour_input(feature_scaler))
    device = _device(config.device)

    def tensors(idx: NDArray[np.int64]) -> tuple[torch.Tensor, torch.Tensor]:
        x, target, _ = _rows(episodes, idx, architecture.window)
        return (torch.as_tensor(feature_scaler.transform(x), dtype=torch.float32),
                torch.as_tensor(target_scaler.transform(target), dtype=torch.float32))

    x_train, y_train = tensors(train_index)
    x_val, y_val = tensors(val_index)
    model = RecurrentPredictor(architecture).to(device)
    optimiser = torch.optim.Adam(model.parameters(), lr=config.lr)
    scheduler = torch.optim.lr_scheduler.StepLR(optimiser, step_size=config.lr_step_epochs,
                                                gamma=config.lr_gamma)
    # Mean squared error, per output in units of its change_scale when there is one, times
    # the output's weight.
    weight = torch.ones(architecture.n_outputs) if architecture.change_scale is None else \
        torch.tensor(architecture.change_scale, dtype=torch.float32) ** -2
    weight = (weight * torch.tensor(config.output_weights, dtype=torch.float32)).to(device)

    def loss_fn(predicted: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        return torch.mean((predicted - target) ** 2 * weight)

    history, best, best_state, stale = History(), math.inf, None, 0
    t0 = time.perf_counter()
    for epoch in range(config.epochs):
        model.train()
        order = rng.permutation(len(x_train))
        total, count = 0.0, 0
        for b, first in enumerate(range(0, len(order), config.batch)):
            batch = order[first:first + config.batch]
            xb, yb = x_train[batch].to(device), y_train[batch].to(device)
            optimiser.zero_grad()
            loss = loss_fn(model(xb), yb)
            loss.backward()
            optimiser.step()
            total += float(loss.detach()) * len(batch)
            count += len(batch)
            if progress is not None and b % 50 == 49:
                progress(epoch, b + 1, total / count)
        scheduler.step()
        history.train_loss.append(total / max(count, 1))
        if len(x_val):
            model.eval()
            with torch.no_grad():
                val = float(loss_fn(model(x_val.to(device)), y_val.to(device)))
            history.validation_loss.append(val)
            if val < best:
                best, stale, history.best_epoch = val, 0, epoch
                best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
            else:
                stale += 1
            if config.patience and stale >= config.patience:
                break
        else:
            history.best_epoch = epoch
        if progress is not None:
            progress(epoch, -1, history.train_loss[-1])
    if best_state is not None:
        model.load_state_dict(best_state)
    history.seconds = time.perf_counter() - t0
    model = model.to('cpu').eval()
    return Predictor(model, feature_scaler, target_scaler), history


def rollout_rmse(predictor: Predictor, episodes: list[Episode], index: NDArray[np.int64],
                 horizon: int = 24) -> NDArray[np.float64]:
    """Autoregressive error: RMSE per output (4,) of y(t+horizon) predicted from windows
    ending at t, each predicted y fed back with the recorded u and d."""
    window = predictor.architecture.window
    feats = [e.features() for e in episodes]
    usable = np.array([(e, t) for e, t in index if t + horizon < len(feats[e])], dtype=np.int64)
    if not len(usable):
        return np.full(4, np.nan)
    current = np.stack([feats[e][t - window + 1:t + 1] for e, t in usable])
    for h in range(1, horizon + 1):
        y_next = predictor.predict(current)
        row = np.stack([feats[e][t + h] for e, t in usable]).copy()
        row[:, Y_COLUMNS] = y_next
        current = np.concatenate([current[:, 1:], row[:, None, :]], axis=1)
    truth = np.stack([episodes[e].y[t + horizon] for e, t in usable])
    return np.sqrt(np.mean((current[:, -1, Y_COLUMNS] - truth) ** 2, axis=0))
