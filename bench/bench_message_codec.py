"""The contract's messages through rclpy's message path and through bag/cdr.py, side by side.

Usage: python bench/bench_message_codec.py [--number 20000]
For a measurement and a 24-step forecast (the graph's smallest and largest contract messages)
and a plant's /diagnostics: the time to read one (rclpy's deserialization + from_msg against
from_cdr) and to write one (to_msg + serialization against to_cdr), best of three repeats of
--number calls each, and the ratio. Both paths are checked to give the same sample (reads) and
the same message back (writes) before anything is timed. Below the table, /diagnostics read
by the bag reader's decoder (cdr.decode_diagnostic_array) beside mcap_ros2's decoder built from
the schema text, which read_bag used before.
"""

import argparse
import timeit

from diagnostic_msgs.msg import DiagnosticArray
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64MultiArray

from greenhouse_ros.bag import cdr, contract
from greenhouse_ros.bag.schema import message_definition
from greenhouse_ros.diagnostics import plant_diagnostic
from greenhouse_ros.nodes._messages import (from_cdr, from_msg, to_cdr, to_diagnostic_array,
                                            to_diagnostic_cdr, to_msg)

RUN = 'r0123456789abcdef'


def best_us(call, number: int) -> float:
    return min(timeit.repeat(call, number=number, repeat=3)) / number * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--number', type=int, default=20000)
    args = parser.parse_args()
    print('| message | operation | rclpy message [us] | CDR bytes [us] | ratio |')
    print('|---|---|---:|---:|---:|')
    cases = ((contract.MEASUREMENT, np.array([100.0, 700.0, 15.0, 70.0])),
             (contract.FORECAST, np.tile([100.0, 7e-4, 10.0, 5e-3], (24, 1))))
    for topic, values in cases:
        data = to_cdr(topic, 7, values, RUN)
        msg = to_msg(topic, 7, values, RUN)
        if deserialize_message(data, Float64MultiArray) != msg:
            raise SystemExit(f'{topic.name}: to_cdr and to_msg disagree')
        ours, theirs = from_cdr(topic, data, RUN), from_msg(topic, msg, RUN)
        if ours.step != theirs.step or not np.array_equal(ours.values, theirs.values):
            raise SystemExit(f'{topic.name}: from_cdr and from_msg disagree')
        read = (best_us(lambda: from_msg(topic, deserialize_message(data, Float64MultiArray),
                                         RUN), args.number),
                best_us(lambda: from_cdr(topic, data, RUN), args.number))
        write = (best_us(lambda: serialize_message(to_msg(topic, 7, values, RUN)), args.number),
                 best_us(lambda: to_cdr(topic, 7, values, RUN), args.number))
        for operation, (slow, fast) in (('read', read), ('write', write)):
            print(f'| {topic.name} | {operation} | {slow:.1f} | {fast:.1f} | '
                  f'{slow / fast:.1f} |')
    health = [plant_diagnostic(5, clamped=('x_temp',), saturated=True, rejected_messages=3)]
    if deserialize_message(to_diagnostic_cdr(5, health, RUN), DiagnosticArray) \
            != to_diagnostic_array(5, health, RUN):
        raise SystemExit('/diagnostics: to_diagnostic_cdr and to_diagnostic_array disagree')
    slow = best_us(lambda: serialize_message(to_diagnostic_array(5, health, RUN)), args.number)
    fast = best_us(lambda: to_diagnostic_cdr(5, health, RUN), args.number)
    print(f'| /diagnostics | write | {slow:.1f} | {fast:.1f} | {slow / fast:.1f} |')
    data = to_diagnostic_cdr(5, health, RUN)
    schema = Schema(id=1, name=contract.DIAGNOSTIC_ARRAY, encoding='ros2msg',
                    data=message_definition(contract.DIAGNOSTIC_ARRAY).encode())
    schema_decoder = DecoderFactory().decoder_for('cdr', schema)
    ours = cdr.decode_diagnostic_array(data)
    theirs = [(s.level[0] if isinstance(s.level, bytes) else int(s.level), s.name, s.message,
               s.hardware_id, [(v.key, v.value) for v in s.values])
              for s in schema_decoder(data).status]
    if ours != theirs:
        raise SystemExit('/diagnostics: decode_diagnostic_array and mcap_ros2 disagree')
    slow = best_us(lambda: schema_decoder(data), args.number)
    fast = best_us(lambda: cdr.decode_diagnostic_array(data), args.number)
    print(f'\n/diagnostics read in a bag: mcap_ros2 from the schema {slow:.1f} us, '
          f'cdr.decode_diagnostic_array {fast:.1f} us ({slow / fast:.1f} times faster)')


if __name__ == '__main__':
    main()
