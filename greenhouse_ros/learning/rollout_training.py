"""Roll-out (multi-step) training: the loss over the MPC's own autoregressive roll-out.

The one-step loss asks for y(t+1) from recorded windows; the economic MPC instead rolls the
network out over its horizon, each predicted y entering the next window beside the planned u and
the forecast d, and optimises the sum of the predicted dry weight. Here the loss is taken along
that same roll-out (the window of stage j holds the predictions after t, the data's u and d), and
back-propagated through it, on pairs of sequences from the dataset's step responses
(`dataset.StepResponses`): the episode's own continuation (the base) and a branch in which one
input was stepped. Two kinds of term, each per output, so that slow dry weight counts as much as
temperature:

- roll-out error of the base and of the branch, in units of what an error costs the controller
  (`RolloutConfig.level_tolerance`: about the neural MPC's back-off for temperature and
  humidity): along the horizon the MPC keeps its bounds with the predicted values;
- response error: (branch - base) predicted minus (branch - base) true, over the RMS of the true
  response to that input at that stage (`LossScales.response`): what the optimiser acts on, and
  the one term where an input's effect cannot hide behind the weather's;
- horizon-sum error of the dry-weight response: the economic MPC's objective sums dry weight
  over its horizon, so small errors of one sign at every stage add up to what it pays for an
  input; over the RMS of the true sum for that input (`LossScales.dw_sum`);
- optionally the roll-out as the neural MPC corrects it (`RolloutConfig.correction_gain`,
  MPCConfig.correction_mode 'window'): the filtered one-step error of the steps before the
  pair's start added to every stage's output, so that the loss is the error the controller's
  prediction makes, and a bias the filter removes costs nothing;
- one-step Jacobian error (`RolloutConfig.jacobian_weight`): the network's derivative of
  y(t+1) by every u and y entry of the base window against the plant's exact one
  (`learning.jacobians`: the last row's, and zero for every older row), each entry over the
  RMS of its true value (`LossScales.jacobian`). The QP of the neural MPC sees the network
  through that derivative alone; without the term the shipped networks spread an input's
  effect over the window's older rows and get dry weight's derivative by the inputs wrong by
  2-4 times its size.

A curriculum raises the horizon epoch by epoch (`RolloutConfig.horizons`), starting from a
trained one-step network (whose scalers and change scale are kept).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import time
from typing import Callable, cast

import numpy as np
from numpy.typing import NDArray
import torch

from greenhouse_ros.errors import require
from greenhouse_ros.learning.checkpoints import Predictor
from greenhouse_ros.learning.dataset import Episode, StepResponses
from greenhouse_ros.learning.jacobians import JACOBIAN_COLUMNS, JACOBIAN_LABELS, plant_labels
from greenhouse_ros.learning.networks import RecurrentPredictor
from greenhouse_ros.learning.train import _device, _rows, episode_offsets

U_COLUMNS, Y_COLUMNS, D_COLUMNS = slice(0, 3), slice(3, 7), slice(7, 11)   # FEATURES order
DRY_WEIGHT_COLUMN = 3
OUTPUT_NAMES = ('dry weight', 'CO2', 'temperature', 'RH')


def young_crop_weights(dry_weight: torch.Tensor, below: float, weight: float) -> torch.Tensor:
    """Per-window factor (n,): `weight` where the dry weight [g m-2] (n,) is below `below`,
    else 1."""
    return torch.where(dry_weight < below, torch.full_like(dry_weight, weight),
                       torch.ones_like(dry_weight))


@dataclass(frozen=True)
class RolloutConfig:
    """Settings of the roll-out phase."""

    horizons: tuple[int, ...] = (4, 8, 16, 24, 24, 24)
    """Roll-out length of each epoch [steps of 900 s] (the curriculum; its length is the
    number of epochs)."""
    batch: int = 64
    """Pairs (base and branch) per optimiser step."""
    lr: float = 5e-4
    """Adam learning rate of the first epoch (fine-tuning: smaller than the one-step
    phase's)."""
    lr_gamma: float = 1.0
    """Factor on the learning rate after each epoch."""
    pairs_per_epoch: int = 12_000
    """Pairs drawn (without replacement where there are enough) for each epoch."""
    response_weight: float = 1.0
    """Weight of the response term beside the two roll-out terms."""
    dw_sum_weight: float = 0.0
    """Weight of the horizon-sum error of the dry-weight response (0: off)."""
    jacobian_weight: float = 0.0
    """Weight of the one-step Jacobian error at each pair's base window (0: off)."""
    output_weights: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    """Factor on each output's terms (dry weight, CO2, temperature, humidity)."""
    input_weights: tuple[float, float, float] = (1.0, 1.0, 1.0)
    """Factor on the response and dry-weight-sum terms of a pair by the input its branch
    steps (u_co2, u_vent, u_heat): the pairs that teach what one input is worth."""
    young_crop_weight: float = 1.0
    """Factor on the roll-out, response and dry-weight-sum terms of a pair whose base window
    ends with a young crop (dry weight below `young_crop_below`): a few percent of the data,
    where growth per step is smallest and a fit to the older crop loses it (1: off). Not on
    the Jacobian term, whose scales size every entry already."""
    young_crop_below: float = 10.0
    """Dry weight [g m-2] below which a crop counts as young."""
    correction_gain: float = 0.0
    """Gain of the offset-free correction the roll-out is taken with (0: off), as the neural
    MPC's `output_correction` with correction_mode 'window': the one-step errors of the
    `correction_history` windows before a pair's start, filtered with this gain from zero, are
    added to every stage's output, of the base and of the branch alike. The gradient goes
    through the filter too: the network is trained for the corrected prediction."""
    correction_history: int = 16
    """Steps of one-step errors the correction filters [steps of 900 s] (at gain 0.25 the
    oldest weighs 0.75**15 = 1.3 % of the newest)."""
    correction_anchor_weight: float = 0.0
    """With correction_gain: weight of the plain one-step error of those history windows (in
    `level_tolerance` units, times the output and young-crop weights, as the roll-out error).
    The filter removes a constant offset of the network's output from the corrected roll-out,
    so without this term the offset costs nothing and the plain prediction drifts (one step
    ahead temperature 0.08 -> 0.28 °C at gain 0.25, MODEL_CARD.md)."""
    level_tolerance: tuple[float, float, float, float] = (0.5, 20.0, 0.25, 0.5)
    """Roll-out error of each output that counts as 1 [g m-2, ppm, °C, %], at every stage.
    Temperature and humidity: half the neural MPC's back-off, so an error that would use it up
    costs 4; dry weight: what matters is its response (the other term), its level only loosely;
    CO2: a fiftieth of its bound."""
    validation_fraction: float = 0.1
    """Last part of the training pairs, held out to keep the best epoch."""
    gradient_clip: float = 1.0
    """Largest gradient norm per optimiser step (a long roll-out can explode)."""
    seed: int = 0
    device: str = 'auto'
    threads: int = 0
    """torch threads (0: torch's default)."""

    def __post_init__(self) -> None:
        require(len(self.horizons) >= 1 and all(h >= 1 for h in self.horizons), 'horizons',
                self.horizons, 'one or more horizons >= 1')
        require(self.batch >= 1, 'batch', self.batch, '>= 1')
        require(self.lr > 0, 'lr', self.lr, '> 0')
        require(0 < self.lr_gamma <= 1, 'lr_gamma', self.lr_gamma, 'in (0, 1]')
        require(self.pairs_per_epoch >= 1, 'pairs_per_epoch', self.pairs_per_epoch, '>= 1')
        require(self.response_weight >= 0, 'response_weight', self.response_weight, '>= 0')
        require(self.dw_sum_weight >= 0, 'dw_sum_weight', self.dw_sum_weight, '>= 0')
        require(self.jacobian_weight >= 0, 'jacobian_weight', self.jacobian_weight, '>= 0')
        require(len(self.output_weights) == 4 and all(w > 0 for w in self.output_weights),
                'output_weights', self.output_weights, 'four values > 0')
        require(len(self.input_weights) == 3 and all(w > 0 for w in self.input_weights),
                'input_weights', self.input_weights, 'three values > 0')
        require(self.young_crop_weight > 0, 'young_crop_weight', self.young_crop_weight, '> 0')
        require(self.young_crop_below > 0, 'young_crop_below', self.young_crop_below, '> 0')
        require(0 <= self.correction_gain <= 1, 'correction_gain', self.correction_gain,
                'in [0, 1]')
        require(self.correction_history >= 1, 'correction_history', self.correction_history,
                '>= 1')
        require(self.correction_anchor_weight >= 0, 'correction_anchor_weight',
                self.correction_anchor_weight, '>= 0')
        require(not self.correction_anchor_weight or self.correction_gain > 0,
                'correction_anchor_weight', self.correction_anchor_weight,
                '0 without correction_gain')
        require(len(self.level_tolerance) == 4 and all(v > 0 for v in self.level_tolerance),
                'level_tolerance', self.level_tolerance, 'four values > 0')
        require(0 <= self.validation_fraction < 0.5, 'validation_fraction',
                self.validation_fraction, 'in [0, 0.5)')

    @property
    def max_horizon(self) -> int:
        return max(self.horizons)

    @property
    def history(self) -> int:
        """Steps before a pair's window that its loss needs (the correction's)."""
        return self.correction_history if self.correction_gain else 0


@dataclass
class RolloutHistory:
    horizon: list[int] = field(default_factory=list)
    train_loss: list[float] = field(default_factory=list)
    validation_loss: list[float] = field(default_factory=list)
    """At the curriculum's full horizon, every epoch (comparable across epochs)."""
    best_epoch: int = -1
    seconds: float = 0.0


@dataclass(frozen=True)
class PairIndex:
    """Pairs as (episode, branch) rows into the episodes' step responses."""

    rows: NDArray[np.int64]
    """(n, 2)"""


def pair_split(episodes: list[Episode], steps: list[StepResponses | None], window: int,
               horizon: int, fold: int, folds: int = 10, *, history: int = 0
               ) -> tuple[PairIndex, PairIndex]:
    """Training and test pairs of fold `fold` (contiguous blocks of the concatenated rows, as
    `train.fold_split`): a training pair's rows, window and branch, never touch the test
    block; a test pair lies inside it. history: rows before the window a pair needs too
    (RolloutConfig.history), inside its episode."""
    require(0 <= fold < folds, 'fold', fold, f'in [0, {folds})')
    require(len(steps) == len(episodes), 'steps', len(steps), f'{len(episodes)} entries')
    offsets = episode_offsets(episodes)
    total = int(offsets[-1])
    first_test, last_test = fold * total // folds, (fold + 1) * total // folds
    train, test = [], []
    for e, branches in enumerate(steps):
        if branches is None or branches.horizon < horizon:
            continue
        start = offsets[e] + branches.start - (window - 1) - history
        end = offsets[e] + branches.start + horizon
        usable = branches.start - (window - 1) - history >= 0
        inside = usable & (start >= first_test) & (end < last_test)
        touches = (end >= first_test) & (start < last_test)
        rows = np.arange(len(branches))
        train += [(e, b) for b in rows[usable & ~touches]]
        test += [(e, b) for b in rows[inside]]
    as_index = (lambda r: PairIndex(np.array(r, dtype=np.int64).reshape(-1, 2)))
    return as_index(train), as_index(test)


class PairTensors:
    """Scaled base and branch sequences of pairs, ready for the roll-out.

    window (n, L, 11): the base window ending at t0 (its last column's u is the base input);
    branch_u0 (n, 3): the branch's input at t0; base_rows / branch_rows (n, H, 11): rows
    t0+1..t0+H of each (u, y, d; y is the truth); inputs (n,): the stepped input;
    jacobian (n, 4, 7) with `jacobians`, else None: the plant's scaled dy(t0+1)/d[u, y](t0)
    (`learning.jacobians`); dry_weight (n,): the window's last dry weight [g m-2];
    past (n, history + L, 11) with `history`, else None: the rows t0-L+1-history..t0 (the
    windows before the base window, and the y each of them was followed by).
    """

    def __init__(self, predictor: Predictor, episodes: list[Episode],
                 steps: list[StepResponses | None], index: PairIndex, horizon: int,
                 *, jacobians: bool = False, history: int = 0):
        window = predictor.architecture.window
        scale = predictor.feature_scaler
        n = len(index.rows)
        base = np.empty((n, window + horizon, 11))
        past = np.empty((n, history + window, 11)) if history else None
        branch_rows = np.empty((n, horizon, 11))
        branch_u0 = np.empty((n, 3))
        inputs = np.empty(n, dtype=np.int64)
        features = {}
        for i, (e, b) in enumerate(index.rows):
            if e not in features:
                features[e] = episodes[e].features()
            branches = steps[e]
            assert branches is not None
            t0 = int(branches.start[b])
            require(t0 - window + 1 - history >= 0, 'pairs', f'episode {e} branch {b}',
                    f'a start with {window - 1 + history} rows before it (pair_split with '
                    f'history={history})')
            base[i] = features[e][t0 - window + 1:t0 + horizon + 1]
            if past is not None:
                past[i] = features[e][t0 - window + 1 - history:t0 + 1]
            rows = base[i, window:].copy()
            rows[:, U_COLUMNS] = np.vstack([branches.u[b, 1:horizon], rows[-1:, U_COLUMNS]])
            rows[:, Y_COLUMNS] = branches.y[b, 1:horizon + 1]
            branch_rows[i], branch_u0[i] = rows, branches.u[b, 0]
            inputs[i] = branches.input[b]
        u_scale = scale.transform(np.hstack([branch_u0, np.zeros((n, 8))]))[:, U_COLUMNS]

        def tensor(a: NDArray[np.float64]) -> torch.Tensor:
            return torch.as_tensor(a, dtype=torch.float32)
        self.window = tensor(scale.transform(base[:, :window]))
        self.base_rows = tensor(scale.transform(base[:, window:]))
        self.branch_rows = tensor(scale.transform(branch_rows))
        self.branch_u0 = tensor(u_scale)
        self.inputs = torch.as_tensor(inputs)
        self.dry_weight = tensor(base[:, window - 1, DRY_WEIGHT_COLUMN])
        self.past = tensor(scale.transform(past.reshape(-1, 11)).reshape(past.shape)) \
            if past is not None else None
        self.jacobian: torch.Tensor | None = None
        if jacobians:
            self.jacobian = tensor(plant_labels(base[:, window - 1], scale,
                                                predictor.target_scaler))

    def __len__(self) -> int:
        return int(self.window.shape[0])


def rollout(model: RecurrentPredictor, window: torch.Tensor, rows: torch.Tensor,
            horizon: int, bias: torch.Tensor | None = None) -> torch.Tensor:
    """Scaled y(t+1..t+H) (B, H, 4) rolled out from `window` (B, L, 11): stage j's window ends
    at t+j with the data's u and d of that row (`rows[:, j-1]`) and the predicted y, as the
    MPC builds it (learning.neural_prediction). bias (B, 4), scaled: added to every stage's
    output before it enters the next window (the MPC's correction_mode 'window')."""
    predictions = []
    for j in range(horizon):
        y_next = model(window)
        if bias is not None:
            y_next = y_next + bias
        predictions.append(y_next)
        if j < horizon - 1:
            column = torch.cat([rows[:, j, U_COLUMNS], y_next, rows[:, j, D_COLUMNS]], dim=1)
            window = torch.cat([window[:, 1:], column[:, None]], dim=1)
    return torch.stack(predictions, dim=1)


def one_step_errors(model: RecurrentPredictor, past: torch.Tensor, window: int) -> torch.Tensor:
    """Scaled (B, M, 4): measured minus predicted y after each of the M windows of L rows in
    `past` (B, M + L, 11), oldest first (each window is followed by the y it predicts)."""
    batch, rows, _ = past.shape
    history = rows - window
    windows = past.unfold(1, window, 1)[:, :history]   # (B, M, 11, L)
    windows = windows.permute(0, 1, 3, 2).reshape(batch * history, window, 11)
    return past[:, window:, Y_COLUMNS] - model(windows).reshape(batch, history, 4)


def correction_bias(errors: torch.Tensor, gain: float) -> torch.Tensor:
    """Scaled (B, 4): the neural MPC's filtered one-step error (EconomicMPC._correct) after
    the errors (B, M, 4), filtered oldest first from zero, b <- (1 - gain) b + gain e."""
    history = errors.shape[1]
    weights = gain * (1 - gain) ** torch.arange(history - 1, -1, -1, dtype=errors.dtype,
                                                device=errors.device)
    return torch.einsum('m,bmo->bo', weights, errors)


@dataclass(frozen=True)
class LossScales:
    """What the loss divides each error by (the target scaler's units)."""

    level: NDArray[np.float64]
    """(4,): RolloutConfig.level_tolerance."""
    response: NDArray[np.float64]
    """(3, H, 4): RMS of the true response (branch - base) at stage j to each input."""
    dw_sum: NDArray[np.float64]
    """(3, H): RMS of the true dry-weight response summed over stages 1..j, per input."""
    jacobian: NDArray[np.float64] | None = None
    """(4, 7): what an error of each one-step Jacobian entry is measured against
    (`jacobian_scales`); None without Jacobian labels."""


def jacobian_scales(jacobian: NDArray[np.float64]) -> NDArray[np.float64]:
    """(4, 7) scale of each entry of scaled one-step Jacobians (n, 4, 7): the RMS of its
    true value, floored, per output and per block (the u columns, the y columns), at a tenth
    of the median RMS of that block's entries that are not about zero. The floor is for the
    entries that are zero by the physics (CO2 dosing does not heat the air): their error is
    measured against the size of the derivatives beside them, not divided by zero. An
    output's derivative by itself (about 1 for dry weight) is left out of its floor, or it
    would drown the small cross terms that decide growth (dry weight by CO2 and temperature)."""
    rms = np.sqrt(np.mean(np.asarray(jacobian, dtype=float) ** 2, axis=0))
    scales = np.empty_like(rms)
    for o in range(rms.shape[0]):
        for block in (range(0, 3), range(3, 7)):
            own = 3 + o   # the column of output o among the window's y
            others = np.array([rms[o, c] for c in block if c != own])
            alive = others[others > 1e-3 * others.max()] if others.max() > 0 else others[:0]
            if not alive.size:   # only the output's own derivative moves (temperature)
                alive = rms[o, list(block)]
            floor = max(0.1 * float(np.median(alive[alive > 0])) if np.any(alive > 0)
                        else 1.0, 1e-12)
            scales[o, list(block)] = np.maximum(rms[o, list(block)], floor)
    return scales


def loss_scales(data: PairTensors, horizon: int, predictor: Predictor,
                config: RolloutConfig) -> LossScales:
    span = predictor.target_scaler.high - predictor.target_scaler.low
    level = np.asarray(config.level_tolerance, dtype=float) / np.where(span > 0, span, 1.0)
    base_y = data.base_rows[:, :horizon, Y_COLUMNS].numpy()
    delta = data.branch_rows[:, :horizon, Y_COLUMNS].numpy() - base_y
    response = np.stack([np.sqrt(np.mean(delta[data.inputs.numpy() == i] ** 2, axis=0))
                         if np.any(data.inputs.numpy() == i) else np.ones((horizon, 4))
                         for i in range(3)])
    # Floor: a response that is zero in the data (CO2 has no effect on temperature) is
    # measured against a tenth of that output's typical response to the inputs at that stage,
    # not divided by zero; that would make it outweigh every other term.
    response = np.maximum(response, 0.1 * response.mean(axis=0, keepdims=True))
    sums = np.cumsum(delta[..., 0], axis=1)
    dw_sum = np.stack([np.sqrt(np.mean(sums[data.inputs.numpy() == i] ** 2, axis=0))
                       if np.any(data.inputs.numpy() == i) else np.ones(horizon)
                       for i in range(3)])
    dw_sum = np.maximum(dw_sum, 0.1 * dw_sum.mean(axis=0, keepdims=True))
    jacobian = (jacobian_scales(data.jacobian.double().numpy())
                if data.jacobian is not None else None)
    return LossScales(level=level, response=np.maximum(response, 1e-9),
                      dw_sum=np.maximum(dw_sum, 1e-9), jacobian=jacobian)


def network_jacobian(model: RecurrentPredictor, window: torch.Tensor, *,
                     create_graph: bool = False) -> torch.Tensor:
    """(B, 4, L, 7): d y(t+1) / d window[:, row, u and y columns] of the network at each of
    the windows (B, L, 11), by one backward pass per output (a window's output depends on that
    window alone, so the batch's sum separates). create_graph: to train on it."""
    x = window.detach().clone().requires_grad_(True)
    y = model(x)
    rows = [torch.autograd.grad(y[:, o].sum(), x, create_graph=create_graph,
                                retain_graph=True)[0][..., JACOBIAN_COLUMNS]
            for o in range(y.shape[1])]
    return torch.stack(rows, dim=1)


def jacobian_error(net: torch.Tensor, truth: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """(B, 4, L, 7) error of network Jacobians `net` against the plant's last-row ones
    `truth` (B, 4, 7) and zero on the older rows, over `scale` (4, 7)."""
    target = torch.zeros_like(net)
    target[:, :, -1] = truth
    return (net - target) / scale[None, :, None, :]


def pair_losses(model: RecurrentPredictor, data: PairTensors, batch: torch.Tensor,
                horizon: int, scales: LossScales, config: RolloutConfig,
                device: torch.device) -> torch.Tensor:
    """The terms on the pairs `batch`, summed with their weights (the young crop's factor on
    all but the Jacobian term, which its scales size already)."""
    window = data.window[batch].to(device)
    branch_window = window.clone()
    branch_window[:, -1, U_COLUMNS] = data.branch_u0[batch].to(device)
    base_rows, branch_rows = data.base_rows[batch].to(device), data.branch_rows[batch].to(device)
    bias, errors = None, None
    if config.correction_gain:
        if data.past is None or data.past.shape[1] != config.history + window.shape[1]:
            raise ValueError('correction_gain > 0 needs PairTensors(..., history='
                             f'{config.history})')
        errors = one_step_errors(model, data.past[batch].to(device), window.shape[1])
        bias = correction_bias(errors, config.correction_gain)
        bias = torch.cat([bias, bias])   # the base's and the branch's: the same past
    both = rollout(model, torch.cat([window, branch_window]),
                   torch.cat([base_rows, branch_rows]), horizon, bias)
    base, branch = both[:len(batch)], both[len(batch):]
    weight = torch.tensor(config.output_weights, dtype=torch.float32, device=device)
    level_scale = torch.as_tensor(scales.level, dtype=torch.float32, device=device)
    truth_base, truth_branch = base_rows[:, :horizon, Y_COLUMNS], branch_rows[:, :horizon,
                                                                              Y_COLUMNS]
    level = (((base - truth_base) / level_scale) ** 2
             + ((branch - truth_branch) / level_scale) ** 2) / 2
    response_scale = torch.as_tensor(scales.response[:, :horizon], dtype=torch.float32,
                                     device=device)[data.inputs[batch].to(device)]
    error = (branch - base) - (truth_branch - truth_base)
    response = (error / response_scale) ** 2
    young = young_crop_weights(data.dry_weight[batch].to(device), config.young_crop_below,
                               config.young_crop_weight)
    stepped = data.inputs[batch].to(device)   # the input each pair's branch steps
    by_input = torch.as_tensor(config.input_weights, dtype=torch.float32, device=device)[stepped]
    total = torch.mean((level + config.response_weight * by_input[:, None, None] * response)
                       * weight * young[:, None, None])
    if config.correction_anchor_weight and errors is not None:
        total = total + config.correction_anchor_weight * torch.mean(
            (errors / level_scale) ** 2 * weight * young[:, None, None])
    if config.dw_sum_weight:
        dw_scale = torch.as_tensor(scales.dw_sum[:, horizon - 1], dtype=torch.float32,
                                   device=device)[stepped]
        total = total + config.dw_sum_weight * weight[0] * torch.mean(
            (error[:, :, 0].sum(dim=1) / dw_scale) ** 2 * young * by_input)
    if config.jacobian_weight:
        if data.jacobian is None or scales.jacobian is None:
            raise ValueError('jacobian_weight > 0 needs PairTensors(..., jacobians=True)')
        # Under no_grad (validation) the derivative still needs autograd, but not its graph.
        training = torch.is_grad_enabled()
        with torch.enable_grad():
            net = network_jacobian(model, window, create_graph=training)
        scale = torch.as_tensor(scales.jacobian, dtype=torch.float32, device=device)
        jac = jacobian_error(net, data.jacobian[batch].to(device), scale) ** 2
        # Not times output_weights: the scales already size every entry.
        total = total + config.jacobian_weight * torch.mean(jac.sum(dim=2))
    return total


def train_rollout(predictor: Predictor, episodes: list[Episode],
                  steps: list[StepResponses | None], index: PairIndex, config: RolloutConfig,
                  *, progress: Callable[[int, int, float], None] | None = None
                  ) -> tuple[Predictor, RolloutHistory]:
    """Fine-tune `predictor` (a copy; its scalers and architecture are kept) on the roll-out
    loss over the pairs `index`. progress(epoch, pairs_done, running_loss) as in train."""
    torch.manual_seed(config.seed)
    if config.threads:
        torch.set_num_threads(config.threads)
    rng = np.random.default_rng(config.seed)
    device = _device(config.device)
    require(len(index.rows) >= 2, 'pairs', len(index.rows), '>= 2 training pairs')
    order = rng.permutation(len(index.rows))
    n_val = int(round(len(order) * config.validation_fraction))
    train_rows = PairIndex(index.rows[np.sort(order[n_val:])])
    val_rows = PairIndex(index.rows[np.sort(order[:n_val])])
    horizon = config.max_horizon
    labels = config.jacobian_weight > 0
    data = PairTensors(predictor, episodes, steps, train_rows, horizon, jacobians=labels,
                       history=config.history)
    val = (PairTensors(predictor, episodes, steps, val_rows, horizon, jacobians=labels,
                       history=config.history) if n_val else None)
    scales = loss_scales(data, horizon, predictor, config)
    model = RecurrentPredictor(predictor.architecture)
    model.load_state_dict(predictor.model.state_dict())
    model = model.to(device)
    # No dropout along the roll-out: the MPC rolls the network out without it, and noise
    # compounded over 24 stages would be a different model.
    model.eval()
    optimiser = torch.optim.Adam(model.parameters(), lr=config.lr)
    scheduler = torch.optim.lr_scheduler.ExponentialLR(optimiser, gamma=config.lr_gamma)
    history = RolloutHistory()
    best, best_state = math.inf, None
    t0 = time.perf_counter()
    for epoch, h in enumerate(config.horizons):
        count = min(config.pairs_per_epoch, len(data))
        draw = torch.as_tensor(rng.choice(len(data), count, replace=False))
        total, done = 0.0, 0
        for b, first in enumerate(range(0, count, config.batch)):
            batch = draw[first:first + config.batch]
            optimiser.zero_grad()
            loss = pair_losses(model, data, batch, h, scales, config, device)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), config.gradient_clip)
            optimiser.step()
            total += float(loss.detach()) * len(batch)
            done += len(batch)
            if progress is not None and b % 10 == 9:
                progress(epoch, done, total / done)
        scheduler.step()
        history.horizon.append(h)
        history.train_loss.append(total / max(done, 1))
        if val is not None:
            with torch.no_grad():
                val_loss = float(np.mean([
                    float(pair_losses(model, val, torch.arange(i, min(i + 256, len(val))),
                                      horizon, scales, config, device))
                    for i in range(0, len(val), 256)]))
            history.validation_loss.append(val_loss)
            # Only epochs at the full horizon compete: a shorter one has not learned it yet.
            if h == horizon and val_loss < best:
                best, history.best_epoch = val_loss, epoch
                best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
        if progress is not None:
            progress(epoch, -1, history.train_loss[-1])
    if best_state is not None:
        model.load_state_dict(best_state)
    elif val is None:
        history.best_epoch = len(config.horizons) - 1
    history.seconds = time.perf_counter() - t0
    model = model.to('cpu').eval()
    return Predictor(model, predictor.feature_scaler, predictor.target_scaler,
                     predictor.features, dict(predictor.info)), history


