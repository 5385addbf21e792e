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


def _four_nodes(context, tmp_path, names=('metrics_recorder', 'nmpc_controller', 'plant_sim',
                                          'weather_replayer')):
    from greenhouse_ros.nodes.metrics_recorder import MetricsRecorder
    from greenhouse_ros.nodes.nmpc_controller import NMPCController
    from greenhouse_ros.nodes.plant_sim import PlantSim
    from greenhouse_ros.nodes.weather_replayer import WeatherReplayer
    make = {'metrics_recorder': lambda: MetricsRecorder(context=context, cli_args=[
                '--ros-args', '-p', f'bag_path:={tmp_path / "r" / "run.mcap"}']),
            'nmpc_controller': lambda: NMPCController(context=context, cli_args=[
                '--ros-args', '-p', 'model:=rule']),
            'plant_sim': lambda: PlantSim(context=context),
            'weather_replayer': lambda: WeatherReplayer(context=context)}
    return [make[name]() for name in names]


def test_readers_and_row_writers_are_who_subscribes_and_publishes_what(context, tmp_path):
    """_qos.READERS and ROW_WRITERS, which the start-up's matching counts on, are the four
    nodes' own subscriptions and publishers (built in one process, and listed)."""
    from greenhouse_ros.bag import contract
    nodes = _four_nodes(context, tmp_path)
    try:
        readers, writers = {}, {}
        for node in nodes:
            for sub in node.subscriptions:
                readers.setdefault(sub.topic_name, []).append(node.get_name())
            for pub in node.publishers:
                writers.setdefault(pub.topic_name, []).append(node.get_name())
        assert {t: sorted(readers.get(t, [])) for t in _qos.READERS} == \
            {t: sorted(names) for t, names in _qos.READERS.items()}
        assert set(writers) - {'/rosout', '/parameter_events'} == set(_qos.READERS)
        assert {t: writers[t] for t in _qos.ROW_WRITERS} == \
            {t: [name] for t, name in _qos.ROW_WRITERS.items()}
        assert contract.METRICS.name not in writers   # offered once the writers match
    finally:
        for node in nodes:
            node.destroy_node()


def test_the_recorder_offers_its_metrics_once_it_has_matched_the_rows_writers(
        context, tmp_path):
    """The replayer waits for that writer before step 0 (nodes/_qos.py): a recorder alone
    does not offer it, and offers it once the plant's and the replayer's writers match."""
    from greenhouse_ros.bag import contract
    [recorder] = _four_nodes(context, tmp_path, ['metrics_recorder'])

    def offered():
        return any(p.topic_name == contract.METRICS.name for p in recorder.publishers)
    try:
        assert not spin_until(context, [recorder], offered, timeout=1.0)
        others = _four_nodes(context, tmp_path, ['plant_sim', 'weather_replayer'])
        assert spin_until(context, [recorder, *others], offered)
        for node in others:
            node.destroy_node()
    finally:
        recorder.destroy_node()


def test_the_replayer_says_step_0_only_once_the_recorder_offers_its_metrics(context, tmp_path):
    """A graph whose every topic has its readers, but no recorder that has matched its
    writers (a bare subscriber here), does not start; the recorder does start it."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rosgraph_msgs.msg import Clock
    nodes = _four_nodes(context, tmp_path, ['nmpc_controller', 'plant_sim', 'weather_replayer'])
    listener = rclpy.create_node('metrics_recorder', context=context)   # a recorder's readers
    for topic in _qos.READERS:
        kind = (Clock if topic == '/clock' else DiagnosticArray if topic == '/diagnostics'
                else Float64MultiArray)
        listener.create_subscription(kind, topic, lambda m: None, _qos.RECORD)
    replayer = nodes[-1]
    try:
        assert not spin_until(context, [*nodes, listener], lambda: replayer._step >= 0,
                              timeout=2.0)
        [recorder] = _four_nodes(context, tmp_path, ['metrics_recorder'])
        nodes.append(recorder)
        assert spin_until(context, [*nodes, listener], lambda: replayer._step >= 0)
    finally:
        for node in [*nodes, listener]:
            node.destroy_node()
