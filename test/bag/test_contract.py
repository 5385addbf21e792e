"""The message contract: round trips, and every way a message can break it."""

import re

import numpy as np
import pytest

from greenhouse_ros.bag import contract
from greenhouse_ros.errors import ContractError


def test_vector_round_trip_and_layout():
    dims, data = contract.encode(contract.MEASUREMENT, 7, [3.5, 500.0, 15.0, 80.0])
    assert dims == [('sample', 1, 5), ('step,y_dw,y_co2,y_temp,y_rh', 5, 5)]
    assert data == [7.0, 3.5, 500.0, 15.0, 80.0]
    sample = contract.decode(contract.MEASUREMENT, dims, data)
    assert sample.step == 7
    np.testing.assert_array_equal(sample.values, [3.5, 500.0, 15.0, 80.0])


def test_forecast_rows_carry_their_own_steps():
    table = np.array([[100.0, 7e-4, 5.0, 5e-3], [120.0, 7.1e-4, 5.5, 5.1e-3],
                      [140.0, 7.2e-4, 6.0, 5.2e-3]])   # W m-2, kg m-3, °C, kg m-3
    dims, data = contract.encode(contract.FORECAST, 10, table)
    assert dims == [('step_ahead', 3, 15), ('step,d_rad,d_co2,d_temp,d_hum', 5, 5)]
    assert data[0::5] == [10.0, 11.0, 12.0]
    sample = contract.decode(contract.FORECAST, dims, data)
    assert sample.step == 10
    np.testing.assert_array_equal(sample.values, table)


def test_a_run_identity_is_a_third_trivial_dimension_and_its_data_reads_the_same():
    values = [3.5, 500.0, 15.0, 80.0]
    plain, plain_data = contract.encode(contract.MEASUREMENT, 7, values)
    dims, data = contract.encode(contract.MEASUREMENT, 7, values, 'r0123abcd')
    assert dims == plain + [('run:r0123abcd', 1, 1)] and data == plain_data
    sample = contract.decode(contract.MEASUREMENT, dims, data)
    assert (sample.step, sample.run_id) == (7, 'r0123abcd')
    assert contract.decode(contract.MEASUREMENT, plain, data).run_id == ''
    assert contract.require_run(contract.MEASUREMENT, sample, 'r0123abcd') is sample
    for theirs, ours, said in ((sample, 'rmine', 'from run r0123abcd, not this run (rmine)'),
                               (sample, '', 'from run r0123abcd, not this run (none)'),
                               (contract.decode(contract.MEASUREMENT, plain, data), 'rmine',
                                'from run (none), not this run (rmine)')):
        with pytest.raises(contract.ForeignMessageError, match=re.escape(said)):
            contract.require_run(contract.MEASUREMENT, theirs, ours)


@pytest.mark.parametrize('run_dim, message', [
    (('run:', 1, 1), "third dimension \\('run:', 1, 1\\) is not a run identity"),
    (('run:a b', 1, 1), 'is not a run identity'),
    (('run:' + 'x' * 65, 1, 1), 'is not a run identity'),
    (('run:r1', 2, 1), "\\('run:r1', 2, 1\\) is not a run identity"),
    (('run:r1', 1, 4), 'is not a run identity'),
    (('sample', 1, 1), 'is not a run identity'),
])
def test_a_malformed_run_identity_is_refused_by_name(run_dim, message):
    dims, data = contract.encode(contract.CONTROL, 0, [0.0, 0.0, 0.0])
    with pytest.raises(ContractError, match=message):
        contract.decode(contract.CONTROL, dims + [run_dim], data)
    with pytest.raises(ContractError, match='layout has 4 dimensions'):
        contract.decode(contract.CONTROL, dims + [('run:r1', 1, 1), run_dim], data)


def test_encode_refuses_a_malformed_run_identity():
    with pytest.raises(ContractError, match=r"run_id='a b': expected 1-64 letters"):
        contract.encode(contract.CONTROL, 0, [0.0, 0.0, 0.0], 'a b')


