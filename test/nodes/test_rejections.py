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


def test_the_recorder_keeps_clock_and_diagnostics_bytes_without_a_stamp_and_counts_them(
        tmp_path):
    """The recorder reads only the time stamp of /clock and /diagnostics: bytes without one
    are stored at time 0 (as other messages without a step), logged and counted."""
    import rclpy
    from builtin_interfaces.msg import Time
    from mcap.reader import make_reader
    from rclpy.parameter import Parameter
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    from greenhouse_ros.nodes.metrics_recorder import MetricsRecorder

    bag = tmp_path / 'bytes.mcap'
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = MetricsRecorder(context=context, parameter_overrides=[
            Parameter('bag_path', value=str(bag))])
        node._on_clock(serialize_message(Clock(clock=Time(sec=900, nanosec=5))))
        node._on_clock(b'\x00\x01\x00\x00\x84\x03')       # cut inside the stamp
        node._on_diagnostics(b'\x00\x03\x00\x00' + bytes(8))   # a parameter list: not CDR
        assert node.assembler.rejected == 2
        assert node.rejections.counts == {'/clock': 1, '/diagnostics': 1}
        node.destroy_node()
    finally:
        context.try_shutdown()
    with bag.open('rb') as stream:
        stored = [(channel.topic, message.log_time)
                  for _, channel, message in make_reader(stream).iter_messages()]
    assert sorted(stored) == [('/clock', 0), ('/clock', 900 * 10 ** 9 + 5), ('/diagnostics', 0)]
