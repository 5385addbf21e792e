"""The Jacobian phase: one step ahead, with the plant's exact one-step derivative as a label.

The neural MPC's QP sees the network through its derivative alone: how y(t+1) moves with each
planned u and predicted y of the window. The one-step and roll-out losses fit values, and leave
that derivative wrong where the data cannot tell (the shipped networks put most of an input's
effect on the window's older rows, where the plant has none, and get dry weight's derivative
by the inputs wrong by 2-4 times its size: `bench/bench_jacobian_fidelity.py`). This phase fits
both at once on windows of the training part: the one-step error in units of each output's
change scale, plus `weight` times the Jacobian term of `rollout_training` (the last row's
derivative against `learning.jacobians`, zero on the older rows, each entry over the size of
its true value). One Jacobian costs one backward pass per output, so many windows are cheap
beside the roll-out's 24 stages.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import time
from typing import Callable

import numpy as np
from numpy.typing import NDArray
import torch

from greenhouse_ros.errors import require
from greenhouse_ros.learning.checkpoints import Predictor
from greenhouse_ros.learning.dataset import Episode
from greenhouse_ros.learning.jacobians import plant_labels
from greenhouse_ros.learning.networks import RecurrentPredictor
from greenhouse_ros.learning.rollout_training import (DRY_WEIGHT_COLUMN, jacobian_error,
                                                      jacobian_scales, network_jacobian,
                                                      rarer_sign, Y_COLUMNS,
                                                      young_crop_weights)
from greenhouse_ros.learning.train import _device, _rows


@dataclass(frozen=True)
class JacobianConfig:
    """Settings of the Jacobian phase."""

    steps: int = 3000
    """Optimiser steps."""
    batch: int = 128
    """Windows per step."""
    lr: float = 1e-3
    """Adam's first learning rate, annealed to zero along a cosine over `steps`."""
    weight: float = 1.0
    """Weight of the Jacobian term beside the one-step error."""
    output_weights: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    """Weights of each output's one-step error (dry weight, CO2, temperature, RH)."""
    young_crop_weight: float = 1.0
    """Factor on the one-step error of windows that end with a young crop (dry weight below
    `young_crop_below`). The Jacobian term forbids the older rows that the one-step fit used to
    tell a young crop's growth, and the few young windows lose it (1: off)."""
    young_crop_below: float = 10.0
    """Dry weight [g m-2] below which a crop counts as young."""
    rarer_sign_weight: float = 1.0
    """Factor on the Jacobian term of each entry at the windows where the plant's derivative
    has its rarer sign (`rollout_training.rarer_sign`, over the drawn windows): RH by
    ventilation rises on a sixth of them, and a squared error in units of the entry's RMS lets
    the network keep the usual sign there. At 5 on the GRU default's first command it turned
    RH's sign by temperature and not by ventilation (MODEL_CARD). 1: off."""
    windows: int = 60_000
    """Training windows drawn once (without replacement where there are enough)."""
    validation_fraction: float = 0.05
    """Part of the drawn windows held out to report the terms."""
    gradient_clip: float = 1.0
    seed: int = 0
    device: str = 'auto'
    threads: int = 0
    """torch threads (0: torch's default)."""

    def __post_init__(self) -> None:
        require(self.steps >= 1, 'steps', self.steps, '>= 1')
        require(self.batch >= 1, 'batch', self.batch, '>= 1')
        require(self.lr > 0, 'lr', self.lr, '> 0')
        require(self.weight >= 0, 'weight', self.weight, '>= 0')
        require(len(self.output_weights) == 4 and min(self.output_weights) >= 0
                and max(self.output_weights) > 0, 'output_weights', self.output_weights,
                'four weights >= 0, not all zero')
        require(self.young_crop_weight > 0, 'young_crop_weight', self.young_crop_weight, '> 0')
        require(self.young_crop_below > 0, 'young_crop_below', self.young_crop_below, '> 0')
        require(self.rarer_sign_weight > 0, 'rarer_sign_weight', self.rarer_sign_weight, '> 0')
        require(self.windows >= 2, 'windows', self.windows, '>= 2')
        require(0 < self.validation_fraction < 0.5, 'validation_fraction',
                self.validation_fraction, 'in (0, 0.5)')


