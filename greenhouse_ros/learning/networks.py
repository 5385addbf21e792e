"""The paper's predictors (SPEC §4): 2-layer bidirectional GRU or LSTM, 16 units per direction,
last time step -> Linear 32->16 + ReLU + dropout -> Linear 16->4; one step (900 s) ahead.

Module names follow the public checkpoint layout (`gru.*` / `lstm.*`, `fc1`, `fc2`), so such
state_dicts load as they are.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
import math
from typing import Any

import torch
from torch import nn

from greenhouse_ros.errors import require
from greenhouse_ros.plant.van_henten import Ops, rh_per_vapour_density

TORCH = Ops(exp=torch.exp, stack=lambda parts: torch.stack(list(parts)))
VAPOUR_REFERENCE_C = 15.0
"""Temperature [°C] at which Architecture.vapour_head's raw RH output is RH's change: there a
network converted to the head predicts as before (its weights kept) while it holds the
temperature."""
_RH_PER_VAPOUR_AT_REFERENCE = float(rh_per_vapour_density(VAPOUR_REFERENCE_C))


@dataclass(frozen=True)
class Architecture:
    """Shape of a predictor; the defaults are the paper's."""

    arch: str = 'gru'
    """'gru' or 'lstm'."""
    window: int = 18
    """Input steps of 900 s (6, 12, 18 or 24 in the paper)."""
    n_features: int = 11
    hidden: int = 16
    """Units per direction."""
    layers: int = 2
    bidirectional: bool = True
    head: int = 16
    """Units of the hidden linear layer."""
    dropout: float = 0.2
    n_outputs: int = 4
    residual: bool = False
    """Predict the change of y from the window's last row (adds no parameters). The paper's
    network predicts y itself (False); a one-step change is far easier to learn."""
    y_columns: tuple[int, ...] = (3, 4, 5, 6)
    """Where y sits among the input features (u, y, d order), for `residual`."""
    change_scale: tuple[float, ...] | None = None
    """Residual networks only: per-output size (scaled units) of the network's raw output,
    y(t+1) = y(t) + change_scale * out. Training fits it to the standard deviation of the
    one-step change and measures the loss in those units, so that dry weight, which moves by
    1e-4 of its range per step, weighs as much as temperature. None: 1 (no standardisation)."""
    dry_weight_relative: tuple[float, float] | None = None
    """Residual networks only: (a, b) with which dry weight's change (output 0) is
    proportional to the crop, times a + b * y0 where y0 is the window's last scaled dry weight
    and a + b * y0 = dry weight / a reference weight: the network learns the relative growth
    rate. The plant's growth and its respiration both scale with the crop (van Henten:
    photosynthesis with the canopy that dry weight makes, maintenance respiration with dry
    weight), so a young crop's answer to an input is the grown crop's in proportion instead
    of something learnt apart from far fewer windows. None: off (the paper's)."""
    dry_weight_saturation: float | None = None
    """With dry_weight_relative only: s > 0 with which the crop factor c = a + b * y0
    saturates, (1 - exp(-s c)) / s: c for a young crop, at most 1 / s for a grown one. Van
    Henten's photosynthesis grows with the canopy, 1 - exp(-c_pl,d dry weight), which closes
    at a few tens of g m-2; a factor linear in dry weight multiplies a grown crop's error by
    ten. s is the reference weight over the saturation weight. None: linear."""
    vapour_head: tuple[float, float, float, float] | None = None
    """Residual networks only: (temperature low, span [°C], RH low, span [%]) of the target
    scaler, with which RH's change (output 3) is the change of the air's water vapour
    density and RH(t+1) follows from it and the predicted temperature through van Henten's
    output map (`rh_through_vapour`). Ventilation moves both: it cools the air, which raises
    RH, and swaps its vapour for the outdoor air's, which lowers it only where that is
    drier; on a humid mild night the sum is a rise, and a network that predicts RH directly
    learns the data's usual answer (drying) there. Tried on the GRU default's recipe, it did
    not turn that answer and cost one-step accuracy (MODEL_CARD, "Ventilation on mild humid
    nights"). None: off (the paper's)."""

    vapour_input: tuple[float, ...] | None = None
    """(temperature low, span [°C], RH low, span [%], outdoor humidity low, span [kg m-3]) of
    the feature scaler, with which every window row gets one more input, computed inside the
    network: the indoor air's water vapour density (from RH and temperature, van Henten's
    output map) less the outdoor air's, over VAPOUR_FEATURE_SCALE (`vapour_difference`). Its
    sign is the sign of what ventilation does to the air's vapour: the network infers it from
    RH and temperature otherwise. The NLP's window is unchanged (the feature is part of the
    graph). Tried on the GRU default's recipe, it gave nothing that a longer Jacobian phase
    without it did not (MODEL_CARD, "The vapour density difference as an input"). None: off
    (the paper's)."""

    def __post_init__(self) -> None:
        require(self.arch in ('gru', 'lstm'), 'arch', self.arch, "'gru' or 'lstm'")
        require(self.window >= 1, 'window', self.window, '>= 1')
        require(0.0 <= self.dropout < 1.0, 'dropout', self.dropout, 'in [0, 1)')
        require(len(self.y_columns) == self.n_outputs, 'y_columns', self.y_columns,
                f'{self.n_outputs} feature indices')
        if self.change_scale is not None:
            require(self.residual, 'change_scale', self.change_scale, 'only with residual=True')
            require(len(self.change_scale) == self.n_outputs
                    and all(s > 0 and s < float('inf') for s in self.change_scale),
                    'change_scale', self.change_scale, f'{self.n_outputs} positive numbers')
        if self.dry_weight_relative is not None:
            require(self.residual and len(self.dry_weight_relative) == 2
                    and all(math.isfinite(v) for v in self.dry_weight_relative)
                    and self.dry_weight_relative[1] > 0,
                    'dry_weight_relative', self.dry_weight_relative,
                    'two finite numbers (a, b > 0), only with residual=True')
        if self.dry_weight_saturation is not None:
            require(self.dry_weight_relative is not None and
                    0 < self.dry_weight_saturation < float('inf'), 'dry_weight_saturation',
                    self.dry_weight_saturation, 'a finite number > 0, with dry_weight_relative')
        if self.vapour_head is not None:
            require(self.residual and len(self.vapour_head) == 4
                    and all(math.isfinite(v) for v in self.vapour_head)
                    and self.vapour_head[1] > 0 and self.vapour_head[3] > 0,
                    'vapour_head', self.vapour_head,
                    'four finite numbers (temperature low, span > 0, RH low, span > 0), '
                    'only with residual=True')
        if self.vapour_input is not None:
            require(len(self.vapour_input) == 6
                    and all(math.isfinite(v) for v in self.vapour_input)
                    and all(span > 0 for span in self.vapour_input[1::2]),
                    'vapour_input', self.vapour_input, 'six finite numbers (temperature, RH and '
                    'outdoor humidity: low, span > 0 each)')

    @property
    def recurrent_inputs(self) -> int:
        """Inputs per time step of the first recurrent layer: the window's features and the
        ones the network adds (vapour_input)."""
        return self.n_features + (self.vapour_input is not None)

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


