"""The predictors shipped with the package (greenhouse_ros/models/), for the neural MPC."""

from __future__ import annotations

from pathlib import Path

from greenhouse_ros.errors import ConfigError
from greenhouse_ros.learning.checkpoints import load_checkpoint, Predictor

MODELS = Path(__file__).resolve().parents[1] / 'models'
DEFAULTS = {'gru': 'gru_default', 'lstm': 'lstm_default'}


def default_checkpoint(arch: str) -> Path:
    """Path (without suffix) of the shipped checkpoint of 'gru' or 'lstm'."""
    if arch not in DEFAULTS:
        raise ConfigError(f'arch={arch!r}: expected one of {", ".join(DEFAULTS)}')
    return MODELS / DEFAULTS[arch]


def load_default(arch: str) -> Predictor:
    return load_checkpoint(default_checkpoint(arch))
