"""The hand-written CDR codec of Float64MultiArray against rclpy's own serialization, and every
way a stranger's bytes can be malformed."""

from collections import Counter
import struct

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from greenhouse_ros.bag import cdr, contract
from greenhouse_ros.diagnostics import Diagnostic, Level, plant_diagnostic
from greenhouse_ros.errors import ContractError
from greenhouse_ros.nodes._messages import (from_cdr, from_msg, to_cdr, to_diagnostic_array,
                                            to_diagnostic_cdr, to_msg)

RUN = 'r0123abcd'

# (dims, data, data_offset): the contract's shapes and what else a Float64MultiArray can hold.
LAYOUTS = [
    ([], [], 0),
    ([('sample', 1, 5)], [1.0], 0),
    ([('sample', 1, 5), ('step,y_dw,y_co2,y_temp,y_rh', 5, 5), ('run:' + RUN, 1, 1)],
     [7.0, 3.5, 500.0, 15.0, 80.0], 0),
    ([('a', 2, 2), ('bc', 3, 3), ('def', 4, 4), ('ghij', 5, 5)], [np.nan, -np.inf, 1e308], 9),
    ([('température °C', 1, 1)], [-0.0, 5e-324], 0),
    ([('x' * 300, 4294967295, 0)], list(np.linspace(-1, 1, 97)), 4294967295),
]


def message(dims, data, data_offset):
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=size, stride=stride)
                      for label, size, stride in dims]
    msg.layout.data_offset = data_offset
    msg.data = [float(v) for v in data]
    return msg


def fields(msg):
    return ([(d.label, d.size, d.stride) for d in msg.layout.dim], np.array(msg.data),
            msg.layout.data_offset)


def same(decoded, dims, data, data_offset):
    got_dims, got_data, got_offset = decoded
    assert got_dims == dims and got_offset == data_offset
    np.testing.assert_array_equal(got_data, np.asarray(data, dtype=float))
    assert got_data.dtype == np.float64 and got_data.flags.writeable


@pytest.mark.parametrize('dims, data, data_offset', LAYOUTS)
def test_bytes_read_as_rclpy_writes_them_and_written_as_rclpy_reads_them(
        dims, data, data_offset):
    msg = message(dims, data, data_offset)
    same(cdr.decode(serialize_message(msg)), dims, data, data_offset)
    written = cdr.encode(dims, data, data_offset)
    same(fields(deserialize_message(written, Float64MultiArray)), dims, data, data_offset)
    # Same length and the same bytes but for the padding, which rclpy leaves uninitialised.
    theirs = serialize_message(msg)
    assert len(written) == len(theirs)
    same(cdr.decode(written), dims, data, data_offset)


@pytest.mark.parametrize('topic', contract.TOPICS, ids=lambda t: t.name)
def test_every_topic_reads_the_same_through_either_path(topic):
    rows = 24 if topic.rows_label != 'sample' else 1
    low = np.array([contract.PLAUSIBLE[f][0] for f in topic.fields])
    high = np.array([contract.PLAUSIBLE[f][1] for f in topic.fields])
    values = np.linspace(low, high, rows + 2)[1:-1]
    values = values if rows > 1 else values[0]
    for run in ('', RUN):
        msg = to_msg(topic, 41, values, run)
        assert deserialize_message(to_cdr(topic, 41, values, run), Float64MultiArray) == msg
        ours, theirs = from_cdr(topic, serialize_message(msg), run), from_msg(topic, msg, run)
        assert (ours.step, ours.run_id) == (theirs.step, theirs.run_id) == (41, run)
        np.testing.assert_array_equal(ours.values, theirs.values)


def test_big_endian_bytes_read_like_little_endian_ones():
    label = b'sample\x00'
    body = (struct.pack('>I', 1) + struct.pack('>I', len(label)) + label + b'\x00'
            + struct.pack('>II', 1, 2) + struct.pack('>II', 0, 2)   # the doubles at 32: aligned
            + struct.pack('>dd', 1.5, -2.0))
    same(cdr.decode(b'\x00\x00\x00\x00' + body), [('sample', 1, 2)], [1.5, -2.0], 0)


