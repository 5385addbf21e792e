"""`greenhouse-ros back-off CHECKPOINT`: the margins the neural MPC plans with for a model.

A network's prediction errors are its own, so the margins that keep the plant inside the
bounds despite them, and the gain and mode of the offset-free correction by the model's last
errors (of the bounds, or of every stage's prediction), travel with the model, in its
checkpoint's JSON (checkpoints.BACK_OFF); a checkpoint that carries none plans with
NEURAL_MPC's (README, "Back-off"). Without options
this prints the back-off the neural MPC would plan with; with them it stores the given fields
over what the checkpoint carries.
"""

from __future__ import annotations

import argparse
from dataclasses import fields
from typing import Any

from greenhouse_ros.control.mpc_config import CORRECTION_MODES, MPCConfig
from greenhouse_ros.errors import ConfigError

MARGINS = (('--temp-c', 'temp_c', '°C above the temperature minimum'),
           ('--rh-pct', 'rh_pct', '%% RH below the RH maximum'),
           ('--temp-high-c', 'temp_high_c', '°C below the temperature maximum'),
           ('--co2-ppm', 'co2_ppm', 'ppm below the CO2 maximum'))
"""The command's options: (flag, BoundTightening field, what the margin is)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('checkpoint', metavar='CHECKPOINT',
                        help="a checkpoint (path without suffix), or 'gru' / 'lstm' for the "
                             'shipped one (shown only: the package is not written to)')
    for flag, name, what in MARGINS:
        parser.add_argument(flag, nargs=2, type=float, metavar=('FIRST', 'LAST'), dest=name,
                            help=f'margin at the first and the last stage [{what}]')
    parser.add_argument('--output-correction', type=float, metavar='GAIN',
                        dest='output_correction',
                        help="gain in [0, 1] of the offset-free correction by the model's "
                             'filtered one-step error (0: none; MPCConfig.output_correction)')
    parser.add_argument('--correction-mode', metavar='|'.join(CORRECTION_MODES),
                        dest='correction_mode',
                        help="where that correction goes: 'bounds' moves the soft bounds, "
                             "'window' adds the error to every stage's prediction, "
                             "'window_day_night' the error of daytime or of night steps by "
                             "each stage's part of the day (MPCConfig.correction_mode)")
    parser.add_argument('--clear', action='store_true',
                        help="remove the checkpoint's back-off: the neural MPC then plans "
                             "with NEURAL_MPC's")


def main(args: argparse.Namespace) -> int:
    from greenhouse_ros.learning.checkpoints import (BACK_OFF, checkpoint_files, read_back_off,
                                                     write_back_off)
    from greenhouse_ros.learning.default_models import DEFAULTS, default_checkpoint
    from greenhouse_ros.wiring import config_with_back_off, CORRECTION_MODE, OUTPUT_CORRECTION
    given: dict[str, Any] = {name: list(getattr(args, name)) for _, name, _ in MARGINS
                             if getattr(args, name) is not None}
    for name in (OUTPUT_CORRECTION, CORRECTION_MODE):
        if getattr(args, name) is not None:
            given[name] = getattr(args, name)
    shipped = args.checkpoint in DEFAULTS
    path = default_checkpoint(args.checkpoint) if shipped else args.checkpoint
    where = f'{checkpoint_files(path)[1]}: {BACK_OFF}'
    if (given or args.clear) and shipped:
        raise ConfigError(f'checkpoint={args.checkpoint!r}: the shipped model is part of the '
                          'package; give the path of a copy to change its back-off')
    if given and args.clear:
        raise ConfigError('--clear: with margins to set as well; give one or the other')
    back_off = {} if args.clear else {**read_back_off(path), **given}
    config = config_with_back_off(back_off, where)   # refuses a bad one before writing
    if given or args.clear:
        print(f'wrote {write_back_off(path, back_off)}')
    print(back_off_table(config, set(back_off)))
    return 0


def back_off_table(config: MPCConfig, carried: set[str]) -> str:
    """Markdown: each field of the back-off (the margins, then the correction's gain and
    mode), and whether the checkpoint carries it."""
    from greenhouse_ros.wiring import CORRECTION_MODE, OUTPUT_CORRECTION
    rows = ['| field | first stage (or value) | last stage | from |', '|---|---:|---:|---|']
    values = [(f.name, getattr(config.tightening, f.name)) for f in fields(config.tightening)]
    values += [(OUTPUT_CORRECTION, config.output_correction),
               (CORRECTION_MODE, config.correction_mode)]
    for name, value in values:
        first, last = value if isinstance(value, tuple) else (value, '')
        rows.append(f'| {name} | {first} | {last} | '
                    f'{"checkpoint" if name in carried else "default"} |')
    return '\n'.join(rows)
