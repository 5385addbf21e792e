"""The start-up's matching checks (nodes/_qos.py): MatchGate held while something is not matched,
open once it is, or after its timeout with a warning naming what is missing; unmatched and
unmatched_writers count the graph's readers and the recorder's writers."""

from greenhouse_ros.bag import contract
from greenhouse_ros.nodes import _qos


class Endpoint:
    """A writer (get_subscription_count) or a reader (get_publisher_count) matched n times."""

    def __init__(self, matched: int):
        self.matched = matched

    def get_subscription_count(self) -> int:
        return self.matched

    def get_publisher_count(self) -> int:
        return self.matched


class Logger:
    def __init__(self):
        self.lines = []

    def info(self, line):
        self.lines.append(('info', line))

    def warn(self, line):
        self.lines.append(('warn', line))


def test_the_gate_opens_once_nothing_is_missing_and_says_once_what_it_waits_for():
    state, measurement = Endpoint(0), Endpoint(2)
    now, log = [100.0], Logger()
    gate = _qos.MatchGate(lambda: _qos.unmatched({contract.STATE.name: state,
                                                  contract.MEASUREMENT.name: measurement}),
                          10.0, log, 'step 0', clock=lambda: now[0])
    assert not gate.open()
    assert log.lines == [('info', 'step 0 waits for DDS matching: /greenhouse/state (0 of 1 '
                                  'readers), /greenhouse/measurement (2 of 3 readers)')]
    now[0] += 9.9
    state.matched = 1
    assert not gate.open()
    measurement.matched = 3
    assert gate.open() and gate.is_open
    state.matched, measurement.matched = 0, 0   # a reader gone later does not close it
    assert gate.open() and len(log.lines) == 1   # said once, not at every poll


def test_the_gate_opens_after_its_timeout_naming_what_is_missing():
    now, log = [0.0], Logger()
    gate = _qos.MatchGate(lambda: _qos.unmatched({contract.APPLIED_CONTROL.name: Endpoint(2)}),
                          10.0, log, 'step 0', clock=lambda: now[0])
    assert not gate.open()
    now[0] = 10.0
    assert gate.open()
    level, line = log.lines[-1]
    assert level == 'warn' and line.startswith('step 0 after 10.0 s without matching: '
                                               '/greenhouse/applied_control (2 of 3 readers)')


def test_a_timeout_of_zero_opens_at_once_and_of_infinity_never():
    log = Logger()
    assert _qos.MatchGate(lambda: ['x'], 0.0, log, 'step 0').open() and log.lines == []
    now = [0.0]
    gate = _qos.MatchGate(lambda: ['x'], float('inf'), log, 'offering', clock=lambda: now[0])
    now[0] = 1e9
    assert not gate.open() and not gate.open()


def test_unmatched_counts_the_graphs_readers_of_each_topic():
    assert _qos.unmatched({contract.CLOCK_TOPIC: Endpoint(1),
                           contract.WEATHER.name: Endpoint(1),
                           contract.CONTROL.name: Endpoint(5)}) == \
        [f'{contract.WEATHER.name} (1 of 2 readers)']


def test_the_recorder_needs_the_rows_writers_and_the_others_it_has_discovered():
    discovered = {contract.MEASUREMENT.name: 0, contract.CONTROL.name: 1,
                  contract.DIAGNOSTICS_TOPIC: 2, contract.CONTROLLER_STATUS.name: 0}
    readers = {topic: Endpoint(0) for topic in discovered}
    readers[contract.DIAGNOSTICS_TOPIC].matched = 1
    assert _qos.unmatched_writers(readers, discovered.__getitem__) == [
        f'{contract.MEASUREMENT.name} (0 of 1 writers)',   # a row's: needed, seen or not
        f'{contract.CONTROL.name} (0 of 1 writers)', f'{contract.DIAGNOSTICS_TOPIC} (1 of 2 '
                                                     'writers)']
    for reader in readers.values():
        reader.matched = 2
    assert _qos.unmatched_writers(readers, discovered.__getitem__) == []


def test_the_recorder_waits_only_for_writers_it_can_match():
    """A volatile or best-effort writer is refused by the recorder's readers: counted as
    recordable, it would hold the start for the replayer's whole start-up timeout."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    assert _qos.recordable(_qos.PUBLISH)
    assert not _qos.recordable(_qos.SUBSCRIBE)   # volatile
    assert not _qos.recordable(QoSProfile(depth=10))   # ROS's default: volatile
    assert not _qos.recordable(QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT,
                                          durability=DurabilityPolicy.TRANSIENT_LOCAL))
