"""Input-response fidelity: the benchmark states, the steps, and the scores against van Henten."""

from dataclasses import replace

import numpy as np
import pytest

from greenhouse_ros.control import VanHentenPrediction
from greenhouse_ros.errors import ConfigError
from greenhouse_ros.learning.response import (ABS_TOLERANCE, benchmark_states, INPUT_STEPS,
                                              RESPONSE_HORIZONS, response_report,
                                              stepped_inputs)
from greenhouse_ros.plant.params import VanHentenParams
from greenhouse_ros.plant.plant import ACTUATOR_MAX


def test_benchmark_states_cover_day_and_night_cold_and_warm_young_and_grown():
    states = benchmark_states()
    assert len(states) == 24
    groups = {(s.season, s.crop, s.night) for s in states}
    assert len(groups) == 8   # every combination, three states each
    for s in states:
        assert s.u.shape == (max(RESPONSE_HORIZONS), 3) and s.d.shape == s.u.shape[:1] + (4,)
        assert len(s.history.y) == len(s.history.u) == len(s.history.d) == 30
        assert (s.d[0, 0] < 10.0) == s.night
        dry_weight = s.history.y[-1, 0]
        assert dry_weight < 30.0 if s.crop == 'young' else dry_weight > 150.0
    outdoor = {season: np.mean([s.d[:, 2].mean() for s in states if s.season == season])
               for season in ('cold', 'warm')}
    assert outdoor['cold'] + 5.0 < outdoor['warm']


def test_the_mild_stretch_has_humid_nights_where_ventilation_raises_rh():
    states = benchmark_states(('mild',))
    assert len(states) == 12 and {s.season for s in states} == {'mild'}
    default = benchmark_states()
    nights = {season: [s.d[0, 2] for s in default + states if s.night and s.season == season]
              for season in ('cold', 'mild', 'warm')}
    assert max(nights['cold']) < min(nights['mild']) <= max(nights['mild']) < min(nights['warm'])
    # Outdoor air nearly as humid as the greenhouse's at its RH bound: the van Henten plant
    # answers more ventilation with more RH there (cooler air, hardly drier), unlike on
    # cold nights, where ventilation dries.
    report = response_report(VanHentenPrediction(), seasons=('cold', 'mild'))
    mild = [i for i, s in enumerate(benchmark_states(('cold', 'mild'))) if s.season == 'mild']
    assert report.labels[mild[0]].startswith('mild') and len(report.labels) == 24
    vent, rh = 1, 3
    at_night = [i for i in mild if report.night[i]]
    assert np.all(report.true[at_night, vent, 0, rh] > ABS_TOLERANCE[rh])
    cold_nights = [i for i in range(12) if report.night[i]]
    assert np.all(report.true[cold_nights, vent, 0, rh] < 0)
    with pytest.raises(ConfigError, match=r"seasons=\['spring'\]: each once"):
        benchmark_states(('spring',))
    with pytest.raises(ConfigError, match='each once'):
        benchmark_states(('mild', 'mild'))


def test_a_step_is_lowered_where_the_input_sits_at_its_maximum():
    state = benchmark_states()[0]
    held = replace(state, u=np.tile([0.5, 7.5, 150.0], (len(state.u), 1)))
    u, sign = stepped_inputs(held, 2)
    assert sign == -1.0 and np.allclose(u[:, 2], 150.0 - INPUT_STEPS[2])
    u, sign = stepped_inputs(held, 0)
    assert sign == 1.0 and np.allclose(u[:, 0], 0.5 + INPUT_STEPS[0])
    near = replace(state, u=np.tile([1.15, 0.0, 0.0], (len(state.u), 1)))
    u, sign = stepped_inputs(near, 0)   # cut at the maximum, not turned
    assert sign == 1.0 and np.allclose(u[:, 0], ACTUATOR_MAX[0])


def test_van_henten_scores_zero_error_against_itself():
    report = response_report(VanHentenPrediction())
    assert report.sign_failures() == []
    for pair in report.pairs('day') + report.pairs('night'):
        assert pair.mean_error == 0.0 and pair.median_error == 0.0, pair
        assert pair.sign_agreement == 1.0
    assert set(report.key_errors().values()) == {0.0}
    summary = report.summary()
    assert summary['sign_agreement'] == 1.0 and summary['sign_failures'] == 0
    for period in ('day', 'night'):
        assert all(v['abs_error'] == 0.0 for v in report.values(period).values())
    # The truth has the responses the benchmark is about: growth from CO2 by day, a loss
    # (more respiration) from heating at night, none of CO2 on temperature.
    day_co2 = report.pair('u_co2', 'y_dw', 12, 'day')
    night_heat = report.pair('u_heat', 'y_dw', 12, 'night')
    assert day_co2.true_mean > ABS_TOLERANCE[0] and night_heat.true_mean < -ABS_TOLERANCE[0]
    assert report.pair('u_co2', 'y_temp', 24).true_mean == 0.0


def test_a_wrong_model_is_told_apart():
    # Twice the light use efficiency: more growth, and more growth from extra CO2 by day.
    wrong = VanHentenPrediction(VanHentenParams(light_use_efficiency=2 * 3.55e-9))
    report = response_report(wrong, 'wrong')
    assert report.model == 'wrong'
    assert report.key_errors()['dw_co2_day_3h'] > 0.3
    assert report.pair('u_heat', 'y_temp', 12).mean_error < 0.01   # the climate is the same
    assert any('u_co2->y_dw' in f or 'u_vent->y_dw' in f for f in report.sign_failures()) or \
        report.pair('u_co2', 'y_dw', 12, 'day').median_error > 0.3
    assert 'u_heat -> y_dw [g m-2] | 3 h' in report.markdown()
    # What a CO2 step is worth to the MPC differs, by more than the step's own cost.
    assert report.values('day')['u_co2']['error_over_cost'] > 1.0


def test_step_values_split_by_crop():
    """The young and the grown crop's states partition a period: the period's mean value is
    theirs weighted by their counts; a report that does not know the crops refuses."""
    wrong = VanHentenPrediction(VanHentenParams(light_use_efficiency=2 * 3.55e-9))
    report = response_report(wrong, 'wrong')
    young_day = int(np.sum(report.young & ~report.night))
    grown_day = int(np.sum(~report.young & ~report.night))
    assert young_day > 0 and grown_day > 0
    every, young, grown = (report.values('day', crop) for crop in ('any', 'young', 'grown'))
    for which in every:
        assert every[which]['model'] == pytest.approx(
            (young_day * young[which]['model'] + grown_day * grown[which]['model'])
            / (young_day + grown_day))
    # Doubled light use efficiency errs most where the crop grows most: the grown one.
    assert grown['u_co2']['abs_error'] > young['u_co2']['abs_error'] > 0
    with pytest.raises(ValueError, match="crop='young'"):
        replace(report, young=None).values('day', 'young')