def rollout_rmse_pairs(predictor: Predictor, episodes: list[Episode],
                       steps: list[StepResponses | None], index: PairIndex, horizon: int
                       ) -> dict[str, list[float]]:
    """Physical RMSE per output after `horizon` steps along the base sequences, and of the
    response (branch - base), on the pairs `index` (e.g. the test fold's)."""
    data = PairTensors(predictor, episodes, steps, index, horizon)
    model = predictor.model.eval()
    with torch.no_grad():
        both = rollout(model, torch.cat([data.window, _branch_window(data)]),
                       torch.cat([data.base_rows, data.branch_rows]), horizon)
    n = len(data)
    inverse = predictor.target_scaler.inverse
    base = inverse(both[:n, -1].double().numpy())
    branch = inverse(both[n:, -1].double().numpy())
    truth_base = inverse(data.base_rows[:, horizon - 1, Y_COLUMNS].double().numpy())
    truth_branch = inverse(data.branch_rows[:, horizon - 1, Y_COLUMNS].double().numpy())
    return {'rollout': np.sqrt(np.mean((base - truth_base) ** 2, axis=0)).tolist(),
            'response': np.sqrt(np.mean(((branch - base) - (truth_branch - truth_base)) ** 2,
                                        axis=0)).tolist(),
            'response_true_rms': np.sqrt(np.mean((truth_branch - truth_base) ** 2,
                                                 axis=0)).tolist()}