@dataclass
class JacobianHistory:
    step: list[int] = field(default_factory=list)
    """Where the validation terms were taken (every tenth of the steps)."""
    validation_one_step: list[float] = field(default_factory=list)
    validation_jacobian: list[float] = field(default_factory=list)
    seconds: float = 0.0


class LabelledWindows:
    """Scaled windows (n, L, 11), their scaled targets y(t+1) (n, 4), the plant's scaled
    one-step Jacobians (n, 4, 7) and the last dry weight [g m-2] (n,), for windows `index`
    ((episode, t): the window ends at t)."""

    def __init__(self, predictor: Predictor, episodes: list[Episode],
                 index: NDArray[np.int64]):
        raw, target, _ = _rows(episodes, index, predictor.architecture.window)
        fs, ts = predictor.feature_scaler, predictor.target_scaler

        def tensor(a: NDArray[np.float64]) -> torch.Tensor:
            return torch.as_tensor(a, dtype=torch.float32)
        self.x = tensor(fs.transform(raw))
        self.y = tensor(ts.transform(target))
        self.jacobian = tensor(plant_labels(raw[:, -1], fs, ts))
        self.dry_weight = tensor(raw[:, -1, DRY_WEIGHT_COLUMN])

    def __len__(self) -> int:
        return int(self.x.shape[0])


