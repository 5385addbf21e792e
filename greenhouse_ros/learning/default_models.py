"""The predictors shipped with the package (greenhouse_ros/models/), for the neural MPC."""

from __future__ import annotations

from pathlib import Path

from greenhouse_ros.errors import ConfigError
from greenhouse_ros.learning.checkpoints import load_checkpoint, Predictor

MODELS = Path(__file__).resolve().parents[1] / 'models'
DEFAULTS = {'gru': 'gru_more_weather_average', 'lstm': 'lstm_jacobian_young'}
"""The neural MPC's predictor of each family when none is given; others ship beside them
(models/MODEL_CARD.md). The GRU's, since 2026-12-25: `gru_more_weather_average`, the recipe
of `gru_seed_average` (below) on more data (KNMI 2011 and 2012 beside KNMI 2008, 2010 and
synthetic years 1-2) with RH's one-step error weighted 2 in its first command, the mean of
three second-command seeds (4-6) from a first model of seed 2, planning with a first-stage
temperature margin of 0.15 °C (with 0.12 °C it broke the temperature minimum on 1.34 % of
`paper-week`'s steps, the extra ones at dusk). A first model of seed 1 with its own three
seeds agreed: both above `gru_seed_average` on all four scenarios; the seed-2 one chosen by
the rule fixed before (the higher share on the three trained-on scenarios).
`gru_seed_average` (the GRU default of 2026-12-24, kept for comparison): the mean of the
weights (`greenhouse-ros average`) of three runs of `gru_dw_relative`'s recipe that differ
in the seed of their second command alone: roll-outs of the MPC's own prediction, then the
plant's one-step derivative with the young crop weighted and dry weight's change
proportional to the crop (`train --dry-weight-relative`), then roll-out epochs with that
term kept (young-crop pairs x30), the horizon sum of dry weight's response weighted 60 and
the pairs that step ventilation x5, CO2 x2.
`gru_dw_relative` (the GRU default of 2026-12-21: that recipe's seed 1) and
`gru_corrected_rollout` (for part of 2026-12-24: the recipe with its roll-out epochs on the
prediction as the offset-free correction corrects it, worse by its seeds' mean) ship for
comparison. The LSTM's: the same without the relative head, young-crop pairs x10 and the
dry-weight sum weighted 10 (heavier, it answered CO2 by day worse), no input weights, one
seed. `gru_input_weighted` (the GRU default of 2026-12-18: without the relative head; below
the thermostat on `paper-week`), `gru_dw_sum` (without the input weights),
`gru_jacobian_young` (dry-weight sum weighted 10), `gru_rollout` and `lstm_rollout`
(roll-outs alone), and `gru_jacobian` (the derivative without the young crop's weight) ship
for comparison."""


def default_checkpoint(arch: str) -> Path:
    """Path (without suffix) of the shipped checkpoint of 'gru' or 'lstm'."""
    if arch not in DEFAULTS:
        raise ConfigError(f'arch={arch!r}: expected one of {", ".join(DEFAULTS)}')
    return MODELS / DEFAULTS[arch]


def load_default(arch: str) -> Predictor:
    return load_checkpoint(default_checkpoint(arch))
