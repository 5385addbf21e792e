"""Loaders for the weather formats of ../shared/weather, resampled to the 900 s grid.

Formats (weather/README): GreenLight/KNMI CSV (9 columns, 300 s), the WUR glasshouse 2014 CSV
(6 columns, no header), Bleiswijk CSV already in van Henten units (3 header rows), the SEL2000
reference year CSV (hourly), and a (4, N) npy array already in model units at 900 s.
Every error names the file, the line and the value.
"""

from __future__ import annotations

import csv
from datetime import datetime, timedelta
from pathlib import Path
import re
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.errors import WeatherFormatError
from greenhouse_ros.plant.integrate import STEP_S
from greenhouse_ros.weather.conversions import co2_ppm_to_density, rh_to_vapour_density
from greenhouse_ros.weather.weather import Weather

# Raw-column plausibility, checked per line before conversion: (min, max) per quantity.
RAW_RANGE = {
    'radiation W m-2': (-1.0, 1500.0),
    'temperature °C': (-40.0, 60.0),
    'RH %': (0.0, 105.0),
    'CO2 ppm': (100.0, 3000.0),
    'CO2 kg m-3': (1.5e-4, 4e-3),
    'humidity kg m-3': (0.0, 0.06),
}


def _origin_from_name(path: Path) -> datetime | None:
    """Calendar origin of the time column, from the file names weather/README documents."""
    name = path.name
    if m := re.match(r'(?:KNMI|GL)(\d{4})\.csv$', name):
        return datetime(int(m.group(1)), 1, 1)          # seconds since Jan 1 of that year
    if m := re.match(r'outdoorWeatherWurGlas(\d{4})\.csv$', name):
        return datetime(int(m.group(1)), 1, 10)         # the trace starts on Jan 10
    if m := re.match(r'Bleiswijk_evh_from_(\d{4})(\d{2})(\d{2})\.csv$', name):
        return datetime(int(m.group(1)), int(m.group(2)), int(m.group(3)))
    if name == 'disturbances.npy':
        return datetime(2014, 1, 10)                    # the WUR 2014 trace at 900 s
    if name == 'seljaar.csv':
        return datetime(2000, 1, 1)                     # reference year SEL2000
    return None


