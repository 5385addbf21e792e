"""The shipped predictors: the paper's architecture, and better than persistence on new data."""

from dataclasses import replace

import pytest

from greenhouse_ros.learning.checkpoints import load_checkpoint
from greenhouse_ros.learning.dataset import plan_scenarios, run_episode
from greenhouse_ros.learning.default_models import default_checkpoint, load_default, MODELS
from greenhouse_ros.learning.networks import Architecture, parameter_count, RecurrentPredictor
from greenhouse_ros.learning.train import evaluate, windows


@pytest.fixture(scope='module')
def unseen_episode():
    # Two days of the MPC on the synthetic weather: neither the data nor the weather source
    # the shipped models were trained on.
    return run_episode(replace(plan_scenarios(['synthetic'], seed=5)[1], days=2.0))


@pytest.mark.parametrize('arch', ['gru', 'lstm'])
def test_shipped_model_is_the_papers_network_and_small(arch):
    predictor = load_default(arch)
    paper = RecurrentPredictor(Architecture(arch=arch, window=predictor.architecture.window))
    assert parameter_count(predictor.model) == parameter_count(paper)
    assert default_checkpoint(arch).with_suffix('.pt').stat().st_size < 100_000


@pytest.mark.parametrize('arch', ['gru', 'lstm'])
def test_shipped_model_beats_persistence_on_an_unseen_episode(arch, unseen_episode):
    predictor = load_default(arch)
    result = evaluate(predictor, [unseen_episode], windows([unseen_episode],
                                                           predictor.architecture.window))
    assert result.rmse_scaled < result.persistence_rmse_scaled / 1.5, result
    # Temperature and humidity, the climate the controller must keep, are predicted better.
    for j in (2, 3):
        assert result.rmse_physical[j] < result.persistence_rmse_physical[j], result


@pytest.fixture(scope='module')
def measured_co2_episode():
    # The MPC on synthetic weather whose outdoor CO2 varies as in a measured record (WUR 2014
    # spans 343-702 ppm), where KNMI-trained networks used to see a constant 400 ppm.
    import numpy as np

    from greenhouse_ros.closed_loop import run_closed_loop
    from greenhouse_ros.learning.dataset import Episode, vary_outdoor_co2
    from greenhouse_ros.wiring import make_controller, make_weather
    weather = vary_outdoor_co2(make_weather('synthetic', days=2.0), seed=11)
    trajectory = run_closed_loop(make_controller('mpc'), weather)
    u = trajectory.u.copy()
    u[-1] = u[-2]
    assert np.ptp(trajectory.d[:, 1]) > 5e-5   # the outdoor CO2 does vary
    return Episode(d=trajectory.d, u=u, y=trajectory.y)


@pytest.mark.parametrize('arch', ['gru', 'lstm'])
def test_shipped_model_predicts_growth_under_varying_outdoor_co2(arch, measured_co2_episode):
    predictor = load_default(arch)
    episode = measured_co2_episode
    result = evaluate(predictor, [episode], windows([episode], predictor.architecture.window))
    # Every output, dry weight included (the economic objective), beats persistence; the
    # climate by a wide margin.
    for j in range(4):
        assert result.rmse_physical[j] < result.persistence_rmse_physical[j], result
    for j in (1, 2, 3):
        assert result.rmse_physical[j] < result.persistence_rmse_physical[j] / 2.5, result


@pytest.mark.parametrize('arch', ['gru', 'lstm'])
def test_shipped_model_answers_the_inputs_as_the_plant_does_where_measured(arch):
    """What the input-response benchmark holds the shipped models to (README, "Shipped
    models"): the climate's answer to heating, ventilation and CO2 dosing right in sign at
    every benchmark state, dry weight's answer to heating at night within 30 % of van
    Henten's, and the signs of at least 80 % of all checks. Dry weight's answer to CO2 by day
    is not held here: it is not right yet (README)."""
    from greenhouse_ros.learning.neural_prediction import NeuralPrediction
    from greenhouse_ros.learning.response import response_report, RESPONSE_HORIZONS
    report = response_report(NeuralPrediction(load_default(arch)), arch)
    for steps in RESPONSE_HORIZONS:
        for which, output in (('u_heat', 'y_temp'), ('u_vent', 'y_temp'), ('u_co2', 'y_co2')):
            assert report.pair(which, output, steps).sign_agreement == 1.0, (which, output)
    errors = report.key_errors()
    assert errors['dw_heat_night_3h'] < 0.3 and errors['dw_heat_night_6h'] < 0.3, errors
    assert report.summary()['sign_agreement'] >= 0.8


CANDIDATE = MODELS / 'gru_jacobian'
"""The GRU trained on the plant's derivative (README, Neural MPC), shipped beside the default
until it is as good one step ahead."""


def test_the_candidate_gru_has_the_plants_derivative_where_the_default_has_not(
        unseen_episode):
    from greenhouse_ros.learning.neural_prediction import NeuralPrediction
    from greenhouse_ros.learning.response import response_report, RESPONSE_HORIZONS
    from greenhouse_ros.learning.rollout_training import jacobian_fidelity
    candidate, default = load_checkpoint(CANDIDATE), load_default('gru')
    assert parameter_count(candidate.model) == parameter_count(default.model)
    index = windows([unseen_episode], 24)[::5]
    new = jacobian_fidelity(candidate, [unseen_episode], index)
    old = jacobian_fidelity(default, [unseen_episode], index)
    # Dry weight's derivative by each input, on the last row and through the older rows: on
    # this young winter crop (a small true derivative) the candidate still errs by 1-10 times
    # its size, but by less than half the default GRU's error (5-80 times) on every input.
    for key in ('last_row_error', 'older_rows_effect'):
        for c in range(3):
            assert new[key][0][c] < 0.5 * old[key][0][c], (key, c, new, old)
    report = response_report(NeuralPrediction(candidate), 'gru')
    for steps in RESPONSE_HORIZONS:
        for which, output in (('u_heat', 'y_temp'), ('u_vent', 'y_temp'), ('u_co2', 'y_co2')):
            assert report.pair(which, output, steps).sign_agreement == 1.0, (which, output)
    errors = report.key_errors()
    assert errors['dw_heat_night_3h'] < 0.3 and errors['dw_heat_night_6h'] < 0.3, errors
    assert errors['dw_co2_day_3h'] < 0.6, errors   # the default GRU: 1.46
    assert report.summary()['sign_agreement'] >= 0.85
