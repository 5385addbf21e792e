"""Each node's health per step: which decision or plant step is OK, WARN or ERROR."""

import pytest

from greenhouse_ros.control.base import ControlStatus
from greenhouse_ros.diagnostics import (controller_diagnostic, Level, NodeHealth,
                                        plant_diagnostic)


@pytest.mark.parametrize('status, rejected, level, words', [
    (ControlStatus(True, 0.02, 1, 'Solve_Succeeded'), 0, Level.OK, 'solved in 20.0 ms'),
    (ControlStatus(False, 0.02, 1, 'no step', 'previous_plan'), 0, Level.WARN,
     'no step; fallback previous_plan'),
    (ControlStatus(False, 0.02, 1, 'failed', 'van_henten_mpc'), 0, Level.WARN,
     'fallback van_henten_mpc'),
    (ControlStatus(False, 0.02, 0, 'no decision', 'hold'), 0, Level.ERROR, 'fallback hold'),
    (ControlStatus(True, 2.5, 1), 0, Level.WARN, 'solve 2500 ms over the 2000 ms budget'),
    (ControlStatus(True, 0.02, 1, warning='y_temp=41 above 35'), 0, Level.WARN,
     'outside the training range: y_temp=41 above 35'),
    (ControlStatus(True, 0.02, 1), 3, Level.WARN, '3 input messages rejected'),
])
def test_controller_levels(status, rejected, level, words):
    diagnostic = controller_diagnostic(7, status, max_wall_time_s=2.0,
                                       rejected_messages=rejected)
    assert diagnostic.level is level
    assert words in diagnostic.message
    assert diagnostic.node == 'nmpc_controller'
    assert dict(diagnostic.values)['step'] == '7'


def test_the_worst_problem_sets_the_level_and_every_problem_is_named():
    diagnostic = controller_diagnostic(
        1, ControlStatus(False, 3.0, 0, 'timeout', 'hold', 'd_temp=-45'), max_wall_time_s=2.0,
        rejected_messages=1)
    assert diagnostic.level is Level.ERROR
    for words in ('fallback hold', 'over the', 'training range', '1 input messages'):
        assert words in diagnostic.message


@pytest.mark.parametrize('kwargs, level, words', [
    ({}, Level.OK, 'ok'),
    ({'saturated': True}, Level.WARN, 'saturated'),
    ({'missed_control': True}, Level.WARN, 'no control for the step'),
    ({'rejected_messages': 2}, Level.WARN, '2 messages rejected'),
    ({'clamped': ('x_temp',), 'saturated': True}, Level.ERROR, 'state clamped: x_temp'),
])
def test_plant_levels(kwargs, level, words):
    diagnostic = plant_diagnostic(4, **kwargs)
    assert diagnostic.level is level and words in diagnostic.message
    assert diagnostic.node == 'plant_sim'


def test_node_health_keeps_the_worst_level_and_where_it_first_happened():
    health = NodeHealth()
    for level, message in [(Level.OK, 'a'), (Level.WARN, 'first warning'),
                           (Level.WARN, 'second warning'), (Level.OK, 'b')]:
        health.add(level, message)
    assert health.worst is Level.WARN and health.first_worst == 'first warning'
    assert health.as_dict()['statuses'] == {'OK': 2, 'WARN': 2, 'ERROR': 0, 'STALE': 0}
