"""weather_replayer: owns the simulated clock; publishes /clock, the weather and its forecast.

Lock-step (real_time_factor 0): step k+1 starts when the plant reports the control it applies
over step k. Real time: a wall timer starts a step every 900 s / real_time_factor.
"""

from __future__ import annotations

import time
from typing import Any

from builtin_interfaces.msg import Time
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

from greenhouse_ros.bag import contract
from greenhouse_ros.errors import ContractError
from greenhouse_ros.graph_config import parse_start, WeatherReplayerConfig
from greenhouse_ros.nodes import _qos
from greenhouse_ros.nodes._messages import from_cdr, Rejections, to_cdr
from greenhouse_ros.nodes._params import declare_config
from greenhouse_ros.nodes._spin import spin_node
from greenhouse_ros.wiring import make_weather, scenario_name

# Who must be there before step 0: (topic, publishers, subscribers) at least, counting this
# node's own subscriptions: a writer of each and the graph's readers (_qos.READERS), and the
# recorder's metrics, which it offers once its readers have matched the writers (_qos.py).
_GRAPH = (*((topic.name, 1, len(_qos.READERS[topic.name]))
            for topic in (contract.MEASUREMENT, contract.CONTROL, contract.APPLIED_CONTROL)),
          (contract.METRICS.name, 1, 0))
STARTUP_REPEAT_S = 1.0
"""Lock-step: step 0 is said again this often [s] until this run's plant applies a control for
it. The readiness check counts nodes, not runs (another graph on the domain satisfies it), and
the readers are volatile, so a plant that starts after step 0 was said never hears it, and a
controller whose readers match after the plant measured step 0 never hears that measurement
(the plant says it again when step 0 is said again; the controller answers a repeat with the
same control)."""


class WeatherReplayer(Node):

    def __init__(self, **node_options: Any) -> None:
        super().__init__('weather_replayer', **node_options)
        self.config = c = declare_config(self, WeatherReplayerConfig)
        self.weather = make_weather(c.weather, start=parse_start(c.start), days=c.days,
                                    seed=c.seed)
        self.steps = len(self.weather)
        self.finished = False
        self.rejections = Rejections(self.get_logger())
        self._step = -1
        self._last_publish = 0.0
        self._measured = -1   # the last step this run's plant measured
        self._clock_pub = self.create_publisher(Clock, contract.CLOCK_TOPIC, _qos.PUBLISH)
        self._weather_pub = self.create_publisher(Float64MultiArray, contract.WEATHER.name,
                                                  _qos.PUBLISH)
        self._forecast_pub = self.create_publisher(Float64MultiArray, contract.FORECAST.name,
                                                   _qos.PUBLISH)
        # Raw: the contract's messages are read from their CDR bytes (nodes/_messages.py).
        self.create_subscription(Float64MultiArray, contract.APPLIED_CONTROL.name,
                                 self._on_applied_control, _qos.SUBSCRIBE, raw=True)
        self.create_subscription(Float64MultiArray, contract.MEASUREMENT.name,
                                 self._on_measurement, _qos.SUBSCRIBE, raw=True)
        self._started_at = time.monotonic()
        # Lock-step polls for start-up and lost messages; real time starts a step per tick.
        period = 0.1 if c.real_time_factor == 0 else self.weather.step_s / c.real_time_factor
        self._timer = self.create_timer(period, self._on_timer)
        mode = 'lock-step' if c.real_time_factor == 0 else f'real time x{c.real_time_factor:g}'
        self.get_logger().info(f'{scenario_name(self.weather)}: {self.steps} steps of 900 s, '
                               f'{mode}, forecast {c.horizon} steps')

    # ---- stepping ----
    def _publish_step(self, k: int) -> None:
        again, self._step = k == self._step, k
        self._last_publish = time.monotonic()
        stamp = Time(sec=int(k * self.weather.step_s), nanosec=0)
        self._clock_pub.publish(Clock(clock=stamp))
        run = self.config.run_id
        self._weather_pub.publish(to_cdr(contract.WEATHER, k, self.weather.forecast(k, 1)[0],
                                         run))
        if k < self.steps:   # the final step is measured, not controlled: no forecast for it
            self._forecast_pub.publish(to_cdr(contract.FORECAST, k,
                                              self.weather.forecast(k, self.config.horizon),
                                              run))
        if not again and (k % 96 == 0 or k == self.steps):
            self.get_logger().info(f'day {k / 96:g} of {self.steps / 96:g}')
        else:
            self.get_logger().debug(f'step {k}')

    def _graph_ready(self) -> bool:
        # Our own writers must have matched their readers (DDS matching, not only discovery).
        writers = {contract.CLOCK_TOPIC: self._clock_pub,
                   contract.WEATHER.name: self._weather_pub,
                   contract.FORECAST.name: self._forecast_pub}
        return (not _qos.unmatched(writers)
                and all(self.count_publishers(t) >= pubs and self.count_subscribers(t) >= subs
                        for t, pubs, subs in _GRAPH))

    def _on_timer(self) -> None:
        c = self.config
        now = time.monotonic()
        if self._step < 0:
            waited = now - self._started_at
            if not c.wait_for_graph or self._graph_ready() or waited > c.startup_timeout_s:
                if c.wait_for_graph and waited > c.startup_timeout_s:
                    self.get_logger().warn(
                        f'starting without the whole graph after {waited:.0f} s')
                self._publish_step(0)
            return
        if c.real_time_factor > 0:
            if self._step < self.steps:
                self._publish_step(self._step + 1)
        elif self._step == 0 and \
                now - self._last_publish > min(STARTUP_REPEAT_S, c.step_timeout_s):
            missing = 'measurement' if self._measured < 0 else 'applied control'
            self.get_logger().info(f'no {missing} of step 0 yet: publishing it again')
            self._publish_step(0)
        elif now - self._last_publish > c.step_timeout_s:
            # A message was lost (or the loop is slower than the timeout): say it again.
            self.get_logger().warn(f'no applied control for step {self._step} after '
                                   f'{c.step_timeout_s:g} s: publishing it again')
            self._publish_step(self._step)

    def _on_applied_control(self, data: bytes) -> None:
        try:
            sample = from_cdr(contract.APPLIED_CONTROL, data, self.config.run_id)
        except ContractError as error:
            self.rejections.report(contract.APPLIED_CONTROL.name, error)
            return
        if self.config.real_time_factor == 0 and sample.step == self._step < self.steps:
            self._publish_step(self._step + 1)

    def _on_measurement(self, data: bytes) -> None:
        try:
            sample = from_cdr(contract.MEASUREMENT, data, self.config.run_id)
        except ContractError:
            return   # the controller and the recorder report bad measurements
        self._measured = max(self._measured, sample.step)
        if sample.step == self.steps == self._step and not self.finished:
            self.get_logger().info(f'season complete: {self.steps} steps')
            unacked = _qos.unacknowledged({contract.CLOCK_TOPIC: self._clock_pub,
                                           contract.WEATHER.name: self._weather_pub,
                                           contract.FORECAST.name: self._forecast_pub})
            if unacked:
                self.get_logger().warn(f'not acknowledged within {_qos.ACK_TIMEOUT_S:g} s by '
                                       f'every subscriber: {", ".join(unacked)}')
            self.finished = True


def main(args: list[str] | None = None) -> int:
    return spin_node(WeatherReplayer, args)


if __name__ == '__main__':
    raise SystemExit(main())
