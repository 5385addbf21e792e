"""The embedded default weather: a seeded synthetic generator of Dutch outdoor weather.

Seasonal and daily cycles of radiation (clear-sky sun geometry at Schiphol, 52.3° N, times a
cloudiness that varies by day and within the day), temperature (monthly climate plus day-to-day
fronts and a diurnal cycle that is wider on sunny days), relative humidity coupled to the
temperature, and outdoor CO2 near 400 ppm with a small night-time rise.

The monthly tables below were fitted to the KNMI Schiphol records 2008-2012 by
`tools/calibrate_synthetic_weather.py` (which prints them); they are climate statistics, not data.
"""

from __future__ import annotations

from datetime import datetime, timedelta

import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.errors import ConfigError
from greenhouse_ros.plant.integrate import STEP_S
from greenhouse_ros.weather.conversions import co2_ppm_to_density, rh_to_vapour_density
from greenhouse_ros.weather.weather import Weather

LATITUDE_DEG = 52.3
LONGITUDE_DEG = 4.77

DEFAULT_START = datetime(2014, 2, 9)
"""Start of the benchmark season of the public van Henten MPC studies."""

# Monthly tables, January first (see module docstring for their origin).
CLEARNESS_MEAN = (0.5701, 0.4855, 0.6581, 0.7387, 0.6655, 0.6926,
                  0.5563, 0.6467, 0.6167, 0.6077, 0.4712, 0.5593)
"""Mean daily cloudiness factor (fraction of clear-sky radiation) [-]."""
CLEARNESS_SPREAD = (0.1354, 0.1411, 0.1773, 0.2276, 0.1775, 0.1975,
                    0.2264, 0.2116, 0.1657, 0.2078, 0.1672, 0.1517)
"""Amplitude of the within-day cloud fluctuations [-]."""
TEMP_MEAN_C = (3.413, 2.684, 6.708, 10.55, 13.81, 15.88,
               18.13, 18.16, 14.8, 10.93, 7.615, 2.496)
"""Monthly mean temperature [°C]."""
TEMP_RANGE_C = (4.279, 4.773, 7.152, 8.863, 8.203, 8.389,
                7.123, 7.693, 7.227, 6.507, 4.557, 4.014)
"""Diurnal temperature range of an average day [°C]."""
TEMP_FRONT_STD_C = (3.9, 4.23, 2.82, 3.34, 3.48, 2.76, 2.61, 2.1, 2.22, 3.04, 3.4, 4.1)
"""Day-to-day standard deviation of the daily mean temperature (fronts) [°C]."""
RH_MEAN_PCT = (88.1, 85.35, 81.24, 73.27, 71.18, 74.81,
               75.03, 78.06, 80.95, 83.31, 89.84, 88.15)
"""Monthly mean relative humidity [%]."""

_DAY_FRONT_CORRELATION = 0.75      # day-to-day persistence of temperature fronts
_DAY_CLOUD_CORRELATION = 0.4       # day-to-day persistence of cloudiness
_DAY_CLOUD_STD = 0.22              # day-to-day spread of cloudiness [-]
_STEP_CLOUD_CORRELATION = 0.93     # per 15 min: passing clouds
_RH_PER_DEGREE = 2.5               # % RH drop per °C of diurnal warming
_RH_NOISE_PCT = 4.0


def _monthly(table: tuple[float, ...] | NDArray, day_of_year: NDArray) -> NDArray[np.float64]:
    """Periodic linear interpolation of a 12-value table placed at mid-months."""
    mid = (np.arange(12) + 0.5) * 365.25 / 12
    values = np.asarray(table, dtype=float)
    return np.interp(day_of_year, np.r_[mid[-1] - 365.25, mid, mid[0] + 365.25],
                     np.r_[values[-1], values, values[0]])


def ar1(rng: np.random.Generator, n: int, rho: float) -> NDArray[np.float64]:
    """Unit-variance AR(1) sequence."""
    z = rng.standard_normal(n)
    out = np.empty(n)
    out[0] = z[0]
    scale = np.sqrt(1 - rho ** 2)
    for i in range(1, n):
        out[i] = rho * out[i - 1] + scale * z[i]
    return out


def clear_sky_radiation(day_of_year: NDArray, hour_utc: NDArray) -> NDArray[np.float64]:
    """Clear-sky global radiation at Schiphol [W m-2] (Haurwitz's model, no calendar: UTC)."""
    declination = np.radians(23.44) * np.sin(2 * np.pi * (284 + day_of_year) / 365.0)
    hour_angle = np.radians(15.0 * (hour_utc + LONGITUDE_DEG / 15.0 - 12.0))
    lat = np.radians(LATITUDE_DEG)
    cos_zenith = (np.sin(lat) * np.sin(declination)
                  + np.cos(lat) * np.cos(declination) * np.cos(hour_angle))
    up = cos_zenith > 0.01
    return np.where(up, 1098.0 * cos_zenith * np.exp(-0.057 / np.where(up, cos_zenith, 1.0)),
                    0.0)


