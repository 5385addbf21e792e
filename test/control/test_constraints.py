"""Input limits (box, rate, night CO2) and the day/night output bounds."""

from dataclasses import replace
import json

import numpy as np
import pytest

from greenhouse_ros.control import BoundTightening, InputLimits, OutputBounds
from greenhouse_ros.errors import ConfigError

LIMITS = InputLimits()


@pytest.mark.parametrize('u, u_prev, night, expected', [
    ([0.5, 1.0, 50.0], [0.5, 1.0, 50.0], False, [0.5, 1.0, 50.0]),
    ([1.2, 7.5, 150.0], [0.0, 0.0, 0.0], False, [0.12, 0.75, 15.0]),      # rate limited
    ([-1.0, -1.0, -1.0], [0.05, 0.5, 5.0], False, [0.0, 0.0, 0.0]),       # box
    ([1.2, 7.5, 150.0], [1.2, 7.5, 150.0], False, [1.2, 7.5, 150.0]),
    ([1.0, 1.0, 1.0], [0.5, 1.0, 1.0], True, [0.38, 1.0, 1.0]),          # night ramp-down
    ([1.0, 1.0, 1.0], [0.1, 1.0, 1.0], True, [0.0, 1.0, 1.0]),           # night: no CO2
    ([np.nan, 1.0, 1.0], [0.0, 1.0, 1.0], False, [0.0, 1.0, 1.0]),       # NaN -> 0
])
def test_project(u, u_prev, night, expected):
    projected = LIMITS.project(np.array(u), np.array(u_prev), night)
    np.testing.assert_allclose(projected, expected, atol=1e-12)
    assert LIMITS.admissible(projected, np.array(u_prev), night)


def test_admissible_detects_each_violation():
    prev = np.array([0.5, 3.0, 50.0])
    assert not LIMITS.admissible(np.array([0.5, 3.0, 70.0]), prev, False)   # rate
    assert not LIMITS.admissible(np.array([0.5, 3.0, 50.0]), prev, True)    # CO2 at night
    assert not LIMITS.admissible(np.array([0.5, -0.1, 50.0]), prev, False)  # box
    assert LIMITS.admissible(np.array([0.38, 3.0, 50.0]), prev, True)


def test_tightening_grows_from_the_first_stage_to_the_last():
    sqrt_growth = np.sqrt([0, 0.25, 0.5, 0.75, 1.0])
    m = BoundTightening(temp_c=(0.1, 0.5), rh_pct=(0.4, 1.0), temp_high_c=(0.2, 0.6),
                        co2_ppm=(10.0, 30.0)).margins(5)
    assert sorted(m) == ['co2_high', 'rh_high', 'temp_high', 'temp_low']
    np.testing.assert_allclose(m['temp_low'], 0.1 + 0.4 * sqrt_growth)
    np.testing.assert_allclose(m['rh_high'], 0.4 + 0.6 * sqrt_growth)
    np.testing.assert_allclose(m['temp_high'], 0.2 + 0.4 * sqrt_growth)
    np.testing.assert_allclose(m['co2_high'], 10.0 + 20.0 * sqrt_growth)
    m = BoundTightening(temp_c=(0.1, 0.5), profile='linear').margins(5)
    np.testing.assert_allclose(m['temp_low'], [0.1, 0.2, 0.3, 0.4, 0.5])
    np.testing.assert_array_equal(m['co2_high'], [0.0] * 5)   # no margin unless asked
    m = BoundTightening(temp_c=(0.5, 0.5), rh_pct=(1.0, 1.0)).margins(3)   # a flat one
    np.testing.assert_array_equal(m['temp_low'], [0.5] * 3)
    np.testing.assert_array_equal(m['rh_high'], [1.0] * 3)
    m = BoundTightening(temp_c=(0.2, 0.5)).margins(1)   # horizon 1: the first stage's
    np.testing.assert_array_equal(m['temp_low'], [0.2])


def test_temperature_bounds_follow_radiation():
    t_min, t_max = OutputBounds().temperature(np.array([0.0, 9.99, 10.0, 500.0]))
    np.testing.assert_array_equal(t_min, [10, 10, 15, 15])
    np.testing.assert_array_equal(t_max, [15, 15, 20, 20])


