"""The predictors shipped with the package (greenhouse_ros/models/), for the neural MPC."""

from __future__ import annotations

from pathlib import Path

from greenhouse_ros.errors import ConfigError
from greenhouse_ros.learning.checkpoints import load_checkpoint, Predictor

MODELS = Path(__file__).resolve().parents[1] / 'models'
DEFAULTS = {'gru': 'gru_jacobian_young', 'lstm': 'lstm_rollout'}
"""The neural MPC's predictor of each family when none is given; others ship beside them
(models/MODEL_CARD.md). `gru_jacobian_young`: trained on roll-outs of the MPC's own
prediction, then on the plant's one-step derivative with the young crop weighted;
`lstm_rollout`: on roll-outs alone, because `lstm_jacobian_young` (the GRU's recipe) misses a
response gate (`learning.acceptance`). `gru_rollout`, the GRU default before, and
`gru_jacobian` (the derivative without the young crop's weight) ship for comparison."""


def default_checkpoint(arch: str) -> Path:
    """Path (without suffix) of the shipped checkpoint of 'gru' or 'lstm'."""
    if arch not in DEFAULTS:
        raise ConfigError(f'arch={arch!r}: expected one of {", ".join(DEFAULTS)}')
    return MODELS / DEFAULTS[arch]


def load_default(arch: str) -> Predictor:
    return load_checkpoint(default_checkpoint(arch))
