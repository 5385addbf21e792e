"""Fit the monthly tables of the synthetic weather generator to the KNMI Schiphol records.

Usage: python tools/calibrate_synthetic_weather.py [../shared/weather/Amsterdam]
Prints the tables to paste into greenhouse_ros/weather/synthetic.py, and the remaining error.
"""

from datetime import datetime
from pathlib import Path
import sys

import numpy as np

from greenhouse_ros.weather import synthetic
from greenhouse_ros.weather.loaders import load_weather
from greenhouse_ros.weather.statistics import monthly_statistics

YEARS = range(2008, 2013)


SEEDS = range(4)  # pooled, so that the tables fit the climate rather than one seed's noise


def generated(tables, seeds=SEEDS):
    return monthly_statistics(*(synthetic.synthetic_weather(
        start=datetime(y, 1, 1), days=366 if y % 4 == 0 else 365, seed=seed, tables=tables)
        for y in YEARS for seed in seeds))


def main() -> None:
    folder = Path(sys.argv[1] if len(sys.argv) > 1 else '../shared/weather/Amsterdam')
    target = monthly_statistics(*(load_weather(folder / f'KNMI{y}.csv') for y in YEARS))
    tables = {name: np.array(getattr(synthetic, name), dtype=float) for name in (
        'CLEARNESS_MEAN', 'CLEARNESS_SPREAD', 'TEMP_MEAN_C', 'TEMP_RANGE_C', 'RH_MEAN_PCT')}
    for iteration in range(20):
        g = generated({k: tuple(v) for k, v in tables.items()})
        # Damped updates: neighbouring months share the interpolated tables.
        tables['CLEARNESS_MEAN'] = np.clip(tables['CLEARNESS_MEAN'] * (
            target.rad_mean_w_m2 / g.rad_mean_w_m2) ** 0.7, 0.1, 0.9)
        tables['CLEARNESS_SPREAD'] = np.clip(tables['CLEARNESS_SPREAD'] * (
            target.rad_daily_max_w_m2 / g.rad_daily_max_w_m2) ** 1.5, 0.02, 0.5)
        tables['TEMP_MEAN_C'] += target.temp_mean_c - g.temp_mean_c
        tables['TEMP_RANGE_C'] *= target.temp_daily_range_c / g.temp_daily_range_c
        tables['RH_MEAN_PCT'] += target.rh_mean_pct - g.rh_mean_pct
    g = generated({k: tuple(v) for k, v in tables.items()}, seeds=[0])
    for name, values in tables.items():
        print(f'{name} = ({", ".join(f"{v:.4g}" for v in values)})')
    for field in ('rad_mean_w_m2', 'rad_daily_max_w_m2', 'temp_mean_c', 'temp_daily_range_c',
                  'rh_mean_pct'):
        error = getattr(g, field) / getattr(target, field) - 1
        print(f'{field:22s} seed 0, worst relative error {np.abs(error).max():.3f}')


if __name__ == '__main__':
    main()
