"""Round trip of one contract message between two processes, as the graph's nodes send them.

Usage: python bench/bench_message_latency.py [--round-trips 2000]
A `ping` node (this process) publishes a /greenhouse/measurement-shaped message for step k; a
`pong` node (a child process) decodes it as the controller does and answers with a
/greenhouse/control-shaped message for step k; ping waits for that answer before the next
step. Both spin on the nodes' executor (`nodes/_spin.make_executor`) with the graph's QoS
(`nodes/_qos`). Prints the median and p95 round trip [ms]. The lock-step graph passes four
such hops in series per step (controller -> plant -> replayer -> plant -> controller, SPEC §7),
so two round trips are its floor per step from messaging alone, whatever the controller costs:
the soak's graph / in-process ratio cannot get below (in-process step + 2 round trips) /
in-process step (README, "Soak").
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

import numpy as np

from greenhouse_ros.bag import contract
from greenhouse_ros.nodes import _qos
from greenhouse_ros.nodes._messages import from_msg, to_msg
from greenhouse_ros.nodes._spin import make_executor

PING, PONG = '/bench/latency/ping', '/bench/latency/pong'
RUN_ID = 'rbenchlatency00'
Y = np.array([3.5, 800.0, 15.0, 70.0])
WARM_UP = 20
"""Round trips before the counted ones (the first ones allocate)."""


def pong() -> None:
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray
    rclpy.init()
    node = Node('latency_pong')
    publisher = node.create_publisher(Float64MultiArray, PONG, _qos.PUBLISH)

    def answer(msg: Float64MultiArray) -> None:
        sample = from_msg(contract.MEASUREMENT, msg, RUN_ID)
        publisher.publish(to_msg(contract.CONTROL, sample.step, np.zeros(3), RUN_ID))
    node.create_subscription(Float64MultiArray, PING, answer, _qos.SUBSCRIBE)
    executor = make_executor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.5)
    except (KeyboardInterrupt, ExternalShutdownException):   # ping's terminate()
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def ping(round_trips: int) -> np.ndarray:
    """Round-trip times [s] of `round_trips` steps, after the two nodes have matched."""
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray
    rclpy.init()
    node = Node('latency_ping')
    publisher = node.create_publisher(Float64MultiArray, PING, _qos.PUBLISH)
    answered: list[int] = []
    node.create_subscription(
        Float64MultiArray, PONG,
        lambda msg: answered.append(from_msg(contract.CONTROL, msg, RUN_ID).step),
        _qos.SUBSCRIBE)
    executor = make_executor()
    executor.add_node(node)
    times = []
    try:
        deadline = time.monotonic() + 30.0
        while publisher.get_subscription_count() < 1 or node.count_publishers(PONG) < 1:
            if time.monotonic() > deadline:
                raise RuntimeError('the pong process did not match within 30 s')
            executor.spin_once(timeout_sec=0.1)
        for step in range(WARM_UP + round_trips):
            t0 = time.perf_counter()
            publisher.publish(to_msg(contract.MEASUREMENT, step, Y, RUN_ID))
            while not answered or answered[-1] != step:
                if time.perf_counter() - t0 > 10.0:
                    raise RuntimeError(f'no answer to step {step} within 10 s')
                executor.spin_once(timeout_sec=1.0)
            if step >= WARM_UP:
                times.append(time.perf_counter() - t0)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return np.array(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--round-trips', type=int, default=2000)
    parser.add_argument('--pong', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.pong:
        pong()
        return
    child = subprocess.Popen([sys.executable, __file__, '--pong'])
    try:
        times = ping(args.round_trips) * 1e3
    finally:
        child.terminate()
        child.wait(timeout=10)
    median, p95 = float(np.median(times)), float(np.percentile(times, 95))
    print(f'{times.size} round trips of a contract message between two processes: median '
          f'{median:.3f} ms, p95 {p95:.3f} ms; four hops per lock-step step: '
          f'{2 * median:.2f} ms a step from messaging alone')


if __name__ == '__main__':
    main()