def test_xcdr2_plain_bytes_align_doubles_to_four_as_fast_cdr_reads_them():
    label = b'ab\x00\x00'
    body = (struct.pack('<I', 1) + struct.pack('<I', 3) + label + struct.pack('<II', 1, 1)
            + struct.pack('<II', 0, 1) + struct.pack('<d', 2.5))   # the double at 28
    xcdr2 = b'\x00\x07\x00\x00' + body
    same(cdr.decode(xcdr2), [('ab', 1, 1)], [2.5], 0)
    same(fields(deserialize_message(xcdr2, Float64MultiArray)), [('ab', 1, 1)], [2.5], 0)


@pytest.mark.parametrize('header', [b'\x00\x02\x00\x00', b'\x00\x03\x00\x00', b'\x00\x09\x00\x00',
                                    b'\xff\xff\x00\x00', b'', b'\x00'])
def test_an_encapsulation_other_than_plain_cdr_is_refused_naming_it(header):
    with pytest.raises(ContractError, match=r'/greenhouse/control: CDR encapsulation'):
        cdr.decode(header + cdr.encode(*LAYOUTS[2][:2])[4:], '/greenhouse/control')


def test_every_truncation_is_a_contract_error_not_a_crash():
    for dims, data, offset in LAYOUTS:
        full = cdr.encode(dims, data, offset)
        for n in range(len(full)):
            try:
                decoded = cdr.decode(full[:n], '/greenhouse/state')
            except ContractError as error:
                assert str(error).startswith('/greenhouse/state: ')
            else:   # only the zero padding after an empty data array may go unnoticed
                assert not data and n >= len(full) - 4
                same(decoded, dims, data, offset)


def test_random_corruption_raises_a_contract_error_or_decodes_without_hanging():
    rng = np.random.default_rng(3)
    valid = [cdr.encode(*layout) for layout in LAYOUTS]
    errors = 0
    for trial in range(3000):
        buffer = bytearray(valid[trial % len(valid)])
        for at in rng.integers(0, len(buffer), size=rng.integers(1, 4)):
            buffer[at] = int(rng.integers(0, 256))
        try:
            dims, data, _ = cdr.decode(bytes(buffer))
        except ContractError:
            errors += 1
        else:
            assert len(dims) <= 16 and data.size <= len(buffer) // 8
    assert 0 < errors < 3000   # both outcomes happen: the trials test something


def test_a_forged_dimension_count_is_refused_before_any_label_is_read():
    forged = b'\x00\x01\x00\x00' + struct.pack('<I', 10 ** 9)
    with pytest.raises(ContractError, match='10+ dimensions'):
        cdr.decode(forged)


def test_a_label_that_is_not_utf8_is_named():
    good = cdr.encode([('ab', 1, 1)], [1.0])
    with pytest.raises(ContractError, match="label b'\\\\xff\\\\xfe"):
        cdr.decode(good.replace(b'ab\x00', b'\xff\xfe\x00'))


def test_time_stamps_read_from_clock_and_diagnostics_bytes():
    clock = serialize_message(Clock(clock=Time(sec=900 * 35040, nanosec=7)))
    assert cdr.stamp_ns(clock) == 900 * 35040 * 10 ** 9 + 7
    diagnostics = DiagnosticArray()
    diagnostics.header.stamp = Time(sec=1800, nanosec=0)
    diagnostics.header.frame_id = 'greenhouse'
    assert cdr.stamp_ns(serialize_message(diagnostics)) == 1800 * 10 ** 9
    with pytest.raises(ContractError, match='/clock: 8 bytes'):
        cdr.stamp_ns(clock[:8], '/clock')


