"""The graph's QoS (nodes/_qos.py): late readers get history, any reliable writer reaches the
loop's readers."""

import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Float64MultiArray

from greenhouse_ros.nodes import _qos

pytestmark = pytest.mark.ros


@pytest.fixture
def context(ros_env):
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(ros_env['ROS_DOMAIN_ID']))
    yield ctx
    rclpy.try_shutdown(context=ctx)


def spin_until(context, nodes, done, timeout=10.0):
    executor = SingleThreadedExecutor(context=context)
    for node in nodes:
        executor.add_node(node)
    deadline = time.monotonic() + timeout
    while not done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
    executor.shutdown()
    return done()


def test_a_recorder_that_matches_after_the_first_messages_still_gets_them(context):
    writer_node = rclpy.create_node('writer', context=context)
    pub = writer_node.create_publisher(Float64MultiArray, '/qos_test', _qos.PUBLISH)
    for k in range(5):   # no reader exists yet: a volatile writer would drop all five
        pub.publish(Float64MultiArray(data=[float(k)]))
    reader_node = rclpy.create_node('late_recorder', context=context)
    inbox = []
    reader_node.create_subscription(Float64MultiArray, '/qos_test',
                                    lambda m: inbox.append(m.data[0]), _qos.RECORD)
    spin_until(context, [writer_node, reader_node], lambda: len(inbox) >= 5)
    assert inbox == [0.0, 1.0, 2.0, 3.0, 4.0]


def test_a_publisher_with_ros_default_qos_reaches_the_loops_readers(context):
    """Your own controller, created with create_publisher(type, topic, 10), drives the plant."""
    reader_node = rclpy.create_node('plant_like', context=context)
    inbox = []
    reader_node.create_subscription(Float64MultiArray, '/qos_test',
                                    lambda m: inbox.append(m.data[0]), _qos.SUBSCRIBE)
    writer_node = rclpy.create_node('users_controller', context=context)
    pub = writer_node.create_publisher(Float64MultiArray, '/qos_test', 10)
    nodes = [writer_node, reader_node]
    # A volatile writer delivers only to matched readers: wait for the match, then publish.
    assert spin_until(context, nodes, lambda: pub.get_subscription_count() >= 1), \
        'a default-QoS writer never matched the loop reader'
    pub.publish(Float64MultiArray(data=[7.0]))
    spin_until(context, nodes, lambda: len(inbox) >= 1)
    assert inbox == [7.0]