def _branch_window(data: PairTensors) -> torch.Tensor:
    window = data.window.clone()
    window[:, -1, U_COLUMNS] = data.branch_u0
    return window


def jacobian_fidelity(predictor: Predictor, episodes: list[Episode], index: NDArray[np.int64],
                      *, batch: int = 512) -> dict[str, object]:
    """How the network's one-step derivative compares with the plant's at windows `index`
    ((episode, t) pairs, the window ending at t, as `train.fold_split`): per output (rows:
    dry weight, CO2, temperature, RH) and window column (`JACOBIAN_LABELS`), the RMS error of
    the last row's derivative and the RMS of the older rows' summed derivative (the effect
    of a change held over the whole window that the plant does not have), both over
    `jacobian_scales` of the plant's derivative at those windows (1: an error as large as the
    derivative itself). Beside them, per entry, the windows where the plant's derivative has
    its rarer sign (of those beyond 1 % of the entry's scale): their share, and on how many of
    them the network's last-row derivative has that sign too (None where there are none: the
    plant's derivative keeps one sign, or is zero by the physics). There an error of the
    usual size turns the sign: ventilation's answer on RH is such an entry, positive on humid
    mild nights only."""
    scale = predictor.feature_scaler
    windows, _, _ = _rows(episodes, index, predictor.architecture.window)
    truth = plant_labels(windows[:, -1], scale, predictor.target_scaler)
    scales = jacobian_scales(truth)
    model = predictor.model.eval()
    nets = [network_jacobian(model, torch.as_tensor(scale.transform(windows[i:i + batch]),
                                                    dtype=torch.float32)).double().numpy()
            for i in range(0, len(windows), batch)]
    net = np.concatenate(nets)
    last_error = np.sqrt(np.mean((net[:, :, -1] - truth) ** 2, axis=0)) / scales
    older = np.sqrt(np.mean(net[:, :, :-1].sum(axis=2) ** 2, axis=0)) / scales
    rarer = rarer_sign(truth, scales)
    count = rarer.sum(axis=0)
    agree = (rarer & (np.sign(net[:, :, -1]) == np.sign(truth))).sum(axis=0)
    rarer_agreement = [[float(a / c) if c else None for a, c in zip(row_a, row_c)]
                       for row_a, row_c in zip(agree, count)]
    return {'windows': int(len(index)), 'columns': list(JACOBIAN_LABELS),
            'last_row_error': last_error.tolist(), 'older_rows_effect': older.tolist(),
            'rarer_sign_share': (count / len(truth)).tolist(),
            'rarer_sign_agreement': rarer_agreement}


