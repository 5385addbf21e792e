"""Weather loaders: every shared format, unit conversions, season selection, corrupt files."""

from datetime import datetime

import numpy as np
import pytest

from greenhouse_ros.errors import ConfigError, WeatherFormatError
from greenhouse_ros.weather import load_weather
from greenhouse_ros.weather.conversions import (co2_ppm_to_density, rh_to_vapour_density,
                                                vapour_density_to_rh)

GREENLIGHT_HEADER = ('time,global radiation,wind speed,air temperature,sky temperature,??,'
                     'CO2 concentration,day number,RH\n')


def greenlight_rows(n=12, step=300.0, temp=5.0):
    # time, radiation, wind, temperature, sky temperature, ??, CO2 ppm, day number, RH
    return ''.join(f'{k * step},{10.0 * (k % 100)},2.0,{temp + 0.1 * (k % 50)},0,0,400,0,80\n'
                   for k in range(n))


@pytest.mark.parametrize('relative, rows, start', [
    ('Amsterdam/KNMI2008.csv', 35132, datetime(2008, 1, 1)),
    ('Amsterdam/KNMI2012.csv', 35132, datetime(2012, 1, 1)),
    ('Bleiswijk/GL2009.csv', 7043, datetime(2009, 10, 19, 15, 15)),
    ('Bleiswijk/GL2010.csv', 5209, datetime(2010, 1, 1)),
    ('Bleiswijk/Bleiswijk_evh_from_20091020.csv', 10656, datetime(2009, 10, 20)),
    ('Seljaar/seljaar.csv', 35036, datetime(2000, 1, 1, 1)),
    ('WurGlas2014/outdoorWeatherWurGlas2014.csv', 31104, datetime(2014, 1, 10)),
    ('vanHenten_disturbances/disturbances.npy', 31104, datetime(2014, 1, 10)),
])
def test_every_shared_format_loads_at_900_s(shared_weather, relative, rows, start):
    w = load_weather(shared_weather / relative)
    assert len(w) == rows and w.start == start and w.step_s == 900.0
    assert np.all(w.d[:, 0] >= 0) and np.all(np.isfinite(w.d))
    ppm = w.d[:, 1] * 8.3144598 * (w.d[:, 2] + 273.15) / (101325 * 1e-6 * 44.01e-3)
    assert 300 < np.median(ppm) < 500


def test_knmi_conversion_follows_the_readme(shared_weather):
    w = load_weather(shared_weather / 'Amsterdam' / 'KNMI2008.csv')
    # The first data row: radiation 0, T 5.0 °C, RH 99 %, CO2 400 ppm; row 1 is t = 900 s.
    np.testing.assert_allclose(w.d[0], [0.0, co2_ppm_to_density(5.0, 400.0), 5.0,
                                        rh_to_vapour_density(5.0, 99.0)], rtol=1e-12)
    np.testing.assert_allclose(w.d[1, 2], 4.875, rtol=1e-12)


def test_converted_greenlight_file_matches_the_van_henten_units_file(shared_weather):
    # weather/README: rh2vaporDens/co2ppm2dens on GL2009 reproduce Bleiswijk_evh.
    gl = load_weather(shared_weather / 'Bleiswijk' / 'GL2009.csv')
    evh = load_weather(shared_weather / 'Bleiswijk' / 'Bleiswijk_evh_from_20091020.csv')
    start = datetime(2009, 10, 21)
    a, b = gl.select(start=start, days=30), evh.select(start=start, days=30)
    rel = np.abs(a.d[:, 3] / b.d[:, 3] - 1)
    assert np.median(rel) < 1e-4, f'median relative humidity difference {np.median(rel):.2e}'
    np.testing.assert_allclose(a.d[:, 2], b.d[:, 2], atol=1e-4)   # evh is float32


def test_wur_csv_and_npy_agree_on_the_benchmark_season(shared_weather):
    kwargs = {'start': datetime(2014, 2, 9), 'days': 40}
    wur = shared_weather / 'WurGlas2014' / 'outdoorWeatherWurGlas2014.csv'
    csv = load_weather(wur, **kwargs)
    npy = load_weather(shared_weather / 'vanHenten_disturbances' / 'disturbances.npy', **kwargs)
    assert len(csv) == len(npy) == 3840
    np.testing.assert_allclose(csv.d.mean(axis=0), npy.d.mean(axis=0), rtol=0.01)
    assert csv.start == datetime(2014, 2, 9)


