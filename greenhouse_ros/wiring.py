"""Wiring shared by the CLI and the nodes: which weather and which controller a name means.

The core stages never choose their collaborators; this module (and only it) does.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields, replace
from datetime import datetime
import hashlib
from pathlib import Path
from typing import Any

from greenhouse_ros.control import (EconomicMPC, MPCConfig, RuleBasedController, RuleConfig,
                                    VanHentenPrediction)
from greenhouse_ros.control.base import Controller
from greenhouse_ros.control.constraints import BoundTightening
from greenhouse_ros.control.fallback import FallbackChain
from greenhouse_ros.control.mpc_config import CORRECTION_MODES
from greenhouse_ros.control.oracle import OracleConfig, OracleController
from greenhouse_ros.errors import ConfigError, require
from greenhouse_ros.weather import DEFAULT_START, load_weather, synthetic_weather, Weather

CONTROLLERS = ('mpc', 'gru', 'lstm', 'rule')
"""Controller names of the CLI and the nodes: the van Henten MPC, the neural MPCs with the
shipped (or a given) GRU / LSTM checkpoint, and the thermostat."""
NEURAL = ('gru', 'lstm')
OFFLINE = ('oracle',)
"""Controllers that need the whole scenario's weather before the first step: the in-process
loop only (`simulate`, `bench table`), not the ROS graph."""
NEURAL_MPC = MPCConfig(
    # PIQP (a sparse proximal interior point that ships with CasADi) solves the real-time
    # iteration's QP in 0.36 of HiGHS's time and to its tolerance, where HiGHS at 1e-3 is off
    # the exact QP solution by up to 6e-3 (README, "Where a step's time goes").
    solver='rti', hessian='gauss-newton', qp_solver='piqp', regularization=0.1,
    sqp_iterations=1, line_search_steps=3, parallel_threads=2, expand=False, tol=1e-4,
    # sqpmethod's step without its second Jacobian (control/rti.py): the same closed loop,
    # GRU24 5.459 on season-40 either way, in 0.7 of the time (bench/bench_mpc_profile.py).
    rti_method='direct',
    # Back-off: the plan keeps inside the temperature minimum and the RH maximum by a margin
    # for the network's prediction error (models/MODEL_CARD.md); the plant is scored on the
    # true bounds. The error grows along the roll-out (the GRU default of 2026-12-18: 0.07 °C
    # one step ahead, 0.37 °C after 24) and the plant lives only through the first stages of a
    # plan, so the margin grows too: 0.15 (now 0.22, below) -> 0.5 °C and 0.5 -> 1 % (sqrt of
    # the stage). Against the flat 0.5 °C / 1 % GRU24 gained 0.9-1.3 % of EPI on the 40-day
    # scenarios (4.892 -> 4.950 synthetic-40, 5.566 -> 5.616 season-40) with violations under
    # 0.3 %; 0.1 °C / 0.3 % at the first stage gave 1.0 % temperature violations (README,
    # "Back-off"). A network
    # trained on the plant's derivative (both defaults) lets the optimiser ride Tmax and the
    # CO2 maximum by day, and its small errors put the house just over them (the default GRU:
    # 2.5-6.7 % of the steps too hot, 9.6-11.3 % above 1000 ppm on the 40-day scenarios);
    # 0.2 °C and 15 ppm inside them take that to 0-4.4 % and 0.2-1.0 % for 0.5 % of EPI (a
    # margin growing from 0.1 °C / 10 ppm put more steps over them). By day only: at night
    # the MPC meets Tmax only on a warm night, and there the margin cost humid air (GRU24 on
    # the unseen bleiswijk-autumn: RH above 85 % on 3.88 % of the steps with it at night, 2.66 %
    # without; MPC24 2.32 %; the same EPI on the other 40-day scenarios; README, "Back-off").
    # The first stage's 0.22 °C (was 0.15) is for the GRU default since 2026-12-21,
    # `gru_dw_relative`: it heats no more than MPC24 and with 0.15 °C missed the night bound
    # at dusk on 1.1-1.7 % of the 40-day steps; 0.22 °C holds that to 0.3-0.4 % and keeps
    # 74-82 % of MPC24's gain (0.3 °C: 0.0-0.1 % and 72-79 %). The LSTM default did not need
    # it (1.6-8.6 points less of the gain with it), so it carries its own 0.15 °C in its
    # checkpoint (neural_mpc_config; models/MODEL_CARD.md); a model that carries none plans
    # with these. Since 2026-12-22 the GRU default carries its own too: the offset-free
    # correction, which holds the bound with 0.12 °C (inside the prediction at gain 0.25,
    # correction_mode 'window', since 2026-12-23; `gru_seed_average`, the default of
    # 2026-12-24, the mean of three seeds of that model's recipe, carries the same; the
    # default since 2026-12-25, `gru_more_weather_average`, the same with 0.15 °C: with 0.12 it
    # broke the temperature minimum on 1.34 % of paper-week's steps, the extra ones at dusk).
    tightening=BoundTightening(temp_c=(0.22, 0.5), rh_pct=(0.5, 1.0), temp_high_c=(0.2, 0.2),
                               co2_ppm=(15.0, 15.0), temp_high_at_night=False))
"""The neural MPC's solver settings (README, "Solvers": the measured trade-off behind them)."""


