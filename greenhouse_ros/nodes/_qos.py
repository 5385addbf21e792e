"""QoS of every topic, defined once: reliable, keep-last, deep enough that lock-step drops none.

ROS graph discovery runs ahead of DDS matching: a node can see a subscriber in the graph before
its own writer has matched that reader, and what a volatile writer publishes in between is lost
for that reader (a recorder once missed step 0 this way). So every writer offers transient
local: a reader that asks for it and matches late still gets the writer's last DEPTH messages.
The recorder asks for it; the loop's own readers (plant, controller, replayer) stay volatile so
that any publisher matches them, your own controller with ROS's default QoS included (a
transient-local reader refuses a volatile writer): a message lost to them at start-up is
published again by the replayer's lock-step timeout.

History comes late, though: a writer that the recorder matches only after step 0 hands it
steps 0, 1, ... after later steps of other writers (a plant's step 0 once reached the file after
step 75), and a recorder killed before its next chunk loses them (its bag has no complete step).
Live delivery needs both ends matched, and each end learns of the other on its own. So the run
waits before step 0 for both: the recorder offers /greenhouse/metrics only once its readers
have matched the writers (MatchGate over unmatched_writers: the rows' writers, ROW_WRITERS,
and any other it has discovered), the replayer waits to see that writer in the graph, and the
plant measures step 0 only once its writers have matched the graph's readers (READERS).
"""

from collections.abc import Mapping
import time
from typing import Any, Callable, Protocol

from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from greenhouse_ros.bag import contract
from greenhouse_ros.bag.writer import OfferedQos

DEPTH = 1000
"""Lock-step keeps at most a few messages in flight; real-time mode may queue more."""


def _profile(durability: DurabilityPolicy) -> QoSProfile:
    return QoSProfile(depth=DEPTH, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


PUBLISH = _profile(DurabilityPolicy.TRANSIENT_LOCAL)
"""Every writer of the graph."""
SUBSCRIBE = _profile(DurabilityPolicy.VOLATILE)
"""Readers of the loop: compatible with every reliable writer."""
RECORD = _profile(DurabilityPolicy.TRANSIENT_LOCAL)
"""The recorder's readers: history of writers matched late (a volatile writer is refused and
reported, nodes/metrics_recorder.py)."""


def recordable(offered: QoSProfile) -> bool:
    """Whether a writer offering `offered` can be matched by the recorder's RECORD readers."""
    return (offered.reliability == ReliabilityPolicy.RELIABLE
            and offered.durability == DurabilityPolicy.TRANSIENT_LOCAL)


OFFERED = OfferedQos(depth=DEPTH, durability='transient_local')
"""PUBLISH as rosbag2 records it."""

ACK_TIMEOUT_S = 10.0
"""How long a node that is about to exit waits for its readers to acknowledge [s]."""


def unacknowledged(publishers: Mapping[str, Publisher]) -> list[str]:
    """Wait until every matched reader has acknowledged each writer's messages (reliable QoS),
    so a node that exits right after cannot take its last messages with it; return the topics
    still unacknowledged after ACK_TIMEOUT_S."""
    return [name for name, pub in publishers.items()
            if not pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))]


READERS: dict[str, tuple[str, ...]] = {
    contract.CLOCK_TOPIC: ('metrics_recorder',),
    contract.WEATHER.name: ('plant_sim', 'metrics_recorder'),
    contract.FORECAST.name: ('nmpc_controller', 'metrics_recorder'),
    contract.MEASUREMENT.name: ('nmpc_controller', 'weather_replayer', 'metrics_recorder'),
    contract.STATE.name: ('metrics_recorder',),
    contract.APPLIED_CONTROL.name: ('nmpc_controller', 'weather_replayer', 'metrics_recorder'),
    contract.CONTROL.name: ('plant_sim', 'metrics_recorder'),
    contract.CONTROLLER_STATUS.name: ('metrics_recorder',),
    contract.DIAGNOSTICS_TOPIC: ('metrics_recorder',),
}
"""The graph's own nodes that read each topic the loop publishes (the metrics have none)."""

ROW_WRITERS: dict[str, str] = {
    contract.WEATHER.name: 'weather_replayer', contract.MEASUREMENT.name: 'plant_sim',
    contract.STATE.name: 'plant_sim', contract.APPLIED_CONTROL.name: 'plant_sim'}
"""The writers of the topics a bag's row is made of (bag.TrajectoryAssembler.missing), which
any run has: the recorder waits to have matched them (the others: those it has discovered)."""


class _Writer(Protocol):
    def get_subscription_count(self) -> int: ...


class _Reader(Protocol):
    def get_publisher_count(self) -> int: ...


def unmatched(publishers: Mapping[str, _Writer]) -> list[str]:
    """'<topic> (n of N readers)' for each writer that has matched fewer readers (DDS matching,
    not graph discovery) than the graph has on its topic (READERS)."""
    return [f'{topic} ({n} of {len(READERS[topic])} readers)'
            for topic, pub in publishers.items()
            if (n := pub.get_subscription_count()) < len(READERS[topic])]


def unmatched_writers(subscriptions: Mapping[str, _Reader], discovered: Callable[[str], int]
                      ) -> list[str]:
    """'<topic> (n of N writers)' for each reader that has matched fewer writers (DDS matching)
    than the topic's row writer (ROW_WRITERS: one) or, for the other topics, than `discovered`
    (the node's count of the topic's publishers in its graph) says there are."""
    short = []
    for topic, sub in subscriptions.items():
        needed = max(int(topic in ROW_WRITERS), discovered(topic))
        if (n := sub.get_publisher_count()) < needed:
            short.append(f'{topic} ({n} of {needed} writers)')
    return short


class MatchGate:
    """Open once `unmatched()` (a list of what is not matched yet) is empty, or timeout_s after
    it was first asked (then with a warning naming what is missing: a graph of other nodes,
    your own controller say, may have fewer readers); says once what it waits for. Once open
    it stays open."""

    def __init__(self, unmatched: Callable[[], list[str]], timeout_s: float, logger: Any,
                 what: str, clock: Callable[[], float] = time.monotonic):
        """what: what waits, for the log ('step 0', '/greenhouse/metrics')."""
        self._unmatched = unmatched
        self._timeout_s = timeout_s
        self._logger = logger
        self._what = what
        self._clock = clock
        self._since: float | None = None
        self.is_open = timeout_s <= 0

    def open(self) -> bool:
        """Whether it is open now (cheap: poll it)."""
        if self.is_open:
            return True
        now = self._clock()
        missing = self._unmatched()
        if self._since is None:
            self._since = now
            if missing:
                self._logger.info(f'{self._what} waits for DDS matching: {", ".join(missing)}')
        if not missing:
            self.is_open = True
        elif now - self._since >= self._timeout_s:
            self._logger.warn(f'{self._what} after {now - self._since:.1f} s without matching: '
                              f'{", ".join(missing)} (a recorder that matches later records '
                              'step 0 after later steps)')
            self.is_open = True
        return self.is_open


def wall_timer(node: Any, period_s: float, callback: Callable[[], None]) -> Any:
    """A timer of `node` on the steady clock: a node with use_sim_time has its own on /clock,
    which stands still until step 1."""
    return node.create_timer(period_s, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))
