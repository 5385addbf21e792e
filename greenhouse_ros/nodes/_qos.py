"""QoS of every topic, defined once: reliable, keep-last, deep enough that lock-step drops none.

ROS graph discovery runs ahead of DDS matching: a node can see a subscriber in the graph before
its own writer has matched that reader, and what a volatile writer publishes in between is lost
for that reader (a recorder once missed step 0 this way). So every writer offers transient
local: a reader that asks for it and matches late still gets the writer's last DEPTH messages.
The recorder asks for it; the loop's own readers (plant, controller, replayer) stay volatile so
that any publisher matches them, your own controller with ROS's default QoS included (a
transient-local reader refuses a volatile writer): a message lost to them at start-up is
published again by the replayer's lock-step timeout.
"""

from collections.abc import Mapping

from rclpy.duration import Duration
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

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
