"""Weather stage: outdoor disturbances d in model units at 900 s (SPEC §2)."""

from greenhouse_ros.weather.loaders import load_weather
from greenhouse_ros.weather.synthetic import DEFAULT_START, synthetic_weather
from greenhouse_ros.weather.weather import NIGHT_RADIATION, Weather

__all__ = ['DEFAULT_START', 'NIGHT_RADIATION', 'Weather', 'load_weather', 'synthetic_weather']
