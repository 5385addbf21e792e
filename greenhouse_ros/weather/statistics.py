"""Monthly climate statistics of a Weather record, to compare records and the synthetic default."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import timedelta

import numpy as np

from greenhouse_ros.errors import ConfigError
from greenhouse_ros.weather.conversions import vapour_density_to_rh
from greenhouse_ros.weather.weather import Weather

STATISTICS = ('rad_mean_w_m2', 'rad_daily_max_w_m2', 'temp_mean_c', 'temp_daily_range_c',
              'rh_mean_pct')


@dataclass(frozen=True)
class MonthlyStatistics:
    """Per calendar month (index 0 = January): means and mean daily ranges of a record."""

    rad_mean_w_m2: np.ndarray
    """Mean global radiation [W m-2]."""
    rad_daily_max_w_m2: np.ndarray
    """Mean over days of the daily maximum radiation (= its daily range) [W m-2]."""
    temp_mean_c: np.ndarray
    """Mean outdoor temperature [°C]."""
    temp_daily_range_c: np.ndarray
    """Mean over days of (daily max - daily min) of temperature [°C]."""
    rh_mean_pct: np.ndarray
    """Mean relative humidity [%]."""


def monthly_statistics(*records: Weather) -> MonthlyStatistics:
    """Pool whole days of one or more records by calendar month (UTC days)."""
    sums: dict[str, list[list[float]]] = {name: [[] for _ in range(12)] for name in STATISTICS}
    for w in records:
        if w.start is None:
            raise ConfigError(f'{w.source}: monthly statistics need a calendar origin')
        per_day = int(round(86400 / w.step_s))
        offset = int(round((w.start - w.start.replace(hour=0, minute=0, second=0))
                           .total_seconds() / w.step_s))
        first = (per_day - offset) % per_day
        n_days = (len(w) - first) // per_day
        d = w.d[first:first + n_days * per_day].reshape(n_days, per_day, 4)
        rh = vapour_density_to_rh(d[..., 2], d[..., 3])
        day0 = w.start + timedelta(seconds=first * w.step_s)
        for i in range(n_days):
            m = (day0 + timedelta(days=i)).month - 1
            sums['rad_mean_w_m2'][m].append(d[i, :, 0].mean())
            sums['rad_daily_max_w_m2'][m].append(d[i, :, 0].max())
            sums['temp_mean_c'][m].append(d[i, :, 2].mean())
            sums['temp_daily_range_c'][m].append(np.ptp(d[i, :, 2]))
            sums['rh_mean_pct'][m].append(rh[i].mean())
    return MonthlyStatistics(**{
        name: np.array([np.mean(v) if v else np.nan for v in sums[name]]) for name in STATISTICS})