def test_resampling_interpolates_hourly_data(tmp_path):
    path = tmp_path / 'KNMI2001.csv'
    path.write_text(GREENLIGHT_HEADER + greenlight_rows(n=4, step=3600.0))
    w = load_weather(path)
    assert len(w) == 13 and w.start == datetime(2001, 1, 1)
    np.testing.assert_allclose(w.d[:5, 0], [0.0, 2.5, 5.0, 7.5, 10.0])


def test_conversions_round_trip():
    temp = np.linspace(-10, 35, 10)
    rh = np.linspace(30, 100, 10)
    np.testing.assert_allclose(vapour_density_to_rh(temp, rh_to_vapour_density(temp, rh)), rh)
    assert 7.0e-4 < co2_ppm_to_density(10.0, 400.0) < 8.0e-4


@pytest.mark.parametrize('content, message', [
    (GREENLIGHT_HEADER + greenlight_rows(3) + '900.0,1,2,3,4,5\n', r':5: 6 columns, expected 9'),
    (GREENLIGHT_HEADER + greenlight_rows(3) + '600.0,0,2,5,0,0,400,0,80\n',
     r':5: time 600.0 s does not increase \(previous 600.0 s\)'),
    (GREENLIGHT_HEADER + greenlight_rows(2) + '600.0,0,2,99.5,0,0,400,0,80\n',
     r':4: temperature=99.5 °C is outside \[-40.0, 60.0\]'),
    (GREENLIGHT_HEADER + greenlight_rows(2) + '600.0,0,2,5,0,0,400,0,180\n',
     r':4: RH=180.0 % is outside'),
    (GREENLIGHT_HEADER + greenlight_rows(2) + '600.0,-50,2,5,0,0,400,0,80\n',
     r':4: radiation=-50.0 W m-2 is outside'),
    (GREENLIGHT_HEADER + '0.0,0,2,five,0,0,400,0,80\n', r":2: 'five' is not a number"),
    ('0,0,7.5,74.1,10,437\n300,0,7.5,74.1,10,437\n600,0,7.5,74.1,10,99999\n',
     r':3: CO2=99999.0 ppm is outside'),
    ('hello,world\n', r':1: unknown weather format'),
    (GREENLIGHT_HEADER, r'no data rows'),
])
def test_corrupt_files_name_line_and_value(tmp_path, content, message):
    path = tmp_path / 'weather.csv'
    path.write_text(content)
    with pytest.raises(WeatherFormatError, match=message):
        load_weather(path)


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match='weather file not found: .*nowhere.csv'):
        load_weather(tmp_path / 'nowhere.csv')


def test_npy_of_the_wrong_shape_is_rejected(tmp_path):
    path = tmp_path / 'bad.npy'
    np.save(path, np.zeros((3, 10)))
    with pytest.raises(WeatherFormatError, match=r'shape \(3, 10\), expected \(4, N\)'):
        load_weather(path)
    np.save(path, np.vstack([np.zeros(10), np.full(10, 7.5e-4), np.full(10, 99.0),
                             np.full(10, 0.005)]))
    with pytest.raises(WeatherFormatError, match=r'row 0: d_temp=99.0 °C is outside'):
        load_weather(path)


def test_season_selection_and_its_errors(tmp_path):
    path = tmp_path / 'KNMI2001.csv'
    path.write_text(GREENLIGHT_HEADER + greenlight_rows(n=3 * 96 * 2 + 1))   # two days
    w = load_weather(path, start=datetime(2001, 1, 1, 12), days=0.5)
    assert len(w) == 48 and w.start == datetime(2001, 1, 1, 12)
    assert w.d[0, 0] == pytest.approx(10.0 * (144 % 100))   # 144 rows of 300 s in
    with pytest.raises(ConfigError, match='start=2001-03-01 00:00: outside'):
        load_weather(path, start=datetime(2001, 3, 1))
    with pytest.raises(ConfigError, match='days=5: the record holds only 1.51 days'):
        load_weather(path, start=datetime(2001, 1, 1, 12), days=5)
    anonymous = tmp_path / 'weather.csv'
    anonymous.write_text(path.read_text())
    with pytest.raises(ConfigError, match='no calendar origin'):
        load_weather(anonymous, start=datetime(2001, 1, 1))
    assert load_weather(anonymous, origin=datetime(2001, 1, 1),
                        start=datetime(2001, 1, 2)).start == datetime(2001, 1, 2)


def test_forecast_holds_the_last_row_past_the_end(tmp_path):
    path = tmp_path / 'KNMI2001.csv'
    path.write_text(GREENLIGHT_HEADER + greenlight_rows(n=7))
    w = load_weather(path)
    f = w.forecast(1, 4)
    assert f.shape == (4, 4)
    assert len(w) == 3
    np.testing.assert_array_equal(f, w.d[[1, 2, 2, 2]])
