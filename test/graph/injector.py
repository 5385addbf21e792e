"""A stranger on the graph's domain: publishes bad or foreign messages on every input topic.

Usage: python injector.py SECONDS  (prints how many messages it sent, and how many of them were
forgeries of a step the graph was at)
Each kind breaks the contract in its own way, but the foreign step, which is valid and
plausible but for a step no season reaches. Every topic gets two publishers, one with ROS's
default QoS (volatile: the loop's readers take it, the recorder refuses it and says so) and one
transient local (the recorder takes it too), which take turns through the kinds. And it races
the graph: on every weather message it hears, it sends on every input topic a valid,
plausible message for that very step (FORGERIES: naming no run, and naming another run), which
the graph's nodes, whose run is RUN, must ignore.
"""

import math
import struct
import sys
import time

import numpy as np

from greenhouse_ros.bag import cdr, contract

TOPICS = (contract.WEATHER, contract.FORECAST, contract.MEASUREMENT, contract.CONTROL,
          contract.APPLIED_CONTROL)
FOREIGN_STEP = 10 ** 6
"""A step far beyond any season: a well-formed message for it is foreign, not a conflict."""
RUN = 'rgraph'
"""The run identity of the graph under test (its nodes' `run_id`)."""
FORGERIES = {'no run': '', 'another run': 'rstranger'}
"""The run identity each kind of forgery of the current step names."""


def _valid(topic, step=3, run_id=''):
    """A contract-valid message (dims, data) of `topic`: every field mid-range."""
    middle = [sum(contract.PLAUSIBLE[name]) / 2 for name in topic.fields]
    rows = 3 if topic.rows_label != 'sample' else 1
    return contract.encode(topic, step, np.tile(middle, (rows, 1)) if rows > 1 else middle,
                           run_id)


def _with_value(topic, value, field=0):
    dims, data = _valid(topic)
    data[1 + field] = value
    return dims, data


def _with_step(topic, step):
    dims, data = _valid(topic)
    data[0] = step
    return dims, data


def _dims(topic, change):
    dims, data = _valid(topic)
    dims = [list(d) for d in dims]
    change(dims)
    return [tuple(d) for d in dims], data


KINDS = {   # name: (topic -> (dims, data, data_offset)), the error it must raise
    'short data': (lambda t: (_valid(t)[0], _valid(t)[1][:-1], 0), 'values, layout says'),
    'no layout': (lambda t: ([], _valid(t)[1], 0), 'layout has 0 dimensions'),
    'empty': (lambda t: ([], [], 0), 'layout has 0 dimensions'),
    'not a run identity': (lambda t: (_valid(t)[0] + [('extra', 1, 1)], _valid(t)[1], 0),
                           "third dimension ('extra', 1, 1) is not a run identity"),
    'four dimensions': (lambda t: (_valid(t, run_id=RUN)[0] + [('extra', 1, 1)], _valid(t)[1],
                                   0), 'layout has 4 dimensions'),
    'wrong labels': (lambda t: (_dims(t, lambda d: d[1].__setitem__(0, 'step,a,b'))[0],
                                _valid(t)[1], 0), 'field labels'),
    'wrong rows label': (lambda t: (_dims(t, lambda d: d[0].__setitem__(0, 'rows'))[0],
                                    _valid(t)[1], 0), 'does not describe'),
    'wrong stride': (lambda t: (_dims(t, lambda d: d[1].__setitem__(2, d[1][2] + 1))[0],
                                _valid(t)[1], 0), 'does not describe'),
    'data offset': (lambda t: (*_valid(t), 1), 'does not describe'),
    'nan': (lambda t: (*_with_value(t, math.nan), 0), '=nan is not finite'),
    '+inf': (lambda t: (*_with_value(t, math.inf), 0), '=inf is not finite'),
    '-inf': (lambda t: (*_with_value(t, -math.inf, field=1), 0), '=-inf is not finite'),
    'huge': (lambda t: (*_with_value(t, 1e308), 0), '=1e+308 is outside its plausible range'),
    'below range': (lambda t: (*_with_value(t, -1e6, field=1), 0),
                    '=-1000000.0 is outside its plausible range'),
    'negative step': (lambda t: (*_with_step(t, -1.0), 0), 'step=-1.0 is not a step number'),
    'fractional step': (lambda t: (*_with_step(t, 2.5), 0), 'step=2.5 is not a step number'),
    'nan step': (lambda t: (*_with_step(t, math.nan), 0), 'step=nan is not a step number'),
    # Even with the graph's run identity (anyone who hears the traffic can copy it), a step
    # the graph is not at changes nothing.
    'foreign step': (lambda t: (*_valid(t, FOREIGN_STEP, RUN), 0), None),
}


RAW_KINDS = {   # name: (topic -> CDR bytes that are no Float64MultiArray), the error it must raise
    'truncated payload': (lambda t: cdr.encode(*_valid(t))[:-5], 'holds fewer than the'),
    'parameter-list encapsulation': (lambda t: b'\x00\x03\x00\x00' + cdr.encode(*_valid(t))[4:],
                                     "CDR encapsulation '00030000'"),
    'forged sequence length': (lambda t: b'\x00\x01\x00\x00' + struct.pack('<I', 10 ** 9),
                               'layout says 1000000000 dimensions'),
}
"""Sent as raw bytes (rclpy's typed subscription cannot even take these)."""


def build(kind, topic):
    """The message (or, for RAW_KINDS, the bytes) of `kind` on `topic`."""
    if kind in RAW_KINDS:
        return RAW_KINDS[kind][0](topic)
    return _message(*KINDS[kind][0](topic))


def _message(dims, data, offset=0):
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=int(size), stride=int(stride))
                      for label, size, stride in dims]
    msg.layout.data_offset = offset
    msg.data = [float(v) for v in data]
    return msg


def main(seconds: float) -> int:
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import Float64MultiArray
    rclpy.init()
    node = rclpy.create_node('injector')
    latched = QoSProfile(depth=100, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    publishers = [(topic, node.create_publisher(Float64MultiArray, topic.name, qos))
                  for topic in TOPICS for qos in (100, latched)]
    kinds = [*KINDS, *RAW_KINDS]
    messages = {(kind, topic.name): build(kind, topic) for kind in kinds for topic in TOPICS}
    sent, rounds, end = 0, 0, time.monotonic() + seconds
    forged, seen_steps = 0, set()

    def forge(msg):   # a valid message of every input topic for the step the graph is at
        nonlocal sent, forged
        step = msg.data[0] if len(msg.data) else math.nan
        # Once per step: this node hears its own weather messages too.
        if not (0 <= step < FOREIGN_STEP and step == int(step)) or step in seen_steps:
            return
        seen_steps.add(step)
        step = int(step)
        for topic, publisher in publishers:
            for run_id in FORGERIES.values():
                publisher.publish(_message(*_valid(topic, step, run_id)))
                sent, forged = sent + 1, forged + 1
    node.create_subscription(Float64MultiArray, contract.WEATHER.name, forge, 100)
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.0)
        for i, (topic, publisher) in enumerate(publishers):
            # A topic's two publishers take turns through the kinds.
            kind = kinds[(2 * rounds + i % 2) % len(kinds)]
            publisher.publish(messages[(kind, topic.name)])
            sent += 1
        rounds += 1
        time.sleep(0.01)
    node.destroy_node()
    rclpy.try_shutdown()
    return sent, forged


if __name__ == '__main__':
    print(*main(float(sys.argv[1])))
