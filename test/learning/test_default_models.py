"""The shipped predictors: the paper's architecture, and better than persistence on new data."""

import numpy as np
import pytest

from greenhouse_ros.learning.checkpoints import load_checkpoint
from greenhouse_ros.learning.default_models import default_checkpoint, load_default, MODELS
from greenhouse_ros.learning.networks import Architecture, parameter_count, RecurrentPredictor
from greenhouse_ros.learning.train import windows


@pytest.fixture(scope='module')
def unseen_episode():
    # Two days of the MPC on the synthetic weather: neither the data nor the weather source
    # the shipped models were trained on.
    from greenhouse_ros.learning.acceptance import unseen_episode
    return unseen_episode()


@pytest.mark.parametrize('arch', ['gru', 'lstm'])
def test_shipped_model_is_the_papers_network_and_small(arch):
    predictor = load_default(arch)
    paper = RecurrentPredictor(Architecture(arch=arch, window=predictor.architecture.window))
    assert parameter_count(predictor.model) == parameter_count(paper)
    assert default_checkpoint(arch).with_suffix('.pt').stat().st_size < 100_000


@pytest.mark.parametrize('arch', ['gru', 'lstm'])
def test_shipped_model_beats_persistence_one_step_ahead_on_records_it_never_saw(arch):
    """On the unseen record the scaled error of all outputs below persistence's / 1.5 and the
    climate the controller keeps (temperature, RH) below persistence's; under an outdoor CO2
    that varies as measured, every output, dry weight included (the economic objective),
    below persistence's and the climate by a wide margin (`learning.acceptance`)."""
    from greenhouse_ros.learning.acceptance import (all_passed, gates_markdown,
                                                    measured_co2_episode, one_step_gates)
    assert np.ptp(measured_co2_episode().d[:, 1]) > 5e-5   # the outdoor CO2 does vary
    gates = one_step_gates(load_default(arch))
    assert [g.limit for g in gates] == pytest.approx([1 / 1.5, float('inf'), 1, 1, 1, 0.4,
                                                      0.4, 0.4])
    assert all_passed(gates), gates_markdown({arch: gates})


@pytest.mark.parametrize('arch', ['gru', 'lstm'])
def test_shipped_model_answers_the_inputs_as_the_plant_does_where_measured(arch):
    """What the input-response benchmark holds the shipped models to (README, "Shipped
    models"; `acceptance.response_gates`): the climate's answer to heating, ventilation and
    CO2 dosing right in sign at every benchmark state, dry weight's answer to heating at night
    within 30 % of van Henten's, and the signs of at least 80 % of all checks. Dry weight's
    answer to CO2 by day is not held here: it is not right yet (README)."""
    from greenhouse_ros.learning.acceptance import all_passed, gates_markdown, response_gates
    gates = response_gates(load_default(arch), arch)
    assert len(gates) == 2 * 3 + 2 + 1 + 1
    assert all_passed(gates), gates_markdown({arch: gates})


CANDIDATE = MODELS / 'gru_jacobian'
"""The GRU trained on the plant's derivative (README, Neural MPC), shipped beside the default
until it is as good one step ahead."""


def test_the_candidate_gru_has_the_plants_derivative_where_the_default_has_not(
        unseen_episode):
    from greenhouse_ros.learning.acceptance import gates_markdown, response_gates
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
    gates = {g.what: g for g in response_gates(candidate, 'gru')}
    assert all(g.passed for g in gates.values()), gates_markdown(
        {'candidate': list(gates.values())})
    assert gates['dw_co2_day_3h (reported)'].value < 0.6, gates   # the default GRU: 1.46
    assert gates['all signs'].value >= 0.85, gates