class RecurrentPredictor(nn.Module):
    """(batch, window, features) scaled to [0, 1] -> (batch, outputs) scaled y(t+1)."""

    def __init__(self, architecture: Architecture = Architecture()):
        super().__init__()
        a = self.architecture = architecture
        cell = nn.GRU if a.arch == 'gru' else nn.LSTM
        recurrent = cell(a.recurrent_inputs, a.hidden, num_layers=a.layers, batch_first=True,
                         bidirectional=a.bidirectional)
        setattr(self, a.arch, recurrent)
        width = a.hidden * (2 if a.bidirectional else 1)
        self.fc1 = nn.Linear(width, a.head)
        self.dropout = nn.Dropout(a.dropout)
        self.fc2 = nn.Linear(a.head, a.n_outputs)
        # Not a parameter nor in the state_dict: it lives in the architecture (JSON).
        self._change_scale = (torch.tensor(a.change_scale, dtype=torch.float32)
                              if a.change_scale is not None else None)

    @property
    def recurrent(self) -> nn.Module:
        return getattr(self, self.architecture.arch)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        sequence, _ = self.recurrent(with_vapour_input(x, self.architecture))
        out = self.fc2(self.dropout(torch.relu(self.fc1(sequence[:, -1, :]))))
        if self.architecture.residual:   # inputs and targets share the y scaling
            if self._change_scale is not None:
                out = out * self._change_scale.to(out)
            out = residual_output(out, x[:, -1, list(self.architecture.y_columns)],
                                  self.architecture)
        return out


