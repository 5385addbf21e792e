"""Wiring shared by the CLI and the nodes: which weather and which controller a name means.

The core stages never choose their collaborators; this module (and only it) does.
"""

from __future__ import annotations

from datetime import datetime
from pathlib import Path

from greenhouse_ros.control import (EconomicMPC, MPCConfig, RuleBasedController,
                                    VanHentenPrediction)
from greenhouse_ros.control.base import Controller
from greenhouse_ros.errors import ConfigError
from greenhouse_ros.weather import DEFAULT_START, load_weather, synthetic_weather, Weather

CONTROLLERS = ('mpc', 'rule')
"""Controller names of the CLI and the nodes."""


def make_weather(source: str = 'synthetic', *, start: datetime | None = None,
                 days: float | None = 40.0, seed: int = 0) -> Weather:
    """'synthetic' (the embedded default) or a path to any supported weather file."""
    if source == 'synthetic':
        return synthetic_weather(start=start or DEFAULT_START, days=days or 40.0, seed=seed)
    return load_weather(Path(source), start=start, days=days)


def make_controller(name: str, *, horizon: int = 24, max_wall_time_s: float = 2.0) -> Controller:
    """A controller by name: 'mpc' (van Henten economic MPC) or 'rule' (thermostat)."""
    if name == 'mpc':
        return EconomicMPC(VanHentenPrediction(),
                           MPCConfig(horizon=horizon, max_wall_time_s=max_wall_time_s))
    if name == 'rule':
        return RuleBasedController()
    raise ConfigError(f'controller={name!r}: expected one of {", ".join(CONTROLLERS)}')


def scenario_name(weather: Weather) -> str:
    """A short human name: source file (or generator), start date and length."""
    source = Path(weather.source).name if weather.source[:9] != 'synthetic' else weather.source
    start = f' {weather.start:%Y-%m-%d}' if weather.start else ''
    return f'{source}{start} +{weather.days:g} d'