@pytest.mark.parametrize('make, message', [
    (lambda: InputLimits(rate_fraction=0.0), 'rate_fraction=0.0'),
    (lambda: InputLimits(u_max=(1.0, -1.0, 3.0)), r'u_max=\(1.0, -1.0, 3.0\)'),
    (lambda: OutputBounds(day_temp_c=(20.0, 15.0)), r'day_temp_c=\(20.0, 15.0\)'),
    (lambda: OutputBounds(rh_max_pct=120.0), 'rh_max_pct=120.0'),
    (lambda: BoundTightening(temp_c=(-0.1, 0.5)), r'temp_c=\(-0.1, 0.5\)'),
    (lambda: BoundTightening(rh_pct=(1.0,)), r'rh_pct=\(1.0,\)'),
    (lambda: BoundTightening(profile='cubic'), "profile='cubic'"),
    (lambda: BoundTightening(temp_high_c=(0.2, -0.1)), r'temp_high_c=\(0.2, -0.1\)'),
    (lambda: BoundTightening(co2_ppm=(5.0, 1.0, 2.0)), r'co2_ppm=\(5.0, 1.0, 2.0\)'),
])
def test_bad_configuration_names_the_field(make, message):
    with pytest.raises(ConfigError, match=message):
        make()


def test_a_back_off_reads_back_from_its_json_form():
    # A checkpoint carries its back-off as JSON (checkpoints.BACK_OFF): pairs as lists.
    t = BoundTightening(temp_c=(0.22, 0.5), co2_ppm=(15.0, 15.0), temp_high_at_night=False)
    every_field = json.loads('{"temp_c": [0.22, 0.5], "rh_pct": [0, 0], "profile": "sqrt", '
                             '"temp_high_c": [0, 0], "co2_ppm": [15, 15], '
                             '"temp_high_at_night": false}')
    assert BoundTightening().with_values(every_field, 'ck') == t
    assert t.with_values({'temp_c': [0.15, 0.5]}, 'ck') == replace(t, temp_c=(0.15, 0.5))
    assert t.with_values({'temp_c': [0, 1]}, 'ck').temp_c == (0.0, 1.0)   # ints are numbers
    assert t.with_values({}, 'ck') == t


@pytest.mark.parametrize('values, message', [
    ({'temp': [0.1, 0.2]}, r'ck\.temp=\[0\.1, 0\.2\]: not a back-off field; expected one '
                           'of temp_c, rh_pct'),
    ({'temp_c': [0.1]}, r'ck\.temp_c=\[0\.1\]: \[first, last\]'),
    ({'temp_c': [float('nan'), 0.5]}, r'ck\.temp_c=\[nan, 0\.5\]: \[first, last\], both finite'),
    ({'rh_pct': [0.5, -1.0]}, r'ck\.rh_pct=\[0\.5, -1\.0\]'),
    ({'co2_ppm': 'wide'}, "ck\\.co2_ppm='wide'"),
    ({'temp_c': [True, 0.5]}, r'ck\.temp_c=\[True, 0\.5\]'),
    ({'temp_high_at_night': 1}, r'ck\.temp_high_at_night=1: a bool'),
    ({'profile': 'cubic'}, "ck: profile='cubic'"),
])
def test_a_bad_back_off_names_where_the_field_and_the_value(values, message):
    with pytest.raises(ConfigError, match=message):
        BoundTightening().with_values(values, 'ck')


def test_a_back_off_describes_itself_in_one_line():
    # The controller node logs it at start-up: which margins a run plans with.
    assert BoundTightening().describe() == 'none'
    assert BoundTightening(temp_c=(0.22, 0.5), temp_high_c=(0.2, 0.2), co2_ppm=(15.0, 15.0),
                           temp_high_at_night=False).describe() == (
        'Tmin +0.22->0.5 °C, Tmax -0.2->0.2 °C by day, CO2 max -15->15 ppm')
    assert BoundTightening(rh_pct=(0.0, 1.0), temp_high_c=(0.1, 0.3)).describe() == (
        'RH max -0->1 %, Tmax -0.1->0.3 °C')
