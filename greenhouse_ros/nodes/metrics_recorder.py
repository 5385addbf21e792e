"""metrics_recorder: records every topic of the run to one MCAP file and publishes running scores.

Messages are stored as received (CDR bytes) with simulated time as log time: the step a
message carries times 900 s (the /clock value for /clock, the header stamp for /diagnostics,
which are stored as they come). SIGINT or SIGTERM finalise the file.
"""

from __future__ import annotations

from datetime import datetime
from pathlib import Path
import sys
from typing import Any, Callable

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

from greenhouse_ros import __version__
from greenhouse_ros.bag import BagWriter, cdr, contract, TrajectoryAssembler
from greenhouse_ros.bag.contract import Topic
from greenhouse_ros.errors import ContractError
from greenhouse_ros.graph_config import MetricsRecorderConfig
from greenhouse_ros.nodes import _qos
from greenhouse_ros.nodes._messages import from_cdr, Rejections, to_cdr
from greenhouse_ros.nodes._params import declare_config
from greenhouse_ros.nodes._spin import spin_node
from greenhouse_ros.scores.metrics import RunningScores

_RECORDED = tuple(t for t in contract.TOPICS if t is not contract.METRICS)


class MetricsRecorder(Node):

    def __init__(self, **node_options: Any) -> None:
        super().__init__('metrics_recorder', **node_options)
        self.config = c = declare_config(self, MetricsRecorderConfig)
        # A folder per run: the folder is the rosbag2 bag (its metadata.yaml names one file).
        path = Path(c.bag_path or f'bags/run-{datetime.now():%Y%m%d-%H%M%S}/run.mcap')
        self.assembler = TrajectoryAssembler()
        self.rejections = Rejections(self.get_logger())
        self.running = RunningScores()
        self._readers: dict[str, Any] = {}
        self.writer = BagWriter(path, chunk_size=c.chunk_size_kib * 1024, metadata={
            'scenario': c.scenario, 'controller': c.controller, 'start': c.start,
            'step_s': '900.0', 'package_version': __version__, 'run_id': c.run_id,
            'recorded_at': datetime.now().isoformat(timespec='seconds')})
        self._record(Clock, contract.CLOCK_TOPIC, contract.CLOCK_TYPE, self._on_clock)
        self._record(DiagnosticArray, contract.DIAGNOSTICS_TOPIC, contract.DIAGNOSTIC_ARRAY,
                     self._on_diagnostics)
        for topic in _RECORDED:
            self._record(Float64MultiArray, topic.name, contract.FLOAT64_MULTI_ARRAY,
                         self._callback(topic))
        self.writer.add_topic(contract.METRICS.name, contract.FLOAT64_MULTI_ARRAY, _qos.OFFERED)
        # The metrics are offered once every reader has matched its writers: the replayer
        # waits for that writer before step 0, so no step 0 reaches the bag from the history,
        # after later steps (nodes/_qos.py). No time limit: the replayer's start-up has one.
        self._metrics_pub: Any = None
        self._matched = _qos.MatchGate(
            lambda: _qos.unmatched_writers(self._readers, self._compatible_writers),
            float('inf'), self.get_logger(), contract.METRICS.name)
        self._poll = _qos.wall_timer(self, 0.05, self._offer_metrics)
        self.get_logger().info(f'recording to {path}')

    def _offer_metrics(self) -> None:
        """Offer the metrics once the readers have matched their writers, at the latest when a
        row completes (its writers matched, whatever else the graph holds)."""
        if self._metrics_pub is None and (self._matched.open() or self.running.rows):
            self.destroy_timer(self._poll)
            self._metrics_pub = self.create_publisher(Float64MultiArray, contract.METRICS.name,
                                                      _qos.PUBLISH)

    def _compatible_writers(self, topic: str) -> int:
        """Publishers of `topic` in this node's graph whose QoS its readers can match (a
        volatile or best-effort writer is refused, and would be waited for in vain)."""
        return sum(_qos.recordable(info.qos_profile)
                   for info in self.get_publishers_info_by_topic(topic))

    def _record(self, kind: Any, topic: str, type_name: str,
                callback: Callable[[bytes], None]) -> None:
        """Subscribe (raw CDR, transient local) and register the topic in the bag; a writer
        whose QoS this reader refuses (volatile) is reported, not silently left out."""
        self.writer.add_topic(topic, type_name, _qos.OFFERED)

        def refused(status: Any) -> None:
            self.get_logger().error(
                f'{topic}: a publisher offers a QoS this recorder cannot match (policy '
                f'{status.last_policy_kind}, {status.total_count} so far): its messages are '
                'not recorded; publish with durability transient_local (README, "QoS")')
        self._readers[topic] = self.create_subscription(
            kind, topic, callback, _qos.RECORD, raw=True,
            event_callbacks=SubscriptionEventCallbacks(incompatible_qos=refused))

    def _callback(self, topic: Topic) -> Callable[[bytes], None]:
        return lambda data: self._on_message(topic, data)

    # The bag stores the bytes as they came; only the time stamp is read from them here (the
    # scorer reads the rest).
    def _on_clock(self, data: bytes) -> None:
        self._write_stamped(contract.CLOCK_TOPIC, data)

    def _on_diagnostics(self, data: bytes) -> None:
        self._write_stamped(contract.DIAGNOSTICS_TOPIC, data)

    def _write_stamped(self, topic: str, data: bytes) -> None:
        try:
            stamp_ns = cdr.stamp_ns(data, topic)
        except ContractError as error:
            self.assembler.rejected += 1
            self.rejections.report(topic, error)
            stamp_ns = 0   # logged at the season start, as other messages without a step
        self.writer.write(topic, data, stamp_ns)

    def _on_message(self, topic: Topic, data: bytes) -> None:
        try:
            sample = from_cdr(topic, data, self.config.run_id)
        except ContractError as error:
            self.assembler.rejected += 1
            self.rejections.report(topic.name, error)
            step = 0   # a message without a usable step is logged at the season start
        else:
            self.assembler.add(topic, sample)
            step = sample.step
        self.writer.write(topic.name, data, int(step * 900 * 10 ** 9))
        # Each row is scored once, when it completes: constant work per step, so a season of
        # 35,040 steps costs per step what its first day does.
        while (row := self.assembler.row(self.running.rows)) is not None:
            self.running.add(*row)
            if (self.running.rows - 1) % self.config.metrics_period_steps == 0:
                self._publish_metrics(self.running.rows - 1)
            # Only the next row's inputs are needed: the bag has the rest (memory stays flat).
            self.assembler.forget_before(self.running.rows - 1)

    def recorded_steps(self) -> int:
        """How many rows (steps 0, 1, ...) the bag holds complete."""
        return self.running.rows

    def recorded_messages(self) -> int:
        """How many messages the bag holds so far."""
        return self.writer.messages

    def _publish_metrics(self, step: int) -> None:
        metrics = self.running.metrics()
        values = [metrics[name] for name in contract.METRIC_FIELDS[:-1]]
        data = to_cdr(contract.METRICS, step, [*values, float(self.assembler.rejected)],
                      self.config.run_id)
        self._offer_metrics()
        self._metrics_pub.publish(data)
        self.writer.write(contract.METRICS.name, data, int(step * 900e9))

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
