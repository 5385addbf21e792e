"""The shipped predictors: the paper's architecture, and better than persistence on new data."""

from dataclasses import replace

import pytest

from greenhouse_ros.learning.dataset import plan_scenarios, run_episode
from greenhouse_ros.learning.default_models import default_checkpoint, load_default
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
