"""QoS of every topic, defined once: reliable, keep-last, deep enough that lock-step drops none.

Transient local, because ROS graph discovery runs ahead of DDS matching: a node can see a
subscriber in the graph before its own writer has matched that reader, and a volatile writer
drops what it publishes in between (a recorder once missed step 0 this way). With transient
local a reader that matches late still gets the writer's last DEPTH messages.
"""

from collections.abc import Mapping

from rclpy.duration import Duration
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from greenhouse_ros.bag.writer import OfferedQos

DEPTH = 1000
"""Lock-step keeps at most a few messages in flight; real-time mode may queue more."""

STREAM = QoSProfile(depth=DEPTH, history=HistoryPolicy.KEEP_LAST,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL)
OFFERED = OfferedQos(depth=DEPTH, durability='transient_local')
"""The same profile as rosbag2 records it."""

ACK_TIMEOUT_S = 10.0
"""How long a node that is about to exit waits for its readers to acknowledge [s]."""


def unacknowledged(publishers: Mapping[str, Publisher]) -> list[str]:
    """Wait until every matched reader has acknowledged each writer's messages (reliable QoS),
    so a node that exits right after cannot take its last messages with it; return the topics
    still unacknowledged after ACK_TIMEOUT_S."""
    return [name for name, pub in publishers.items()
            if not pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))]
