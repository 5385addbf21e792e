"""Named benchmark scenarios (config/scenarios/<name>.yaml): which weather, from when, how long.

A scenario file holds `weather` ('synthetic' or a weather file; a relative path is taken from
the working directory), `start` (YYYY-MM-DD), `days`, and optionally `seed` and `description`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


from greenhouse_ros.config_files import named_file, read_mapping
from greenhouse_ros.errors import require
from greenhouse_ros.graph_config import parse_start
from greenhouse_ros.weather import Weather
from greenhouse_ros.wiring import make_weather

SCENARIOS = ('paper-week', 'season-40', 'synthetic-40', 'bleiswijk-autumn', 'synthetic')
"""The scenarios shipped with the package (README, "Neural MPC")."""


@dataclass(frozen=True)
class ScenarioConfig:
    name: str
    weather: str
    start: str
    days: float
    seed: int = 0
    description: str = ''

    def __post_init__(self) -> None:
        require(self.days > 0, 'days', self.days, '> 0')
        parse_start(self.start)   # raises ConfigError naming `start`

    def make_weather(self) -> Weather:
        return make_weather(self.weather, start=parse_start(self.start), days=self.days,
                            seed=self.seed)


def scenario_path(name: str) -> Path:
    """The file of a scenario name, or the path itself if it is a file."""
    return named_file(name, 'scenarios', 'scenario', SCENARIOS)


def load_scenario(name: str) -> ScenarioConfig:
    path = scenario_path(name)
    data = read_mapping(path, {'weather', 'start', 'days', 'seed', 'description'},
                        required=('weather', 'start', 'days'))
    return ScenarioConfig(name=path.stem, weather=str(data['weather']),
                          start=str(data['start']), days=float(data['days']),
                          seed=int(data.get('seed', 0)),
                          description=str(data.get('description', '')))