def rarer_sign(truth: NDArray[np.float64], scales: NDArray[np.float64],
               reference: NDArray[np.float64] | None = None) -> NDArray[np.bool_]:
    """(n, 4, 7): where each entry of the plant's scaled one-step Jacobians `truth` (n, 4, 7)
    has the sign that entry has on fewer of the `reference` windows (default: `truth`'s own),
    among those beyond 1 % of the entry's `scales` (4, 7); an entry with one sign there, or
    zero by the physics, has none."""
    def signs(jacobian: NDArray[np.float64]) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        significant = np.abs(jacobian) > 0.01 * scales
        return significant & (jacobian > 0), significant & (jacobian < 0)
    positive, negative = signs(truth)
    counted = signs(reference) if reference is not None else (positive, negative)
    rarer_is_positive = counted[0].sum(axis=0) <= counted[1].sum(axis=0)
    one_sign = np.minimum(counted[0].sum(axis=0), counted[1].sum(axis=0)) == 0
    return np.where(rarer_is_positive[None], positive, negative) & ~one_sign[None]


def rarer_sign_cell(agreement: float | None, share: float) -> str:
    """A table cell of jacobian_fidelity's rarer sign: '31% (17%)', or '–' where the plant's
    derivative keeps one sign."""
    return '–' if agreement is None else f'{agreement:.0%} ({share:.0%})'