def residual_output(change: torch.Tensor, y_now: torch.Tensor, architecture: Architecture
                    ) -> torch.Tensor:
    """A residual network's scaled y(t+1) (batch, outputs) from its scaled change (after
    change_scale) and the window's last y, through the heads the architecture has
    (dry_weight_relative, vapour_head); the CasADi graph (casadi_network._forward) is the
    same in its own symbols."""
    out = relative_dry_weight_change(change, y_now, architecture) + y_now
    if architecture.vapour_head is None:
        return out
    rh = rh_through_vapour(y_now[:, 2], y_now[:, 3], out[:, 2], change[:, 3],
                           architecture.vapour_head, TORCH)
    return torch.cat([out[:, :3], rh[:, None]], dim=1)


def rh_through_vapour(temp_now: Any, rh_now: Any, temp_next: Any, change: Any,
                      head: tuple[float, float, float, float], ops: Ops) -> Any:
    """Architecture.vapour_head's RH(t+1), scaled, elementwise over a batch (torch or CasADi
    by `ops`): the vapour density that RH and temperature now give, plus `change` (the raw
    RH output, in scaled RH per VAPOUR_REFERENCE_C's vapour), seen at the predicted
    temperature. temp_now, rh_now, temp_next: the scaled outputs."""
    t_low, t_span, rh_low, rh_span = head
    now_c, next_c = t_low + t_span * temp_now, t_low + t_span * temp_next
    vapour = (rh_low + rh_span * rh_now) / rh_per_vapour_density(now_c, ops=ops)
    vapour = vapour + change * rh_span / _RH_PER_VAPOUR_AT_REFERENCE
    return (rh_per_vapour_density(next_c, ops=ops) * vapour - rh_low) / rh_span


VAPOUR_FEATURE_SCALE = 0.005
"""kg m-3 of vapour density difference per unit of Architecture.vapour_input's feature: the
indoor air holds up to about that much more than the outdoor air in winter."""
TEMP_COLUMN, RH_COLUMN, OUTDOOR_HUMIDITY_COLUMN = 5, 6, 10
"""Where y_temp, y_rh and d_hum sit among the input features (dataset.FEATURES)."""


def vapour_difference(temp: Any, rh: Any, outdoor: Any, scaling: tuple[float, ...],
                      ops: Ops) -> Any:
    """Architecture.vapour_input's feature, elementwise (torch or CasADi by `ops`): the
    indoor vapour density [kg m-3] that RH and temperature give, less the outdoor humidity,
    over VAPOUR_FEATURE_SCALE; the arguments scaled as the features are."""
    t_low, t_span, rh_low, rh_span, d_low, d_span = scaling
    indoor = (rh_low + rh_span * rh) / rh_per_vapour_density(t_low + t_span * temp, ops=ops)
    return (indoor - (d_low + d_span * outdoor)) / VAPOUR_FEATURE_SCALE


def with_vapour_input(x: torch.Tensor, architecture: Architecture, feature_dim: int = -1
                      ) -> torch.Tensor:
    """Scaled windows with Architecture.vapour_input's feature appended along `feature_dim`
    (the last for (batch, window, features)); unchanged when off."""
    if architecture.vapour_input is None:
        return x
    temp, rh, outdoor = (x.select(feature_dim, c)
                         for c in (TEMP_COLUMN, RH_COLUMN, OUTDOOR_HUMIDITY_COLUMN))
    extra = vapour_difference(temp, rh, outdoor, architecture.vapour_input, TORCH)
    return torch.cat([x, extra.unsqueeze(feature_dim)], dim=feature_dim)


def relative_dry_weight_change(change: torch.Tensor, y_now: torch.Tensor,
                               architecture: Architecture) -> torch.Tensor:
    """The residual head's change of y (batch, outputs) with dry weight's (column 0) scaled
    by the crop, a + b * y_now[:, 0] (Architecture.dry_weight_relative); unchanged when off."""
    relative = architecture.dry_weight_relative
    if relative is None:
        return change
    crop = relative[0] + relative[1] * y_now[:, :1]
    s = architecture.dry_weight_saturation
    if s is not None:
        crop = -torch.expm1(-s * crop) / s
    return torch.cat([change[:, :1] * crop, change[:, 1:]], dim=1)


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
