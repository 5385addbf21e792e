"""The benchmark season (WUR 2014, 40 days from 9 Feb): MPC beats the thermostat on EPI."""

from datetime import datetime

import pytest

from greenhouse_ros.closed_loop import run_closed_loop
from greenhouse_ros.scores import score
from greenhouse_ros.weather import load_weather
from greenhouse_ros.wiring import make_controller


@pytest.mark.slow
def test_mpc_beats_the_thermostat_within_the_violation_budgets(shared_weather):
    weather = load_weather(shared_weather / 'WurGlas2014' / 'outdoorWeatherWurGlas2014.csv',
                           start=datetime(2014, 2, 9), days=40)
    mpc = score(run_closed_loop(make_controller('mpc'), weather))
    rule = score(run_closed_loop(make_controller('rule'), weather))
    assert mpc.fallback_pct < 1.0
    assert mpc.epi_hfl_m2 > rule.epi_hfl_m2, (mpc, rule)
    assert mpc.hum_violation_pct < 5.0 and mpc.temp_violation_pct < 10.0, mpc
    # The thermostat is sensible: a real crop, within the same violation budgets.
    assert rule.dry_matter_g_m2 > 200 and rule.temp_violation_pct < 10.0
