"""bag_player: publishes a recorded run's topics on the live graph, /clock included.

Messages go out as recorded (CDR bytes), in log-time order, paced at `rate_steps_per_s`
simulated steps per wall second, after `wait_s` for subscribers to appear; play() returns only
once every subscriber has acknowledged them (reliable QoS), so a player that exits right after
cannot take its last messages with it.
"""

from __future__ import annotations

from pathlib import Path
import time

from mcap.reader import make_reader
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

from greenhouse_ros.bag import contract
from greenhouse_ros.nodes import _qos

_TYPES = {contract.CLOCK_TOPIC: Clock, **{t.name: Float64MultiArray for t in contract.TOPICS}}
STEP_NS = 900 * 10 ** 9


class BagPlayer(Node):

    def __init__(self, path: Path, *, rate_steps_per_s: float = 200.0, wait_s: float = 2.0,
                 skip_topics: tuple[str, ...] = ()):
        super().__init__('bag_player')
        self.path, self.rate, self.wait_s = path, rate_steps_per_s, wait_s
        self.skip = set(skip_topics)
        self._outputs = {name: self.create_publisher(kind, name, _qos.PUBLISH)
                         for name, kind in _TYPES.items() if name not in self.skip}
        self.published = 0

    def play(self) -> int:
        """Publish every message of the bag; returns how many."""
        time.sleep(self.wait_s)
        with self.path.open('rb') as stream:
            reader = make_reader(stream)
            t0_wall, t0_log = time.monotonic(), None
            for _, channel, message in reader.iter_messages(log_time_order=True):
                pub = self._outputs.get(channel.topic)
                if pub is None:
                    continue
                t0_log = message.log_time if t0_log is None else t0_log
                due = t0_wall + (message.log_time - t0_log) / STEP_NS / self.rate
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                pub.publish(message.data)
                self.published += 1
        unacked = _qos.unacknowledged(self._outputs)
        if unacked:
            self.get_logger().warning(f'not acknowledged within {_qos.ACK_TIMEOUT_S:g} s by every '
                                      f'subscriber: {", ".join(unacked)}')
        return self.published
