"""Shared fixtures: where the third-party weather lives, and small weather records."""

from pathlib import Path
import signal
from typing import Callable

import pytest

SHARED_WEATHER = Path(__file__).resolve().parents[2] / 'shared' / 'weather'


@pytest.fixture
def shared_weather() -> Path:
    """../shared/weather, or a skip that says it is missing (it is present in CI)."""
    if not SHARED_WEATHER.is_dir():
        pytest.skip(f'{SHARED_WEATHER} is not present')
    return SHARED_WEATHER


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.fixture
def sigint_default() -> Callable[[], None]:
    """preexec_fn for a CLI process a test interrupts: a pytest started in the background of a
    script ignores SIGINT, its children inherit that, and Python then keeps ignoring it (nodes
    need nothing: rclpy installs its own handler)."""
    return _default_sigint
