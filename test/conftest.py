"""Shared fixtures: where the third-party weather lives, and small weather records."""

from pathlib import Path

import pytest

SHARED_WEATHER = Path(__file__).resolve().parents[2] / 'shared' / 'weather'


@pytest.fixture
def shared_weather() -> Path:
    """../shared/weather, or a skip that says it is missing (it is present in CI)."""
    if not SHARED_WEATHER.is_dir():
        pytest.skip(f'{SHARED_WEATHER} is not present')
    return SHARED_WEATHER
