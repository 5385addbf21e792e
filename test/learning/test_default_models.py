"""The shipped predictors: the paper's architecture, and better than persistence on new data."""

import functools
from pathlib import Path

import numpy as np
import pytest

from greenhouse_ros.learning.checkpoints import BACK_OFF, load_checkpoint
from greenhouse_ros.learning.default_models import (default_checkpoint, DEFAULTS, load_default,
                                                    MODELS)
from greenhouse_ros.learning.networks import Architecture, parameter_count, RecurrentPredictor
from greenhouse_ros.learning.train import windows


@functools.cache
def shipped_response_gates(name: str, arch: str) -> tuple:
    """The response gates of shipped checkpoint `name` (about 10 s each), once per session:
    three tests read the GRU default's."""
    from greenhouse_ros.learning.acceptance import response_gates
    return tuple(response_gates(load_checkpoint(MODELS / name), arch))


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
    CO2 dosing right in sign at every benchmark state, the signs of at least 80 % of all
    checks, dry weight's answer to CO2 by day within 30 % of van Henten's over 3 h and to
    heating at night within 40 % (the issue's 30 %: the GRU default's own test below holds
    it to that; the LSTM's is unmet, README)."""
    from greenhouse_ros.learning.acceptance import all_passed, gates_markdown
    gates = list(shipped_response_gates(DEFAULTS[arch], arch))
    assert [g.limit for g in gates[-7:]] == pytest.approx([0.3, 0.4, 0.4] + [float('inf')] * 4)
    assert len(gates) == 2 * 3 + 1 + 1 + 2 + 4
    assert all_passed(gates), gates_markdown({arch: gates})


ROLLOUT_ONLY = MODELS / 'gru_rollout'
"""The GRU default before the derivative training (roll-outs alone), shipped for comparison."""
INPUT_WEIGHTED = 'gru_input_weighted'
"""The GRU default of 2026-12-18 to 2026-12-21, shipped for comparison: the recipe of the
defaults since without the relative dry-weight head."""
SEED_AVERAGE = 'gru_seed_average'
"""The GRU default of 2026-12-24, shipped for comparison: the mean of three seeds of the
default's recipe on `data/jac_mix` alone, without RH's one-step weight."""


def _dry_weight_derivative(path, episode):
    from greenhouse_ros.learning.rollout_training import jacobian_fidelity
    fidelity = jacobian_fidelity(load_checkpoint(path), [episode], windows([episode], 24)[::5])
    return {key: fidelity[key][0][:3] for key in ('last_row_error', 'older_rows_effect')}


def test_the_derivative_trained_grus_have_the_plants_derivative_where_roll_outs_alone_not(
        unseen_episode):
    """Dry weight's one-step derivative by each input on this young winter crop (a small true
    derivative): the roll-out-only GRU errs by 5-80 times its size, most of it an effect of
    the window's older rows that the plant does not have. `gru_jacobian` (the derivative
    without the young crop's weight) errs by less than half of that on every input, last row
    and older rows; `gru_jacobian_young`, which keeps the young crop one step ahead, by less
    than half through the older rows and less on the last row. `gru_input_weighted` (that
    recipe with the dry-weight sum weighted 60 and ventilation's pairs x5) gives some of it
    back to the roll-out's responses (heating through the older rows 26 against 18; the
    roll-out-only GRU 39) and still errs less than the roll-out-only GRU everywhere. All
    answer CO2 by day far better."""
    from greenhouse_ros.learning.acceptance import gates_markdown
    old = _dry_weight_derivative(ROLLOUT_ONLY, unseen_episode)
    jacobian = _dry_weight_derivative(MODELS / 'gru_jacobian', unseen_episode)
    young = _dry_weight_derivative(MODELS / 'gru_jacobian_young', unseen_episode)
    default = _dry_weight_derivative(MODELS / INPUT_WEIGHTED, unseen_episode)
    for c in range(3):
        for key in ('last_row_error', 'older_rows_effect'):
            assert jacobian[key][c] < 0.5 * old[key][c], (key, c, jacobian, old)
            assert default[key][c] < old[key][c], (key, c, default, old)
        assert young['older_rows_effect'][c] < 0.5 * old['older_rows_effect'][c], (
            c, young, old)
        assert young['last_row_error'][c] < old['last_row_error'][c], (c, young, old)
    for name in ('gru_jacobian', 'gru_jacobian_young', INPUT_WEIGHTED):
        predictor = load_checkpoint(MODELS / name)
        assert parameter_count(predictor.model) == parameter_count(
            load_checkpoint(ROLLOUT_ONLY).model)
        gates = {g.what: g for g in shipped_response_gates(name, 'gru')}
        table = gates_markdown({name: list(gates.values())})
        assert all(g.passed for what, g in gates.items() if 'sign' in what), table
        # The roll-out-only GRU: 1.46.
        assert gates['dw_co2_day_3h'].value < 0.6, table


def test_the_default_lstm_has_the_plants_derivative_where_the_roll_out_lstm_has_not(
        unseen_episode):
    """The same on the LSTM: `lstm_rollout` errs by 8-123 times the size of dry weight's
    derivative by the inputs on this young crop; the default, trained on the plant's
    derivative with the young crop weighted, by less than half of that through the older rows
    and less on the last row."""
    old = _dry_weight_derivative(MODELS / 'lstm_rollout', unseen_episode)
    default = _dry_weight_derivative(default_checkpoint('lstm'), unseen_episode)
    for c in range(3):
        assert default['older_rows_effect'][c] < 0.5 * old['older_rows_effect'][c], (
            c, default, old)
        assert default['last_row_error'][c] < old['last_row_error'][c], (c, default, old)


def test_the_input_weighted_gru_answers_co2_by_day_where_the_one_before_did_not():
    """`gru_input_weighted` (the GRU default of 2026-12-18, the recipe of the default before,
    `gru_jacobian_young`, with the dry-weight-sum term six times heavier and the pairs that step
    ventilation x5, CO2 x2; models/MODEL_CARD.md): dry weight's answer to CO2 by day within 30 %
    of van Henten's, where the one before erred by more, and the climate's signs as right. Its
    price: dry weight's answer to heating at night, within the issue's 30 % for the one before,
    is 37-40 % off (held within 40 % by a default's gate)."""
    from greenhouse_ros.learning.acceptance import gates_markdown
    gates = {name: {g.what: g for g in shipped_response_gates(name, 'gru')}
             for name in (INPUT_WEIGHTED, 'gru_jacobian_young')}
    table = gates_markdown({name: list(g.values()) for name, g in gates.items()})
    default, before = gates[INPUT_WEIGHTED], gates['gru_jacobian_young']
    assert default['dw_co2_day_3h'].value < 0.3 < before['dw_co2_day_3h'].value, table
    assert all(g.passed for what, g in before.items() if 'sign' in what), table
    for key in ('dw_heat_night_3h', 'dw_heat_night_6h'):
        assert before[key].value < 0.3 and default[key].value < 0.4, table


def test_weighting_ventilations_pairs_brings_its_value_by_day_closer():
    """What a step of ventilation by day is worth to the MPC's objective over 6 h is the
    largest error of the GRUs trained without input weights (`gru_dw_sum`: 9.4 times the
    step's cost). `gru_input_weighted`, the same recipe with ventilation's pairs x5 (and CO2's
    x2), errs less there, and keeps dry weight's answer to CO2 by day within the 30 % gate."""
    from greenhouse_ros.learning.acceptance import gates_markdown
    gates = {name: {g.what: g for g in shipped_response_gates(name, 'gru')}
             for name in (INPUT_WEIGHTED, 'gru_dw_sum')}
    table = gates_markdown({name: list(g.values()) for name, g in gates.items()})
    key = 'u_vent by day: value error / cost (reported)'
    assert gates[INPUT_WEIGHTED][key].value < gates['gru_dw_sum'][key].value, table
    assert gates[INPUT_WEIGHTED]['dw_co2_day_3h'].passed, table


def test_the_gru_default_is_an_average_of_seeds_on_more_weather_and_meets_every_gate():
    """The GRU default since 2026-12-25, `gru_more_weather_average`: `gru_seed_average`'s
    recipe (the mean of the weights of three second-command seeds from one first model,
    `greenhouse-ros average`) on two more years of real weather (`data/jac_more`, KNMI 2011
    and 2012, beside `data/jac_mix`) with RH's one-step error weighted 2 in the first command
    alone; planning with 0.15 °C at the first stage where the default before had 0.12. Dry
    weight's answer to CO2 by day and to heating at night within the issue's 30 % of van
    Henten's after 3 h, heating's also after 6 h, and both nearer than `gru_seed_average`'s
    after 6 h; more signs right; every gate of a default passed, RH under measured CO2 one
    step ahead the tighter of the two (the gate the data without the weight failed,
    models/MODEL_CARD.md). Its price: a ventilation step by day is valued further off its
    cost, and one step ahead its dry-weight error on an unseen record is still more than
    twice `gru_input_weighted`'s (the relative head multiplies the network's error by the
    crop)."""
    from greenhouse_ros.learning.acceptance import all_passed, gates_markdown, one_step_gates
    name = DEFAULTS['gru']
    assert name == 'gru_more_weather_average'
    default_model = load_default('gru')
    before = load_checkpoint(MODELS / SEED_AVERAGE)
    assert default_model.architecture.dry_weight_relative is not None
    assert [Path(d).name for d in default_model.info['data']] == ['jac_mix', 'jac_more']
    assert [Path(d).name for d in before.info['data']] == ['jac_mix']
    members = default_model.info['average_of']
    assert [m['rollout']['config']['seed'] for m in members] == [4, 5, 6]

    def recipe(member, stage, *changed):
        config = dict(member[stage]['config'])
        return {key: value for key, value in config.items() if key not in ('seed',) + changed}
    # The second command is the default before's; the first differs in RH's weight alone
    # (and in keys that the file format gained since, at their neutral values).
    old = before.info['average_of'][0]
    assert {m['rollout']['config']['correction_anchor_weight'] for m in members} == {0}
    assert all(recipe(m, 'rollout', 'correction_anchor_weight') == recipe(old, 'rollout')
               for m in members)
    assert {m['jacobian_phase']['config']['rarer_sign_weight'] for m in members} == {1}
    assert all(recipe(m, 'jacobian_phase', 'rarer_sign_weight', 'output_weights')
               == recipe(old, 'jacobian_phase', 'output_weights') for m in members)
    assert [m['jacobian_phase']['config']['output_weights'] for m in members] == \
        [[1, 1, 1, 2]] * 3
    assert old['jacobian_phase']['config']['output_weights'] == [1, 1, 1, 1]
    assert default_model.info[BACK_OFF] == {**before.info[BACK_OFF], 'temp_c': [0.15, 0.5]}
    assert before.info[BACK_OFF]['temp_c'] == [0.12, 0.5]

    gates = {n: {g.what: g for g in shipped_response_gates(n, 'gru')}
             for n in (name, SEED_AVERAGE)}
    table = gates_markdown({n: list(g.values()) for n, g in gates.items()})
    default, seed_average = gates[name], gates[SEED_AVERAGE]
    assert all_passed(list(default.values())), table
    for key in ('dw_co2_day_3h', 'dw_heat_night_3h', 'dw_heat_night_6h'):
        assert default[key].value < 0.3, table
    for key in ('dw_heat_night_6h', 'dw_co2_day_6h (reported)', 'dw_co2_day_3h'):
        assert default[key].value < seed_average[key].value, table
    assert default['all signs'].value > seed_average['all signs'].value, table
    key = 'u_vent by day: value error / cost (reported)'
    assert default[key].value > seed_average[key].value, table
    one_step = {n: {g.header: g for g in one_step_gates(p)}
                for n, p in ((name, default_model), (SEED_AVERAGE, before),
                             (INPUT_WEIGHTED, load_checkpoint(MODELS / INPUT_WEIGHTED)))}
    table = gates_markdown({n: list(g.values()) for n, g in one_step.items()})
    assert all_passed(list(one_step[name].values())), table
    key = 'measured CO2: RH (< 0.40)'
    assert one_step[name][key].value < one_step[SEED_AVERAGE][key].value, table
    key = 'unseen: dry weight (reported) (< inf)'
    assert one_step[name][key].value > 2 * one_step[INPUT_WEIGHTED][key].value, table


def test_each_shipped_default_plans_with_the_back_off_it_was_measured_with():
    # The GRU default plans with the offset-free correction inside its prediction at gain
    # 0.25, which let the GRU defaults of 2026-12-23/24 keep 0.12 °C inside the temperature
    # minimum at the first stage (NEURAL_MPC: 0.22 and no correction, for a model that
    # carries none); the default since 2026-12-25 broke the temperature minimum with 0.12
    # (1.34 % of paper-week's steps, the extra ones at dusk) and holds it with 0.15. The
    # LSTM default kept more of MPC24's gain with 0.15 and without the correction (which cost
    # its long horizons on paper-week), so its checkpoint carries that margin and nothing else
    # (MODEL_CARD.md).
    from dataclasses import replace

    from greenhouse_ros.wiring import make_controller, NEURAL_MPC, neural_mpc_config
    assert neural_mpc_config('gru') == replace(
        NEURAL_MPC, output_correction=0.25, correction_mode='window',
        tightening=replace(NEURAL_MPC.tightening, temp_c=(0.15, 0.5)))
    assert make_controller('gru', horizon=6).primary.ocp.window_correction
    assert NEURAL_MPC.tightening.temp_c == (0.22, 0.5) and NEURAL_MPC.output_correction == 0
    lstm = neural_mpc_config('lstm')
    assert lstm == replace(NEURAL_MPC,
                           tightening=replace(NEURAL_MPC.tightening, temp_c=(0.15, 0.5)))
    lstm6 = make_controller('lstm', horizon=6).primary
    assert lstm6.ocp.margins['temp_low'][0] == 0.15 and lstm6.config.output_correction == 0