def synthetic_weather(*, start: datetime = DEFAULT_START, days: float = 40.0, seed: int = 0,
                      step_s: float = STEP_S, tables: dict[str, tuple[float, ...]] | None = None
                      ) -> Weather:
    """Generate `days` of Dutch outdoor weather from `start` (UTC), deterministically.

    Each calendar year is generated whole from its own random stream (seed, year), so a season
    is the same piece of its year however it is cut.

    Args:
        start: first time of the record (UTC).
        days: length [days].
        seed: random seed.
        step_s: grid [s].
        tables: overrides of the monthly tables by name (for calibration).

    Returns:
        Weather with d (N, 4) in model units.
    """
    if not days > 0:
        raise ConfigError(f'days={days!r}: must be > 0')
    count = int(round(days * 86400.0 / step_s))
    year0 = datetime(start.year, 1, 1)
    skip = int(round((start - year0).total_seconds() / step_s))
    years: list[NDArray[np.float64]] = []
    year = start.year
    while sum(len(y) for y in years) < skip + count:
        years.append(_generate_year(year, seed, step_s, tables))
        year += 1
    d = np.concatenate(years)[skip:skip + count]
    return Weather(d, start, f'synthetic(seed={seed})', step_s)


def _generate_year(year: int, seed: int, step_s: float,
                   tables: dict[str, tuple[float, ...]] | None) -> NDArray[np.float64]:
    """One calendar year of disturbances (n, 4) from the random stream (seed, year)."""
    t = {'CLEARNESS_MEAN': CLEARNESS_MEAN, 'CLEARNESS_SPREAD': CLEARNESS_SPREAD,
         'TEMP_MEAN_C': TEMP_MEAN_C, 'TEMP_RANGE_C': TEMP_RANGE_C,
         'TEMP_FRONT_STD_C': TEMP_FRONT_STD_C, 'RH_MEAN_PCT': RH_MEAN_PCT, **(tables or {})}
    year0 = datetime(year, 1, 1)
    n = int(round((datetime(year + 1, 1, 1) - year0).total_seconds() / step_s))
    rng = np.random.default_rng([seed, year])

    elapsed_s = np.arange(n) * step_s
    day_index = (elapsed_s // 86400).astype(int)
    n_days = int(day_index[-1]) + 1
    day_of_year = elapsed_s / 86400.0                      # 0-based, fractional
    hour_utc = (elapsed_s % 86400) / 3600.0
    day_mid_doy = np.arange(n_days) + 0.5

    # --- radiation: clear sky x daily cloudiness x passing clouds ---
    clearness_day = np.clip(_monthly(t['CLEARNESS_MEAN'], day_mid_doy)
                            + _DAY_CLOUD_STD * ar1(rng, n_days, _DAY_CLOUD_CORRELATION),
                            0.05, 1.0)
    clouds = _monthly(t['CLEARNESS_SPREAD'], day_of_year) * ar1(rng, n, _STEP_CLOUD_CORRELATION)
    clearness = np.clip(clearness_day[day_index] + clouds, 0.03, 1.0)
    radiation = clearness * clear_sky_radiation(day_of_year, hour_utc)

    # --- temperature: monthly climate + fronts (zero mean in each month) + diurnal cycle ---
    fronts_day = _monthly(t['TEMP_FRONT_STD_C'], day_mid_doy) * ar1(
        rng, n_days, _DAY_FRONT_CORRELATION)
    fronts = np.interp(day_of_year, day_mid_doy, fronts_day)
    dates = [year0 + timedelta(days=i) for i in range(n_days)]
    month_of_step = np.array([date.month for date in dates])[day_index]
    for m in np.unique(month_of_step):
        fronts[month_of_step == m] -= fronts[month_of_step == m].mean()
    sunny = clearness_day / _monthly(t['CLEARNESS_MEAN'], day_mid_doy)
    diurnal_range = _monthly(t['TEMP_RANGE_C'], day_of_year) * (0.4 + 0.6 * sunny[day_index])
    solar_hour = hour_utc + LONGITUDE_DEG / 15.0
    diurnal = 0.5 * diurnal_range * np.cos(2 * np.pi * (solar_hour - 14.5) / 24.0)
    temp = _monthly(t['TEMP_MEAN_C'], day_of_year) + fronts + diurnal

    # --- humidity: drier when the day warms up, moister in cold fronts ---
    rh = (_monthly(t['RH_MEAN_PCT'], day_of_year) - _RH_PER_DEGREE * diurnal
          + _RH_NOISE_PCT * ar1(rng, n, 0.95))
    rh = np.clip(rh, 20.0, 100.0)

    # --- CO2: about 400 ppm, a little higher at night (respiration, stable air) ---
    ppm = 400.0 + 15.0 * np.cos(2 * np.pi * (solar_hour - 4.0) / 24.0)

    return np.column_stack([radiation, co2_ppm_to_density(temp, ppm), temp,
                            rh_to_vapour_density(temp, rh)])
