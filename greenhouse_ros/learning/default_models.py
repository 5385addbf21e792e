"""The predictors shipped with the package (greenhouse_ros/models/), for the neural MPC."""

from __future__ import annotations

from pathlib import Path

from greenhouse_ros.errors import ConfigError
from greenhouse_ros.learning.checkpoints import load_checkpoint, Predictor

MODELS = Path(__file__).resolve().parents[1] / 'models'
DEFAULTS = {'gru': 'gru_input_weighted', 'lstm': 'lstm_jacobian_young'}
"""The neural MPC's predictor of each family when none is given; others ship beside them
(models/MODEL_CARD.md). Both defaults: trained on roll-outs of the MPC's own prediction, then
on the plant's one-step derivative with the young crop weighted, then roll-out epochs with
that term kept (young-crop pairs x30 for the GRU, x10 for the LSTM); the GRU's with the
horizon sum of dry weight's response weighted 60 (the LSTM's 10: heavier, it answered CO2 by
day worse) and the pairs that step ventilation x5, CO2 x2. `gru_dw_sum` (the same without the
input weights), `gru_jacobian_young` (dry-weight sum weighted 10), `gru_rollout` and
`lstm_rollout` (roll-outs alone), and `gru_jacobian` (the derivative without the young crop's
weight) ship for comparison, and `gru_dw_relative` (the GRU default's recipe with dry
weight's change proportional to the crop: its responses right and GRU24 above the thermostat
on `paper-week`, but more temperature violations and less gain on unseen weather)."""


def default_checkpoint(arch: str) -> Path:
    """Path (without suffix) of the shipped checkpoint of 'gru' or 'lstm'."""
    if arch not in DEFAULTS:
        raise ConfigError(f'arch={arch!r}: expected one of {", ".join(DEFAULTS)}')
    return MODELS / DEFAULTS[arch]


def load_default(arch: str) -> Predictor:
    return load_checkpoint(default_checkpoint(arch))
