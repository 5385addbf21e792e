"""plant_sim: the van Henten plant; measures y(k), applies the control in force over step k.

On the weather of step k it integrates the previous step with the control in force and
publishes y(k) and x(k); on a control for the current step it makes it the control in force
and acknowledges it on the applied-control topic. A control that misses its step (real-time
mode) leaves the last one in force, and that is what is acknowledged. Step 0 is measured only
once every writer has matched the graph's readers of its topic (nodes/_qos.py: a recorder
matched later would record it after later steps). Each step's health (clamped state,
saturated or missing control, rejected messages) goes to /diagnostics.
"""

from __future__ import annotations

from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from greenhouse_ros.bag import contract
from greenhouse_ros.diagnostics import plant_diagnostic
from greenhouse_ros.errors import ContractError
from greenhouse_ros.graph_config import PlantSimConfig
from greenhouse_ros.nodes import _qos
from greenhouse_ros.nodes._messages import from_cdr, Rejections, to_cdr, to_diagnostic_cdr
from greenhouse_ros.nodes._params import declare_config
from greenhouse_ros.nodes._spin import spin_node
from greenhouse_ros.plant import VanHentenPlant


class PlantSim(Node):

    def __init__(self, **node_options: Any) -> None:
        super().__init__('plant_sim', **node_options)
        self.config = declare_config(self, PlantSimConfig)
        self.plant = VanHentenPlant()
        self._x = np.array(self.config.initial_state, dtype=float)
        self._step = -1                      # the step whose measurement was published
        self._d = np.zeros(4)                 # d(step), set by the first weather message
        self._u = np.zeros(3)                 # control in force
        self._applied_step = -1               # last step whose control was acknowledged
        self.rejections = Rejections(self.get_logger())
        self._saturated = False               # the control in force was cut to the actuators
        self._rejected_before = 0             # rejections counted up to the previous step
        # The health of the step published.
        self._health = to_diagnostic_cdr(0, [plant_diagnostic(0)], self.config.run_id)
        self._measurement_pub = self.create_publisher(
            Float64MultiArray, contract.MEASUREMENT.name, _qos.PUBLISH)
        self._state_pub = self.create_publisher(Float64MultiArray, contract.STATE.name,
                                                _qos.PUBLISH)
        self._applied_pub = self.create_publisher(
            Float64MultiArray, contract.APPLIED_CONTROL.name, _qos.PUBLISH)
        self._diagnostics_pub = self.create_publisher(
            DiagnosticArray, contract.DIAGNOSTICS_TOPIC, _qos.PUBLISH)
        writers = {contract.MEASUREMENT.name: self._measurement_pub,
                   contract.STATE.name: self._state_pub,
                   contract.APPLIED_CONTROL.name: self._applied_pub,
                   contract.DIAGNOSTICS_TOPIC: self._diagnostics_pub}
        self._step_zero = _qos.MatchGate(lambda: _qos.unmatched(writers),
                                         self.config.reader_timeout_s, self.get_logger(),
                                         'step 0')
        self._step_zero_poll: Any = None   # a timer holding step 0's weather
        # Raw: the contract's messages are read from their CDR bytes (nodes/_messages.py).
        self.create_subscription(Float64MultiArray, contract.WEATHER.name, self._on_weather,
                                 _qos.SUBSCRIBE, raw=True)
        self.create_subscription(Float64MultiArray, contract.CONTROL.name, self._on_control,
                                 _qos.SUBSCRIBE, raw=True)
        self.get_logger().info(f'van Henten plant from x0={self._x.tolist()}')

    def _on_weather(self, data: bytes) -> None:
        try:
            sample = from_cdr(contract.WEATHER, data, self.config.run_id)
        except ContractError as error:
            return self.rejections.report(contract.WEATHER.name, error)
        k = sample.step
        if k == self._step:          # the replayer said it again: so do we
            self._publish(k)
            return
        if k != self._step + 1:   # not the replayer's next step: someone else's, counted
            return self.rejections.report(contract.WEATHER.name, ContractError(
                f'{contract.WEATHER.name}: step {k} after step {self._step}, not the next'))
        if k == 0 and not self._step_zero.open():
            if self._step_zero_poll is None:   # polled till then
                self._step_zero_poll = _qos.wall_timer(self, 0.01, lambda: self._release(data))
            return
        if k > 0:
            missed = self._applied_step < k - 1
            if missed:   # missed deadline: the last control stays in force
                self.get_logger().warn(f'no control for step {k - 1}: keeping '
                                       f'{self._u.tolist()} in force')
                self._acknowledge(k - 1)
            self._x, report = self.plant.step(self._x, self._u, self._d)
            if not report.ok:
                self.get_logger().warn(f'step {k}: clamped {", ".join(report.clamped)}')
            rejected, self._rejected_before = (self.rejections.total - self._rejected_before,
                                               self.rejections.total)
            self._health = to_diagnostic_cdr(k, [plant_diagnostic(
                k, clamped=report.clamped, saturated=self._saturated, missed_control=missed,
                rejected_messages=rejected)], self.config.run_id)
        self._d = sample.values
        self._step = k
        self._publish(k)

    def _release(self, weather: bytes) -> None:
        """Measure step 0 once the gate opens (the replayer's repeats may have done it)."""
        if self._step_zero.open():
            self.destroy_timer(self._step_zero_poll)
            if self._step < 0:
                self._on_weather(weather)

    def _publish(self, k: int) -> None:
        run = self.config.run_id
        self._measurement_pub.publish(to_cdr(contract.MEASUREMENT, k, self.plant.output(self._x),
                                             run))
        self._state_pub.publish(to_cdr(contract.STATE, k, self._x, run))
        self._diagnostics_pub.publish(self._health)
        if self._applied_step == k:
            self._applied_pub.publish(to_cdr(contract.APPLIED_CONTROL, k, self._u, run))

    def _on_control(self, data: bytes) -> None:
        try:
            sample = from_cdr(contract.CONTROL, data, self.config.run_id)
        except ContractError as error:
            return self.rejections.report(contract.CONTROL.name, error)
        if sample.step != self._step or self._applied_step == self._step:
            self.get_logger().warn(f'{contract.CONTROL.name}: control for step {sample.step} '
                                   f'at step {self._step}: dropped', throttle_duration_sec=2.0)
            return
        self._u, saturated = self.plant.saturate(sample.values)
        self._saturated = saturated
        if saturated:
            self.get_logger().warn(f'step {sample.step}: control {sample.values.tolist()} '
                                   f'saturated to {self._u.tolist()}')
        self._acknowledge(sample.step)

    def _acknowledge(self, k: int) -> None:
        self._applied_step = k
        self._applied_pub.publish(to_cdr(contract.APPLIED_CONTROL, k, self._u,
                                         self.config.run_id))


def main(args: list[str] | None = None) -> int:
    return spin_node(PlantSim, args)


if __name__ == '__main__':
    raise SystemExit(main())