def slow_read(topic, buffer):
    """What a TopicReader must answer: the whole way, every time."""
    try:
        return contract.decode(topic, *cdr.decode(buffer, topic.name))
    except ContractError as error:
        return str(error)


def reader_read(reader, buffer):
    try:
        return reader.read(buffer)
    except ContractError as error:
        return str(error)


def assert_same_answer(ours, theirs):
    if isinstance(theirs, str):
        assert ours == theirs
    else:
        assert (ours.step, ours.run_id) == (theirs.step, theirs.run_id)
        np.testing.assert_array_equal(ours.values, theirs.values)


@pytest.mark.parametrize('topic', [contract.MEASUREMENT, contract.FORECAST],
                         ids=lambda t: t.name)
def test_a_topic_reader_answers_as_decode_whatever_came_before(topic):
    """Valid messages of the topic, corrupted ones (values only: the remembered layout's
    path; layout bytes: the whole way) and rclpy's own bytes, in a random order: every
    answer, sample or error, is decode's."""
    rng = np.random.default_rng(5)
    rows = 24 if topic.rows_label != 'sample' else 1
    low = np.array([contract.PLAUSIBLE[f][0] for f in topic.fields])
    high = np.array([contract.PLAUSIBLE[f][1] for f in topic.fields])
    reader = cdr.TopicReader(topic)
    kinds = Counter()
    for trial in range(1500):
        values = rng.uniform(low, high, size=(rows, len(topic.fields)))
        values = values if rows > 1 else values[0]
        run = ('', RUN)[trial // 100 % 2]
        step = int(rng.integers(0, 35040))
        buffer = bytearray(to_cdr(topic, step, values, run) if trial % 10
                           else serialize_message(to_msg(topic, step, values, run)))
        header = len(buffer) - 8 * rows * (len(topic.fields) + 1)
        kind = rng.choice(4, p=[0.5, 0.2, 0.15, 0.15])
        if kind == 1:     # a byte of the values
            buffer[int(rng.integers(header, len(buffer)))] = int(rng.integers(0, 256))
        elif kind == 2:   # a byte of the layout
            buffer[int(rng.integers(0, header))] = int(rng.integers(0, 256))
        elif kind == 3:   # longer or shorter
            buffer = buffer + b'\x00' * 8 if rng.integers(0, 2) else buffer[:-8]
        buffer = bytes(buffer)
        ours, theirs = reader_read(reader, buffer), slow_read(topic, buffer)
        assert_same_answer(ours, theirs)
        kinds[(int(kind), isinstance(theirs, str))] += 1
    # Each kind of change was tried, and values alone both passed and failed.
    assert {k for k, _ in kinds} == {0, 1, 2, 3} and kinds[(1, True)] and kinds[(1, False)]
    # and the remembered layout was used (rclpy's padding differs from ours: those parse).
    assert reader.parsed < 1000, reader.parsed


DIAGNOSTICS = [
    [],
    [plant_diagnostic(0)],
    [plant_diagnostic(35040, clamped=('x_temp', 'x_hum'), saturated=True, missed_control=True,
                      rejected_messages=12)],
    [Diagnostic('nmpc_controller: décision', Level.ERROR, 'température hors plage °C',
                (('a', ''), ('', 'b'), ('key' * 40, 'v' * 301))),
     Diagnostic('x', Level.STALE, '', ())],
]


@pytest.mark.parametrize('diagnostics', DIAGNOSTICS)
@pytest.mark.parametrize('run', ['', RUN])
def test_diagnostics_bytes_are_the_message_rclpy_would_write(diagnostics, run):
    """The nodes publish /diagnostics as bytes too: rclpy reads them back as the very message
    to_diagnostic_array builds, as long as rclpy's own, and the recorder finds the stamp."""
    ours = to_diagnostic_cdr(96, diagnostics, run)
    message = to_diagnostic_array(96, diagnostics, run)
    assert deserialize_message(ours, DiagnosticArray) == message
    assert len(ours) == len(serialize_message(message))
    assert cdr.stamp_ns(ours) == 96 * 900 * 10 ** 9


def statuses_of(message):
    """What decode_diagnostic_array should give for an rclpy DiagnosticArray."""
    return [(s.level[0], s.name, s.message, s.hardware_id, [(v.key, v.value) for v in s.values])
            for s in message.status]


@pytest.mark.parametrize('diagnostics', DIAGNOSTICS)
@pytest.mark.parametrize('run', ['', RUN])
def test_diagnostics_read_back_from_rclpys_bytes_and_ours(diagnostics, run):
    """The bag reader's decoder gives every field of the message rclpy serialized (its padding
    not zeroed) and of the bytes the nodes publish."""
    message = to_diagnostic_array(96, diagnostics, run)
    message.header.frame_id = 'serre'   # a header string the nodes leave empty
    expected = statuses_of(message)
    assert cdr.decode_diagnostic_array(serialize_message(message)) == expected
    assert cdr.decode_diagnostic_array(to_diagnostic_cdr(96, diagnostics, run)) == expected


def test_big_endian_diagnostics_read_like_little_endian_ones():
    body = b''

    def string(text: bytes) -> bytes:   # its length aligned to 4 from the body's start
        return b'\x00' * (-len(body) % 4) + struct.pack('>I', len(text) + 1) + text + b'\x00'

    def count(n: int) -> bytes:
        return b'\x00' * (-len(body) % 4) + struct.pack('>I', n)
    body += struct.pack('>iI', 900, 0)
    body += string(b'')   # frame_id
    body += count(1) + bytes([2])   # one status, level ERROR
    for text in (b'plant_sim: health', b'clamped', b'greenhouse_ros'):
        body += string(text)
    body += count(1)
    body += string(b'run_id')
    body += string(RUN.encode())
    assert cdr.decode_diagnostic_array(b'\x00\x00\x00\x00' + body) == [
        (2, 'plant_sim: health', 'clamped', 'greenhouse_ros', [('run_id', RUN)])]


def test_every_truncation_of_diagnostics_is_a_contract_error():
    full = to_diagnostic_cdr(96, DIAGNOSTICS[3], RUN)
    for n in range(len(full)):
        with pytest.raises(ContractError, match='^/diagnostics: '):
            cdr.decode_diagnostic_array(full[:n])


def test_corrupt_diagnostics_raise_a_contract_error_or_decode_without_hanging():
    """Random bytes changed (counts and lengths among them): an error that names the topic, or
    statuses whose strings all came from the buffer; never a hang or another exception."""
    rng = np.random.default_rng(5)
    valid = [to_diagnostic_cdr(96, d, RUN) for d in DIAGNOSTICS[1:]]
    outcomes = Counter()
    for trial in range(2000):
        buffer = bytearray(valid[trial % len(valid)])
        for at in rng.integers(4, len(buffer), size=rng.integers(1, 4)):
            buffer[at] = int(rng.integers(0, 256))
        try:
            statuses = cdr.decode_diagnostic_array(bytes(buffer))
        except ContractError as error:
            assert str(error).startswith('/diagnostics: ')
            outcomes['refused'] += 1
        else:
            text = sum(len(s[1]) + len(s[2]) + len(s[3]) + sum(len(k) + len(v) for k, v in s[4])
                       for s in statuses)
            assert text <= len(buffer)
            outcomes['read'] += 1
    assert outcomes['refused'] and outcomes['read']


def test_a_diagnostics_string_that_is_not_utf8_is_named():
    good = to_diagnostic_cdr(96, [Diagnostic('x', Level.OK, 'ab', ())], '')
    with pytest.raises(ContractError, match="string b'\\\\xff\\\\xfe' is not UTF-8"):
        cdr.decode_diagnostic_array(good.replace(b'ab\x00', b'\xff\xfe\x00'))
