"""A node's log of dropped messages: bounded under a flood, and every kind of fault named."""

import pytest

from greenhouse_ros.errors import ContractError
from greenhouse_ros.nodes._messages import Rejections

pytestmark = pytest.mark.ros   # the module imports the ROS message types


class Log:
    def __init__(self):
        self.lines = []

    def error(self, text):
        self.lines.append(text)


def test_each_kind_is_named_once_whatever_the_order_and_a_flood_is_summarised():
    log = Log()
    rejections = Rejections(log)
    flood = [ContractError(f'/t: step {k}: u_vent=nan is not finite') for k in range(1, 600)]
    late = ContractError('/t: step 700: u_co2=1e+308 is outside its plausible range [-1.2, 12]')
    for error in flood:
        rejections.report('/t', error)
    rejections.report('/t', late)   # a new kind after 599 of another: still named
    assert rejections.total == 600
    assert f'dropped: {late}' in log.lines
    individual = [line for line in log.lines if line.startswith('dropped: ')]
    assert len(individual) == Rejections.FIRST + 1
    summaries = [line for line in log.lines if line.startswith('dropped ') and 'so far' in line]
    counts = [line.split()[1] for line in summaries]
    assert counts == ['8', '10', '16', '32', '64', '100', '128', '256', '512']


def test_kinds_told_apart_are_bounded():
    log = Log()
    rejections = Rejections(log)
    for k in range(1000):   # labels are free text: every message its own kind
        rejections.report('/t', ContractError(f"/t: field labels 'step,x{'y' * k}'"))
    assert len(log.lines) < Rejections.KINDS + 20