def jacobian_markdown(fidelity: dict[str, object]) -> str:
    """The inputs' block of `jacobian_fidelity` as a Markdown table."""
    last = np.asarray(fidelity['last_row_error'])
    older = np.asarray(fidelity['older_rows_effect'])
    lines = [f"one-step derivative by each input vs the plant's ({fidelity['windows']} held-out "
             'windows; error / size of the true derivative, last row | older rows)', '',
             '| output | ' + ' | '.join(JACOBIAN_LABELS[:3]) + ' |', '|---|' + '---:|' * 3]
    for o, name in enumerate(OUTPUT_NAMES):
        lines.append(f'| {name} | ' + ' | '.join(f'{last[o, c]:.2f} \\| {older[o, c]:.2f}'
                                                 for c in range(3)) + ' |')
    if 'rarer_sign_agreement' not in fidelity:   # a checkpoint's report from before it
        return '\n'.join(lines)
    share = cast(list[list[float]], fidelity['rarer_sign_share'])
    agreement = cast(list[list[float | None]], fidelity['rarer_sign_agreement'])
    lines += ['', "where the plant's derivative has its rarer sign: the network's sign right on "
              'how many of those windows (their share of all)', '',
              '| output | ' + ' | '.join(JACOBIAN_LABELS[:3]) + ' |', '|---|' + '---:|' * 3]
    for o, name in enumerate(OUTPUT_NAMES):
        lines.append(f'| {name} | ' + ' | '.join(rarer_sign_cell(agreement[o][c], share[o][c])
                                                 for c in range(3)) + ' |')
    return '\n'.join(lines)
