"""QoS of every topic, defined once: reliable, keep-last, deep enough that lock-step drops none."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from greenhouse_ros.bag.writer import OfferedQos

DEPTH = 1000
"""Lock-step keeps at most a few messages in flight; real-time mode may queue more."""

STREAM = QoSProfile(depth=DEPTH, history=HistoryPolicy.KEEP_LAST,
                    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
OFFERED = OfferedQos(depth=DEPTH)
"""The same profile as rosbag2 records it."""