def neural_mpc_config(name: str, checkpoint: str | Path = '') -> MPCConfig:
    """NEURAL_MPC for the neural controller `name` ('gru' or 'lstm') predicting with
    `checkpoint` (default: the shipped one of `name`): the back-off the checkpoint carries
    (checkpoints.BACK_OFF, measured in closed loop for that model) over NEURAL_MPC's
    tightening, NEURAL_MPC itself where it carries none. The base of make_controller's and
    controller_identity's neural config; a caller that changes another setting starts from
    it (an explicit `mpc_config` is taken as given, back-off included)."""
    from greenhouse_ros.learning.checkpoints import BACK_OFF, checkpoint_files, read_back_off
    from greenhouse_ros.learning.default_models import default_checkpoint
    path = checkpoint or default_checkpoint(name)
    return config_with_back_off(read_back_off(path), f'{checkpoint_files(path)[1]}: {BACK_OFF}')


OUTPUT_CORRECTION = 'output_correction'
"""A back-off key that is no BoundTightening field: MPCConfig.output_correction, the gain of
the offset-free correction. Like a margin it answers one model's errors, so it travels with
the checkpoint."""
CORRECTION_MODE = 'correction_mode'
"""The other such key: MPCConfig.correction_mode, where that correction goes ('bounds' or
'window')."""


def config_with_back_off(back_off: Mapping[str, Any], where: str) -> MPCConfig:
    """NEURAL_MPC with `back_off` (BoundTightening fields as a checkpoint's JSON holds them,
    OUTPUT_CORRECTION and CORRECTION_MODE; any subset) over its tightening and correction.

    Raises:
        ConfigError: an unknown field, a bad value, or a margin that leaves no room inside
            the bounds, named under `where`.
    """
    if not back_off:
        return NEURAL_MPC
    correction = (OUTPUT_CORRECTION, CORRECTION_MODE)
    known = [f.name for f in fields(BoundTightening)] + list(correction)
    for name, value in back_off.items():
        require(name in known, f'{where}.{name}', value,
                f'not a back-off field; expected one of {", ".join(known)}')
    margins = {k: v for k, v in back_off.items() if k not in correction}
    changes: dict[str, Any] = {'tightening': NEURAL_MPC.tightening.with_values(margins, where)}
    if OUTPUT_CORRECTION in back_off:
        gain = back_off[OUTPUT_CORRECTION]
        require(isinstance(gain, (int, float)) and not isinstance(gain, bool)
                and 0.0 <= gain <= 1.0, f'{where}.{OUTPUT_CORRECTION}', gain,
                'a gain in [0, 1]')
        changes[OUTPUT_CORRECTION] = float(gain)
    if CORRECTION_MODE in back_off:
        mode = back_off[CORRECTION_MODE]
        require(mode in CORRECTION_MODES, f'{where}.{CORRECTION_MODE}', mode,
                f'one of {", ".join(CORRECTION_MODES)}')
        changes[CORRECTION_MODE] = mode
    try:
        return replace(NEURAL_MPC, **changes)
    except ConfigError as error:
        raise ConfigError(f'{where}: {error}') from None


def make_weather(source: str = 'synthetic', *, start: datetime | None = None,
                 days: float | None = 40.0, seed: int = 0) -> Weather:
    """'synthetic' (the embedded default) or a path to any supported weather file."""
    if source == 'synthetic':
        return synthetic_weather(start=start or DEFAULT_START, days=days or 40.0, seed=seed)
    return load_weather(Path(source), start=start, days=days)


def _mpc_configs(horizon: int, max_wall_time_s: float, neural: MPCConfig,
                 generated_code: bool = False) -> tuple[MPCConfig, MPCConfig]:
    """(the neural MPC's config: `neural`, the van Henten MPC's: its fallback with the
    neural one's bounds, a dataset episode varies them), at this horizon and wall
    time, the neural one's functions compiled where `generated_code` (the fallback's stay in
    the VM: it solves rarely, and a second build would double the start-up). One builder for
    make_controller and controller_identity, so that what a controller is built from and what
    its identity names cannot drift apart."""
    config = replace(neural, horizon=horizon, max_wall_time_s=max_wall_time_s)
    if generated_code:
        config = replace(config, generated_code=True)
    return config, MPCConfig(horizon=horizon, max_wall_time_s=max_wall_time_s,
                             bounds=config.bounds)


def _van_henten_mpc_config(horizon: int, max_wall_time_s: float,
                           generated_code: bool = False) -> MPCConfig:
    """The 'mpc' controller's config (IPOPT's derivatives compiled where `generated_code`)."""
    return MPCConfig(horizon=horizon, max_wall_time_s=max_wall_time_s,
                     generated_code=generated_code)


