"""nmpc_controller: the economic MPC behind /greenhouse/control.

For step k it waits for y(k), the forecast of step k and the control applied over step k-1
(its rate limits are taken against what the plant really applied), then publishes u(k), how
it was decided, and its health on /diagnostics (greenhouse_ros.diagnostics). A message it
cannot use is logged and dropped; until valid inputs arrive it holds its last output.
"""

from __future__ import annotations

from typing import Any, Callable

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from greenhouse_ros.bag import contract
from greenhouse_ros.bag.contract import Topic
from greenhouse_ros.control import EconomicMPC, Measurement
from greenhouse_ros.diagnostics import controller_diagnostic
from greenhouse_ros.errors import ContractError
from greenhouse_ros.graph_config import CONTROLLER_OF_MODEL, NMPCControllerConfig
from greenhouse_ros.nodes import _qos
from greenhouse_ros.nodes._messages import from_cdr, Rejections, to_cdr, to_diagnostic_cdr
from greenhouse_ros.nodes._params import declare_config
from greenhouse_ros.nodes._spin import spin_node
from greenhouse_ros.wiring import make_controller, NEURAL

_INPUTS = (contract.MEASUREMENT, contract.FORECAST, contract.APPLIED_CONTROL)


class NMPCController(Node):

    def __init__(self, **node_options: Any) -> None:
        super().__init__('nmpc_controller', **node_options)
        self.config = c = declare_config(self, NMPCControllerConfig)
        self.controller = make_controller(CONTROLLER_OF_MODEL[c.model], horizon=c.horizon,
                                          max_wall_time_s=c.max_wall_time_s,
                                          backend=c.backend, checkpoint=c.checkpoint,
                                          generated_code=c.generated_code)
        self._inbox: dict[str, dict[int, np.ndarray]] = {t.name: {} for t in _INPUTS}
        # The answer of the latest step: control, status and diagnostics messages.
        self._decided: dict[int, tuple[Any, ...]] = {}
        self.rejections = Rejections(self.get_logger())
        self._last_warning = ''
        self._control_pub = self.create_publisher(Float64MultiArray, contract.CONTROL.name,
                                                  _qos.PUBLISH)
        self._status_pub = self.create_publisher(
            Float64MultiArray, contract.CONTROLLER_STATUS.name, _qos.PUBLISH)
        self._diagnostics_pub = self.create_publisher(
            DiagnosticArray, contract.DIAGNOSTICS_TOPIC, _qos.PUBLISH)
        self._rejected_before = 0   # rejections counted up to the previous decision
        for topic in _INPUTS:
            self.create_subscription(Float64MultiArray, topic.name, self._callback(topic),
                                     _qos.SUBSCRIBE, raw=True)
        neural = ''
        if c.model in NEURAL:   # which back-off: the checkpoint's own or NEURAL_MPC's
            primary = getattr(self.controller, 'primary', None)
            neural = f', backend {c.backend}' + (
                f', back-off {primary.config.tightening.describe()}' + (
                    f', output correction {primary.config.output_correction:g} '
                    f'({primary.config.correction_mode})'
                    if primary.config.output_correction else '')
                if isinstance(primary, EconomicMPC) else '')
        self.get_logger().info(f'{self.controller.name}: model {c.model}, horizon {c.horizon}'
                               f'{neural}')

    def _answer_publishers(self) -> tuple[Any, ...]:
        return self._control_pub, self._status_pub, self._diagnostics_pub

    def _callback(self, topic: Topic) -> Callable[[bytes], None]:
        return lambda data: self._on_input(topic, data)

    def _on_input(self, topic: Topic, data: bytes) -> None:
        try:
            sample = from_cdr(topic, data, self.config.run_id)
        except ContractError as error:
            self.rejections.report(topic.name, error)
            return
        k = sample.step + 1 if topic is contract.APPLIED_CONTROL else sample.step
        if k in self._decided:      # asked again (a lost message): answer the same
            if topic is contract.MEASUREMENT:
                for out, pub in zip(self._decided[k], self._answer_publishers()):
                    pub.publish(out)
            return
        self._inbox[topic.name].setdefault(sample.step, sample.values)
        self._decide(k)

    def _decide(self, k: int) -> None:
        y = self._inbox[contract.MEASUREMENT.name].get(k)
        forecast = self._inbox[contract.FORECAST.name].get(k)
        applied = (np.zeros(3) if k == 0
                   else self._inbox[contract.APPLIED_CONTROL.name].get(k - 1))
        if y is None or forecast is None or applied is None:
            return
        u, status = self.controller.act(Measurement(k, y, applied), forecast)
        fallback = contract.FALLBACK_CODES.get(status.fallback, 0)
        rejected, self._rejected_before = (self.rejections.total - self._rejected_before,
                                           self.rejections.total)
        run = self.config.run_id
        outputs = (to_cdr(contract.CONTROL, k, u, run),
                   to_cdr(contract.CONTROLLER_STATUS, k, [status.solve_time_s, status.iterations,
                                                          float(status.ok), fallback,
                                                          float(bool(status.warning))], run),
                   to_diagnostic_cdr(k, [controller_diagnostic(
                       k, status, max_wall_time_s=self.config.max_wall_time_s,
                       rejected_messages=rejected)], run))
        for out, pub in zip(outputs, self._answer_publishers()):
            pub.publish(out)
        if not status.ok:
            self.get_logger().warn(f'step {k}: {status.reason}; fallback {status.fallback}')
        if status.warning and status.warning != self._last_warning:   # once per new warning
            self.get_logger().warn(f'step {k}: outside the training range: {status.warning}')
        self._last_warning = status.warning
        self._decided = {k: outputs}   # only the latest answer can be asked for again
        for box in self._inbox.values():
            for old in [s for s in box if s < k]:
                del box[old]


def main(args: list[str] | None = None) -> int:
    return spin_node(NMPCController, args)


if __name__ == '__main__':
    raise SystemExit(main())
