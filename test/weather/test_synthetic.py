"""The embedded synthetic weather: deterministic, physical, and Schiphol-like."""

from datetime import datetime

import numpy as np
import pytest

from greenhouse_ros.errors import ConfigError
from greenhouse_ros.weather import load_weather, synthetic_weather
from greenhouse_ros.weather.conversions import vapour_density_to_rh
from greenhouse_ros.weather.statistics import monthly_statistics, STATISTICS

YEARS = range(2008, 2013)


def test_deterministic_and_seeded():
    a = synthetic_weather(days=3)
    b = synthetic_weather(days=3)
    c = synthetic_weather(days=3, seed=1)
    np.testing.assert_array_equal(a.d, b.d)
    assert np.abs(a.d - c.d).max() > 1.0
    assert a.start == datetime(2014, 2, 9) and len(a) == 288


def test_a_season_is_the_same_however_it_is_cut():
    short = synthetic_weather(start=datetime(2014, 2, 9), days=2)
    long = synthetic_weather(start=datetime(2014, 1, 20), days=400)
    np.testing.assert_array_equal(short.d, long.select(start=datetime(2014, 2, 9), days=2).d)


def test_physical_cycles():
    w = synthetic_weather(start=datetime(2014, 1, 1), days=365)
    hours = (np.arange(len(w)) * 900 / 3600) % 24
    rad, temp = w.d[:, 0], w.d[:, 2]
    assert np.all(rad[(hours < 3) | (hours > 22)] == 0), 'no sun at night'
    assert rad.max() > 700
    june = slice(151 * 96, 181 * 96)
    december = slice(334 * 96, 365 * 96)
    assert rad[june].mean() > 5 * rad[december].mean()
    assert temp[june].mean() > temp[december].mean() + 8
    noon, dawn = np.isclose(hours, 13.5), np.isclose(hours, 4.5)
    assert temp[noon].mean() > temp[dawn].mean() + 3, 'afternoons are warmer than dawns'
    rh = vapour_density_to_rh(temp, w.d[:, 3])
    assert 20 <= rh.min() and rh.max() <= 100.0 + 1e-9
    assert np.corrcoef(temp[june] - temp[june].mean(), rh[june])[0, 1] < -0.3
    ppm = w.d[:, 1] * 8.3144598 * (temp + 273.15) / (101325 * 1e-6 * 44.01e-3)
    assert 380 < ppm.min() and ppm.max() < 420


def test_rejects_a_non_positive_length():
    with pytest.raises(ConfigError, match='days=0'):
        synthetic_weather(days=0)


@pytest.mark.slow
def test_monthly_statistics_are_within_15_percent_of_schiphol(shared_weather):
    record = monthly_statistics(*(load_weather(shared_weather / 'Amsterdam' / f'KNMI{y}.csv')
                                  for y in YEARS))
    synthetic = monthly_statistics(*(synthetic_weather(
        start=datetime(y, 1, 1), days=366 if y % 4 == 0 else 365) for y in YEARS))
    for name in STATISTICS:
        ratio = getattr(synthetic, name) / getattr(record, name)
        worst = int(np.argmax(np.abs(ratio - 1)))
        assert np.all(np.abs(ratio - 1) <= 0.15), (
            f'{name}: month {worst + 1} is {100 * (ratio[worst] - 1):+.1f} % off '
            f'({getattr(synthetic, name)[worst]:.2f} vs {getattr(record, name)[worst]:.2f})')