def make_controller(name: str, *, horizon: int = 24, max_wall_time_s: float = 2.0,
                    backend: str = 'casadi', checkpoint: str = '',
                    mpc_config: MPCConfig | None = None,
                    weather: Weather | None = None,
                    generated_code: bool = False) -> Controller:
    """A controller by name (CONTROLLERS or OFFLINE).

    Neural ones ('gru', 'lstm') predict with `checkpoint` (a path without suffix; default the
    shipped model) through `backend` ('casadi' or 'l4casadi'), solve with `mpc_config`
    (default: neural_mpc_config's, NEURAL_MPC with the checkpoint's back-off) and fall back
    to the van Henten MPC, then the thermostat. The 'oracle' plans the whole `weather` at
    once (control.oracle). `generated_code`: the MPC's NLP functions as compiled C
    (MPCConfig.generated_code; built once, minutes for a network MPC, then cached); 'rule'
    and 'oracle' have none to compile and ignore it.
    """
    if name == 'oracle':
        if weather is None:
            raise ConfigError("controller='oracle': needs the whole scenario's weather, so it "
                              'runs in-process only (simulate, bench table)')
        return OracleController(weather)
    if name == 'mpc':
        return EconomicMPC(VanHentenPrediction(),
                           _van_henten_mpc_config(horizon, max_wall_time_s, generated_code))
    if name == 'rule':
        return RuleBasedController()
    if name in NEURAL:
        # Imported here: torch takes seconds to load, and only neural controllers need it.
        from greenhouse_ros.learning.checkpoints import load_checkpoint
        from greenhouse_ros.learning.default_models import load_default
        from greenhouse_ros.learning.neural_prediction import NeuralPrediction
        predictor = load_checkpoint(checkpoint) if checkpoint else load_default(name)
        if predictor.architecture.arch != name:
            raise ConfigError(f'checkpoint={checkpoint!r}: holds a '
                              f'{predictor.architecture.arch}, not a {name}')
        config, fallback = _mpc_configs(horizon, max_wall_time_s,
                                        mpc_config or neural_mpc_config(name, checkpoint),
                                        generated_code)
        neural = EconomicMPC(NeuralPrediction(predictor, backend=backend), config)
        fallback_mpc = EconomicMPC(VanHentenPrediction(), fallback)
        backups: list[Controller] = [fallback_mpc, RuleBasedController()]
        return FallbackChain(neural, backups, ('van_henten_mpc', 'rule'))
    raise ConfigError(f'controller={name!r}: expected one of '
                      f'{", ".join(CONTROLLERS + OFFLINE)}')


def controller_identity(name: str, *, horizon: int = 24, max_wall_time_s: float = 2.0,
                        backend: str = 'casadi', checkpoint: str = '',
                        mpc_config: MPCConfig | None = None,
                        generated_code: bool = False) -> dict[str, str]:
    """What make_controller's controller of these arguments depends on, as text: its
    settings (the dataclasses' repr) and, for a neural one, the SHA-256 of its checkpoint's
    files and the back-end. Equal identities build the same controller from the same code;
    `bench table` reads a kept run back only when its identity is this one."""
    if name == 'oracle':
        return {'controller': name, 'settings': repr(OracleConfig())}
    if name == 'rule':
        return {'controller': name, 'settings': repr(RuleConfig())}
    if name == 'mpc':
        return {'controller': name, 'settings': repr(
            _van_henten_mpc_config(horizon, max_wall_time_s, generated_code))}
    if name in NEURAL:
        from greenhouse_ros.learning.checkpoints import checkpoint_files
        from greenhouse_ros.learning.default_models import default_checkpoint
        files = checkpoint_files(checkpoint or default_checkpoint(name))
        config, fallback = _mpc_configs(horizon, max_wall_time_s,
                                        mpc_config or neural_mpc_config(name, checkpoint),
                                        generated_code)
        return {'controller': name, 'settings': repr(config), 'backend': backend,
                'checkpoint': ' '.join(f'{f.name}:{hashlib.sha256(f.read_bytes()).hexdigest()}'
                                       for f in files),
                'fallback': repr(fallback)}
    raise ConfigError(f'controller={name!r}: expected one of '
                      f'{", ".join(CONTROLLERS + OFFLINE)}')


def controller_name(name: str, horizon: int) -> str:
    """The display name a controller reports: 'mpc24', 'gru12', 'rule', 'oracle' (as
    EconomicMPC.name)."""
    return name if name in ('rule', 'oracle') else f'{name}{horizon}'


def scenario_name(weather: Weather) -> str:
    """A short human name: source file (or generator), start date and length."""
    source = Path(weather.source).name if weather.source[:9] != 'synthetic' else weather.source
    start = f' {weather.start:%Y-%m-%d}' if weather.start else ''
    return f'{source}{start} +{weather.days:g} d'
