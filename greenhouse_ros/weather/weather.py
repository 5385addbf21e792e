"""The one Weather type: the 4 disturbances in model units on a regular 900 s grid (SPEC §2)."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timedelta

import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.errors import ConfigError, WeatherFormatError
from greenhouse_ros.plant.integrate import STEP_S
from greenhouse_ros.plant.names import DISTURBANCE_NAMES, UNITS

# Plausible outdoor ranges in model units; a value outside is a corrupt record, not weather.
VALID_RANGE = {
    'd_rad': (0.0, 1500.0),      # W m-2
    'd_co2': (1.5e-4, 4e-3),     # kg m-3 (about 80 to 2200 ppm)
    'd_temp': (-40.0, 60.0),     # °C
    'd_hum': (0.0, 0.06),        # kg m-3
}

NIGHT_RADIATION = 10.0
"""Below this global radiation [W m-2] a step counts as night (SPEC §3, §6)."""


@dataclass(frozen=True)
class Weather:
    """Disturbances d (N, 4) [W m-2, kg m-3, °C, kg m-3], row k at time start + k * step_s.

    `start` is the UTC time of row 0, or None when the record's calendar origin is unknown.
    """

    d: NDArray[np.float64]
    start: datetime | None
    source: str
    step_s: float = STEP_S

    def __post_init__(self) -> None:
        d = np.asarray(self.d, dtype=float)
        if d.ndim != 2 or d.shape[1] != 4 or d.shape[0] < 1:
            raise WeatherFormatError(f'{self.source}: d has shape {d.shape}, expected (N, 4)')
        for j, name in enumerate(DISTURBANCE_NAMES):
            low, high = VALID_RANGE[name]
            bad = np.flatnonzero(~np.isfinite(d[:, j]) | (d[:, j] < low) | (d[:, j] > high))
            if bad.size:
                k = int(bad[0])
                raise WeatherFormatError(
                    f'{self.source}: row {k}: {name}={float(d[k, j])!r} {UNITS[name]} is outside '
                    f'[{low}, {high}] ({bad.size} such rows)')
        d.setflags(write=False)
        object.__setattr__(self, 'd', d)

    def __len__(self) -> int:
        return int(self.d.shape[0])

    @property
    def time_s(self) -> NDArray[np.float64]:
        """Time of each row since `start` [s], (N,)."""
        return np.arange(len(self), dtype=np.float64) * np.float64(self.step_s)

    @property
    def days(self) -> float:
        return len(self) * self.step_s / 86400.0

    def forecast(self, k: int, n: int) -> NDArray[np.float64]:
        """d(k), ..., d(k+n-1) as (n, 4); past the end of the record the last row is held."""
        rows = np.minimum(np.arange(k, k + n), len(self) - 1)
        return self.d[rows]

    def select(self, *, start: datetime | None = None, days: float | None = None) -> Weather:
        """The part of the record from `start` (default: its beginning) lasting `days`.

        Raises:
            ConfigError: start or days fall outside the record, or start is given for a record
                whose calendar origin is unknown.
        """
        first = 0
        if start is not None:
            if self.start is None:
                raise ConfigError(f'start={start:%Y-%m-%d}: {self.source} has no calendar '
                                  'origin; give the origin of its time column')
            offset_s = (start - self.start).total_seconds()
            first = int(round(offset_s / self.step_s))
            if not 0 <= first < len(self):
                end = self.start + timedelta(seconds=len(self) * self.step_s)
                raise ConfigError(f'start={start:%Y-%m-%d %H:%M}: outside {self.source} '
                                  f'({self.start:%Y-%m-%d %H:%M} to {end:%Y-%m-%d %H:%M})')
        count = len(self) - first
        if days is not None:
            if not days > 0:
                raise ConfigError(f'days={days!r}: must be > 0')
            count = int(round(days * 86400.0 / self.step_s))
            if first + count > len(self):
                raise ConfigError(f'days={days!r}: the record holds only '
                                  f'{(len(self) - first) * self.step_s / 86400.0:.2f} days '
                                  'from the chosen start')
        new_start = None if self.start is None else self.start + timedelta(
            seconds=first * self.step_s)
        return Weather(self.d[first:first + count], new_start, self.source, self.step_s)

    def is_night(self) -> NDArray[np.bool_]:
        """(N,) True where d_rad < 10 W m-2."""
        return self.d[:, 0] < NIGHT_RADIATION