def _read_rows(path: Path, *, skip: int,
               columns: int) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Numeric rows of a CSV after `skip` header records, and the line number of each row."""
    rows: list[list[float]] = []
    lines: list[int] = []
    with path.open(newline='', encoding='utf-8', errors='replace') as f:
        reader = csv.reader(f)
        for _ in range(skip):
            next(reader, None)
        for record in reader:
            if not record or all(not c.strip() for c in record):
                continue
            if len(record) != columns:
                raise WeatherFormatError(f'{path}:{reader.line_num}: {len(record)} columns, '
                                         f'expected {columns}')
            try:
                rows.append([float(c) for c in record])
                lines.append(reader.line_num)
            except ValueError:
                bad = next(c for c in record if not _is_float(c))
                raise WeatherFormatError(
                    f'{path}:{reader.line_num}: {bad!r} is not a number') from None
    if not rows:
        raise WeatherFormatError(f'{path}: no data rows')
    return np.array(rows), np.array(lines)


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _check(path: Path, lines: NDArray[np.int64], t: NDArray[np.float64],
           columns: dict[str, NDArray[np.float64]]) -> None:
    steps = np.diff(t)
    bad = np.flatnonzero(~np.isfinite(t[1:]) | (steps <= 0))
    if bad.size:
        i = int(bad[0]) + 1
        raise WeatherFormatError(f'{path}:{lines[i]}: time {float(t[i])!r} s does not '
                                 f'increase (previous {float(t[i - 1])!r} s)')
    for quantity, values in columns.items():
        low, high = RAW_RANGE[quantity]
        name, unit = quantity.split(' ', 1)
        bad = np.flatnonzero(~np.isfinite(values) | (values < low) | (values > high))
        if bad.size:
            i = int(bad[0])
            raise WeatherFormatError(f'{path}:{lines[i]}: {name}={float(values[i])!r} '
                                     f'{unit} is outside '
                                     f'[{low}, {high}]')


def _model_units(rad: NDArray, temp: NDArray, rh: NDArray, ppm: NDArray) -> NDArray[np.float64]:
    return np.column_stack([np.maximum(rad, 0.0), co2_ppm_to_density(temp, ppm), temp,
                            rh_to_vapour_density(temp, np.minimum(rh, 100.0))])


def _greenlight(path: Path) -> tuple[NDArray, NDArray]:
    a, lines = _read_rows(path, skip=1, columns=9)
    t, rad, temp, ppm, rh = a[:, 0], a[:, 1], a[:, 3], a[:, 6], a[:, 8]
    _check(path, lines, t, {'radiation W m-2': rad, 'temperature °C': temp, 'CO2 ppm': ppm,
                            'RH %': rh})
    return t, _model_units(rad, temp, rh, ppm)


def _wur(path: Path) -> tuple[NDArray, NDArray]:
    a, lines = _read_rows(path, skip=0, columns=6)
    t, rad, temp, rh, ppm = a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 5]
    _check(path, lines, t, {'radiation W m-2': rad, 'temperature °C': temp, 'RH %': rh,
                            'CO2 ppm': ppm})
    return t, _model_units(rad, temp, rh, ppm)


def _van_henten_csv(path: Path) -> tuple[NDArray, NDArray]:
    a, lines = _read_rows(path, skip=3, columns=5)
    t, temp, hum, co2, rad = a.T
    _check(path, lines, t, {'temperature °C': temp, 'humidity kg m-3': hum,
                            'CO2 kg m-3': co2, 'radiation W m-2': rad})
    return t, np.column_stack([np.maximum(rad, 0.0), co2, temp, hum])


def _seljaar(path: Path) -> tuple[NDArray, NDArray]:
    a, lines = _read_rows(path, skip=1, columns=9)
    t, rad, temp, rh = a[:, 0], a[:, 1], a[:, 3], a[:, 8]
    _check(path, lines, t, {'radiation W m-2': rad, 'temperature °C': temp, 'RH %': rh})
    # The reference year's constant 320 ppm is replaced by today's 400 ppm (weather/README).
    return t, _model_units(rad, temp, rh, np.full_like(t, 400.0))


def _sniff(path: Path) -> Callable[[Path], tuple[NDArray, NDArray]]:
    with path.open(encoding='utf-8', errors='replace') as f:
        head = f.readline().strip()
    if 'global radiation' in head:
        return _greenlight
    if head.startswith('Time,V_T'):
        return _van_henten_csv
    if head.startswith('"t'):
        return _seljaar
    if head and _is_float(head.split(',')[0]):
        return _wur
    raise WeatherFormatError(f'{path}:1: unknown weather format (header {head[:60]!r})')


def _resample(t: NDArray, d: NDArray, step_s: float) -> tuple[float, NDArray[np.float64]]:
    """Linear interpolation onto multiples of step_s inside [t0, t_end]."""
    t_first = np.ceil(t[0] / step_s) * step_s
    grid = np.arange(t_first, t[-1] + 1e-9, step_s)
    if grid.size == 0:
        raise WeatherFormatError(f'record spans {t[-1] - t[0]} s, less than one {step_s} s step')
    return float(t_first), np.column_stack([np.interp(grid, t, d[:, j]) for j in range(4)])


def load_weather(path: str | Path, *, origin: datetime | None = None,
                 start: datetime | None = None, days: float | None = None,
                 step_s: float = STEP_S) -> Weather:
    """Read a weather file of any supported format as a Weather on a `step_s` grid.

    Args:
        path: the file; its format is recognised from its content (npy by suffix).
        origin: calendar time at which the file's time column is 0; inferred for the file
            names of ../shared/weather when not given.
        start: first time to keep (UTC); default the beginning of the record.
        days: season length to keep [days]; default the rest of the record.
        step_s: grid of the result [s].

    Raises:
        FileNotFoundError: there is no such file.
        WeatherFormatError: wrong column count, non-numeric or out-of-range values,
            non-monotonic time (the message names file, line and value).
        ConfigError: start/days outside the record.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f'weather file not found: {path}')
    origin = origin or _origin_from_name(path)
    if path.suffix == '.npy':
        d = _load_npy(path)
        if step_s != STEP_S:
            raise WeatherFormatError(f'{path}: npy records are at {STEP_S} s, not {step_s} s')
        t0 = 0.0
    else:
        t, raw = _sniff(path)(path)
        t0, d = _resample(t, raw, step_s)
    weather = Weather(d, None if origin is None else origin + timedelta(seconds=t0),
                      str(path), step_s)
    return weather.select(start=start, days=days) if (start or days) else weather


def _load_npy(path: Path) -> NDArray[np.float64]:
    try:
        a = np.load(path, allow_pickle=False)
    except ValueError as e:
        raise WeatherFormatError(f'{path}: not a numeric npy array ({e})') from None
    if a.ndim != 2 or 4 not in a.shape:
        raise WeatherFormatError(f'{path}: array of shape {a.shape}, expected (4, N)')
    return np.asarray(a.T if a.shape[0] == 4 else a, dtype=float)