def test_topic_names_are_the_public_interface():
    assert [t.name for t in contract.TOPICS] == [
        '/greenhouse/weather', '/greenhouse/weather_forecast', '/greenhouse/measurement',
        '/greenhouse/state', '/greenhouse/control', '/greenhouse/applied_control',
        '/greenhouse/controller_status', '/greenhouse/metrics']


GOOD_DIMS = [('sample', 1, 4), ('step,u_co2,u_vent,u_heat', 4, 4)]


@pytest.mark.parametrize('dims, data, offset, message', [
    (GOOD_DIMS[:1], [0, 1, 2, 3], 0, 'layout has 1 dimensions, expected 2'),
    ([GOOD_DIMS[0], ('step,u_vent,u_co2,u_heat', 4, 4)], [0, 1, 2, 3], 0, 'field labels'),
    (GOOD_DIMS, [0, 1, 2], 0, '3 values, layout says 4'),
    (GOOD_DIMS, [0, 1, 2, 3], 1, 'offset 1 does not describe'),
    ([('sample', 2, 8), GOOD_DIMS[1]], [0, 1, 2, 3, 1, 1, 2, 3], 0, '2 rows, expected 1'),
    (GOOD_DIMS, [0, 1, float('nan'), 3], 0, r'step 0: u_vent=nan is not finite'),
    (GOOD_DIMS, [0, 1, 2, float('inf')], 0, r'u_heat=inf is not finite'),
    (GOOD_DIMS, [2.5, 1, 2, 3], 0, 'step=2.5 is not a step number'),
    (GOOD_DIMS, [-1, 1, 2, 3], 0, 'step=-1.0 is not a step number'),
])
def test_broken_messages_name_topic_field_and_value(dims, data, offset, message):
    with pytest.raises(ContractError, match=message) as error:
        contract.decode(contract.CONTROL, dims, data, offset)
    assert '/greenhouse/control' in str(error.value)


def test_forecast_rows_must_be_consecutive():
    dims, data = contract.encode(contract.FORECAST, 3, np.ones((2, 4)) * 1e-3)
    data[5] = 9.0
    with pytest.raises(ContractError, match=r'row steps \[3.0, 9.0\] are not consecutive'):
        contract.decode(contract.FORECAST, dims, data)


def test_encode_refuses_what_decode_would_refuse():
    with pytest.raises(ContractError, match=r'u_co2=nan'):
        contract.encode(contract.CONTROL, 0, [np.nan, 0, 0])
    with pytest.raises(ContractError, match='expected 3 fields'):
        contract.encode(contract.CONTROL, 0, [0, 0])


@pytest.mark.parametrize('topic, values, message', [
    (contract.MEASUREMENT, [3.5, 500.0, -50.0, 80.0], r'y_temp=-50.0 is outside .* \[-40, 70\]'),
    (contract.MEASUREMENT, [1e308, 500.0, 15.0, 80.0], r'y_dw=1e\+308 is outside'),
    (contract.CONTROL, [1e308, 1e308, 1e308], r'u_co2=1e\+308 is outside .* \[-1.2, 12\]'),
    (contract.WEATHER, [100.0, 7e-4, 99.0, 5e-3], r'd_temp=99.0 is outside .* \[-40, 60\]'),
    (contract.CONTROLLER_STATUS, [0.02, 1.0, 1.0, 7.0, 0.0], r'fallback=7.0 is outside'),
])
def test_implausible_values_are_refused_naming_field_value_and_range(topic, values, message):
    dims, data = contract.encode(topic, 3, values)   # finite: encode lets it pass
    with pytest.raises(ContractError, match=message) as error:
        contract.decode(topic, dims, data)
    assert topic.name in str(error.value) and 'step 3' in str(error.value)


def test_every_field_of_the_contract_has_a_plausible_range():
    fields = {f for topic in contract.TOPICS for f in topic.fields}
    assert fields <= set(contract.PLAUSIBLE), fields - set(contract.PLAUSIBLE)
    for low, high in contract.PLAUSIBLE.values():
        assert low < high
