"""metrics_recorder: records every topic of the run to one MCAP file and publishes running scores.

Messages are stored as received (CDR bytes) with simulated time as log time: the step a
message carries times 900 s (the /clock value for /clock). SIGINT or SIGTERM finalise the file.
"""

from __future__ import annotations

from datetime import datetime
from pathlib import Path
import sys
from typing import Any, Callable

from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

from greenhouse_ros import __version__
from greenhouse_ros.bag import BagWriter, contract, TrajectoryAssembler
from greenhouse_ros.bag.contract import Topic
from greenhouse_ros.errors import ContractError
from greenhouse_ros.graph_config import MetricsRecorderConfig
from greenhouse_ros.nodes import _qos
from greenhouse_ros.nodes._messages import from_msg, Rejections, to_msg
from greenhouse_ros.nodes._params import declare_config
from greenhouse_ros.nodes._spin import spin_node
from greenhouse_ros.scores import score

_RECORDED = tuple(t for t in contract.TOPICS if t is not contract.METRICS)


class MetricsRecorder(Node):

    def __init__(self, **node_options: Any) -> None:
        super().__init__('metrics_recorder', **node_options)
        self.config = c = declare_config(self, MetricsRecorderConfig)
        path = Path(c.bag_path or f'bags/run-{datetime.now():%Y%m%d-%H%M%S}.mcap')
        self.assembler = TrajectoryAssembler()
        self.rejections = Rejections(self.get_logger())
        self._last_scored = -1
        self.writer = BagWriter(path, chunk_size=c.chunk_size_kib * 1024, metadata={
            'scenario': c.scenario, 'controller': c.controller, 'start': c.start,
            'step_s': '900.0', 'package_version': __version__,
            'recorded_at': datetime.now().isoformat(timespec='seconds')})
        self.writer.add_topic(contract.CLOCK_TOPIC, contract.CLOCK_TYPE, _qos.OFFERED)
        self.create_subscription(Clock, contract.CLOCK_TOPIC, self._on_clock, _qos.STREAM,
                                 raw=True)
        for topic in (*_RECORDED, contract.METRICS):
            self.writer.add_topic(topic.name, contract.FLOAT64_MULTI_ARRAY, _qos.OFFERED)
        for topic in _RECORDED:
            self.create_subscription(Float64MultiArray, topic.name, self._callback(topic),
                                     _qos.STREAM, raw=True)
        self._metrics_pub = self.create_publisher(Float64MultiArray, contract.METRICS.name,
                                                  _qos.STREAM)
        self.get_logger().info(f'recording to {path}')

    def _callback(self, topic: Topic) -> Callable[[bytes], None]:
        return lambda data: self._on_message(topic, data)

    def _on_clock(self, data: bytes) -> None:
        clock = deserialize_message(data, Clock).clock
        self.writer.write(contract.CLOCK_TOPIC, data, clock.sec * 10 ** 9 + clock.nanosec)

    def _on_message(self, topic: Topic, data: bytes) -> None:
        msg = deserialize_message(data, Float64MultiArray)
        try:
            sample = from_msg(topic, msg)
        except ContractError as error:
            self.assembler.rejected += 1
            self.rejections.report(topic.name, error)
            step = 0   # a message without a usable step is logged at the season start
        else:
            self.assembler.add(topic, sample)
            step = sample.step
        self.writer.write(topic.name, data, int(step * 900 * 10 ** 9))
        if topic is contract.MEASUREMENT and step > self._last_scored \
                and step % self.config.metrics_period_steps == 0:
            self._publish_metrics(step)

    def _publish_metrics(self, step: int) -> None:
        if self.assembler.last_complete_step() < step:
            return
        self._last_scored = step
        s = score(self.assembler.trajectory())
        values = [s.temp_violation_pct, s.hum_violation_pct, s.epi_hfl_m2, s.dry_matter_g_m2,
                  s.heating_kwh_m2, s.co2_kg_m2, float(self.assembler.rejected)]
        msg = to_msg(contract.METRICS, step, values)
        self._metrics_pub.publish(msg)
        self.writer.write(contract.METRICS.name, serialize_message(msg), int(step * 900e9))

    def destroy_node(self) -> None:
        self.writer.close()
        # The context may already be shut down (SIGINT), so this goes to stderr directly.
        print(f'[INFO] [metrics_recorder]: closed {self.writer.path} '
              f'({self.writer.messages} messages)', file=sys.stderr)
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return spin_node(MetricsRecorder, args)


if __name__ == '__main__':
    raise SystemExit(main())