def phase_terms(model: RecurrentPredictor, data: LabelledWindows, batch: torch.Tensor,
                change: torch.Tensor, scale: torch.Tensor, *, create_graph: bool,
                output_weights: torch.Tensor | None = None,
                window_weights: torch.Tensor | None = None,
                entry_weights: torch.Tensor | None = None
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """(one-step error, Jacobian term) on the windows `batch`: the mean squared one-step
    error in units of `change` (4,), each output's times `output_weights` (4,; none: ones)
    and each window's times `window_weights` (n,: of all the data's windows; none: ones),
    and the mean over outputs and columns of the squared Jacobian error summed over the
    window's rows, over `scale` (4, 7), each window's entry times `entry_weights` (n, 4, 7;
    none: ones)."""
    x = data.x[batch]
    squared = ((model(x) - data.y[batch]) / change) ** 2
    if output_weights is not None:
        squared = squared * output_weights
    if window_weights is not None:
        squared = squared * window_weights[batch][:, None]
    one_step = torch.mean(squared)
    with torch.enable_grad():
        net = network_jacobian(model, x, create_graph=create_graph)
    squared_jacobian = jacobian_error(net, data.jacobian[batch], scale).pow(2).sum(dim=2)
    if entry_weights is not None:
        squared_jacobian = squared_jacobian * entry_weights[batch]
    return one_step, torch.mean(squared_jacobian)


def train_jacobian(predictor: Predictor, episodes: list[Episode], index: NDArray[np.int64],
                   config: JacobianConfig, *,
                   progress: Callable[[int, float, float], None] | None = None
                   ) -> tuple[Predictor, JacobianHistory]:
    """Fine-tune `predictor` (a copy; scalers and architecture kept) on the training windows
    `index` with the Jacobian phase's loss (the one-step error in units of the architecture's
    change scale, or of the one-step change's standard deviation in the windows without one).
    progress(step, one_step, jacobian) every 25 steps (running means)."""
    torch.manual_seed(config.seed)
    if config.threads:
        torch.set_num_threads(config.threads)
    rng = np.random.default_rng(config.seed)
    device = _device(config.device)
    require(len(index) >= 2, 'windows', len(index), '>= 2 training windows')
    drawn = index[np.sort(rng.choice(len(index), min(config.windows, len(index)),
                                     replace=False))]
    order = rng.permutation(len(drawn))
    n_val = max(1, int(round(len(drawn) * config.validation_fraction)))
    data = LabelledWindows(predictor, episodes, drawn[np.sort(order[n_val:])])
    val = LabelledWindows(predictor, episodes, drawn[np.sort(order[:n_val])])
    if predictor.architecture.change_scale is not None:
        change = torch.tensor(predictor.architecture.change_scale, dtype=torch.float32)
    else:   # the one-step change's own size in these windows (scaled units)
        change = torch.std(data.y - data.x[:, -1, Y_COLUMNS], dim=0).clamp_min(1e-9)
    scale = torch.as_tensor(jacobian_scales(data.jacobian.double().numpy()),
                            dtype=torch.float32)
    model = RecurrentPredictor(predictor.architecture)
    model.load_state_dict(predictor.model.state_dict())
    model = model.to(device).eval()   # no dropout: the MPC's network has none
    for tensors in (data, val):
        tensors.x, tensors.y, tensors.jacobian = (t.to(device) for t in
                                                  (tensors.x, tensors.y, tensors.jacobian))
    change, scale = change.to(device), scale.to(device)
    weights = torch.tensor(config.output_weights, dtype=torch.float32, device=device)
    data_young, val_young = (young_crop_weights(t.dry_weight, config.young_crop_below,
                                                config.young_crop_weight).to(device)
                             for t in (data, val))
    data_entries = val_entries = None
    if config.rarer_sign_weight != 1.0:   # which sign is rarer: the training windows say
        truth = data.jacobian.double().cpu().numpy()
        data_entries, val_entries = (torch.as_tensor(np.where(
            rarer_sign(t.jacobian.double().cpu().numpy(), scale.double().cpu().numpy(),
                       reference=truth), config.rarer_sign_weight, 1.0),
            dtype=torch.float32, device=device) for t in (data, val))
    optimiser = torch.optim.Adam(model.parameters(), lr=config.lr)
    scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, config.steps)
    history = JacobianHistory()
    every = max(1, config.steps // 10)
    running: list[float] | None = None
    t0 = time.perf_counter()

    def validate(step: int) -> None:
        with torch.no_grad():
            terms = [phase_terms(model, val, torch.arange(i, min(i + 512, len(val))), change,
                                 scale, create_graph=False, output_weights=weights,
                                 window_weights=val_young, entry_weights=val_entries)
                     for i in range(0, len(val), 512)]
        history.step.append(step)
        history.validation_one_step.append(float(np.mean([float(t[0]) for t in terms])))
        history.validation_jacobian.append(float(np.mean([float(t[1]) for t in terms])))
    validate(0)
    for step in range(1, config.steps + 1):
        batch = torch.as_tensor(rng.choice(len(data), min(config.batch, len(data)),
                                           replace=False))
        optimiser.zero_grad()
        one_step, jacobian = phase_terms(model, data, batch, change, scale, create_graph=True,
                                         output_weights=weights,
                                         window_weights=data_young,
                                         entry_weights=data_entries)
        (one_step + config.weight * jacobian).backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), config.gradient_clip)
        optimiser.step()
        scheduler.step()
        now = [float(one_step.detach()), float(jacobian.detach())]
        running = now if running is None else [0.9 * r + 0.1 * v for r, v in zip(running, now)]
        if progress is not None and step % 25 == 0:
            progress(step, *running)
        if step % every == 0 or step == config.steps:
            validate(step)
    history.seconds = time.perf_counter() - t0
    model = model.to('cpu').eval()
    if not all(math.isfinite(v) for v in history.validation_jacobian):
        raise FloatingPointError('the Jacobian phase diverged (non-finite validation terms)')
    return Predictor(model, predictor.feature_scaler, predictor.target_scaler,
                     predictor.features, dict(predictor.info)), history
