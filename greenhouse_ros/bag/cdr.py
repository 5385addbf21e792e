"""The graph's messages in CDR (XCDR1, as Fast DDS and rosbag2 store it), by hand:
std_msgs/Float64MultiArray and diagnostic_msgs/DiagnosticArray both ways, and the time stamp
that /clock and /diagnostics begin with read.

The graph's nodes publish and take the contract's messages as bytes through this codec: rclpy's
own path builds a Python message with a MultiArrayDimension object per dimension and checks
every float in Python on the way out, and converts back on the way in; in a lock-step season
that was a large share of each node's time per step (README, "Soak"). The bytes are the same
layout rclpy writes (tests compare both ways), padding zeroed where rclpy leaves whatever
memory held.

Layout after the 4-byte encapsulation header (offsets from the end of it; each primitive is
aligned to its size, at most 8 in CDR, at most 4 in XCDR2's plain encoding):
    uint32 n_dims, then per dimension: uint32 len, label bytes + NUL, uint32 size, uint32 stride
    uint32 data_offset; uint32 n_data; float64 data[n_data]
"""

from __future__ import annotations

import functools
import struct
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from greenhouse_ros.bag import contract
from greenhouse_ros.bag.contract import Dimension, Sample, Topic
from greenhouse_ros.errors import ContractError

_LITTLE = b'\x00\x01\x00\x00'
"""Encapsulation CDR_LE, no options: what this codec writes."""
_ENCAPSULATIONS = {b'\x00\x00': ('>', 8), b'\x00\x01': ('<', 8),   # CDR: BE, LE
                   b'\x00\x06': ('>', 4), b'\x00\x07': ('<', 4)}   # XCDR2 plain: BE, LE
"""Encapsulations read: (byte order, largest alignment). A Float64MultiArray is a final type,
so the parameter-list and delimited kinds are not its encodings: refused."""
_MAX_DIMS = 16
"""A layout with more dimensions is not one of the contract's (it has 2 or 3): refused before
any label is read, so a forged count cannot make a receiver loop."""


def encode(dims: Sequence[Dimension], data: NDArray[np.float64] | Sequence[float],
           data_offset: int = 0) -> bytes:
    """The serialized Float64MultiArray of `dims` and `data` (little endian)."""
    values = np.ascontiguousarray(data, dtype='<f8')
    return _header(tuple(map(tuple, dims)), values.size, data_offset) + values.tobytes()


@functools.lru_cache(maxsize=1024)
def _header(dims: tuple[Dimension, ...], n_data: int, data_offset: int) -> bytes:
    """Everything before the doubles: the same for every message of a topic in a run."""
    parts = [_LITTLE, struct.pack('<I', len(dims))]
    at = 4   # body offset written so far
    for label, size, stride in dims:
        text = label.encode() + b'\x00'
        pad = -(at + 4 + len(text)) % 4
        parts.append(struct.pack('<I', len(text)) + text + b'\x00' * pad
                     + struct.pack('<II', size, stride))
        at += 4 + len(text) + pad + 8
    parts.append(struct.pack('<II', data_offset, n_data))
    at += 8
    parts.append(b'\x00' * (-at % 8))   # rclpy aligns the doubles even when there are none
    return b''.join(parts)


def decode(buffer: bytes, topic: str = 'message') -> tuple[list[Dimension], NDArray[np.float64],
                                                           int]:
    """(dims, data, data_offset) of a serialized Float64MultiArray.

    Raises:
        ContractError: naming `topic` and what is wrong, for bytes that are not one.
    """
    return _parse(buffer, topic)[:3]


def _encapsulation(buffer: bytes, topic: str) -> tuple[str, int]:
    """(byte order, largest alignment) of a buffer's encapsulation; ContractError naming
    `topic` for one that is not plain CDR or XCDR2."""
    kind = _ENCAPSULATIONS.get(bytes(buffer[:2]))
    if kind is None:
        raise ContractError(f'{topic}: CDR encapsulation {bytes(buffer[:4]).hex()!r} is not '
                            'plain CDR or XCDR2 (00 00, 00 01, 00 06 or 00 07)')
    return kind


def _parse(buffer: bytes, topic: str) -> tuple[list[Dimension], NDArray[np.float64], int, int]:
    """`decode`, and the byte at which the doubles begin."""
    kind = _encapsulation(buffer, topic)
    endian, largest = kind
    body = memoryview(buffer)[4:]
    u32 = struct.Struct(endian + 'I')
    two_u32 = struct.Struct(endian + 'II')

    def truncated(at: int) -> ContractError:
        return ContractError(f'{topic}: CDR payload of {len(body) + 4} bytes ends inside its '
                             f'layout (at byte {at + 4})')
    at = 0
    try:
        (n_dims,) = u32.unpack_from(body, 0)
        if n_dims > _MAX_DIMS:
            raise ContractError(f'{topic}: layout says {n_dims} dimensions (at most '
                                f'{_MAX_DIMS} read)')
        at = 4
        dims = []
        for _ in range(n_dims):
            (length,) = u32.unpack_from(body, at)
            text = bytes(body[at + 4:at + 4 + length])
            if length == 0 or len(text) != length or text[-1] != 0:
                raise truncated(at)
            at += 4 + length
            at += -at % 4
            size, stride = two_u32.unpack_from(body, at)
            at += 8
            try:
                dims.append((text[:-1].decode(), size, stride))
            except UnicodeDecodeError as error:
                raise ContractError(f'{topic}: dimension label {text[:80]!r} is not UTF-8'
                                    ) from error
        data_offset, n_data = two_u32.unpack_from(body, at)
    except struct.error as error:
        raise truncated(at) from error
    at += 8
    at += -at % largest
    if len(body) < at + 8 * n_data and n_data:
        raise ContractError(f'{topic}: CDR payload of {len(body) + 4} bytes holds fewer than '
                            f'the {n_data} values it announces')
    data = np.frombuffer(body, dtype=endian + 'f8', count=n_data, offset=at if n_data else 0)
    return dims, data.astype(float), data_offset, 4 + at


class TopicReader:
    """`contract.decode` of one topic's serialized messages, the layout read once.

    A topic's messages in a run all begin with the same bytes (encapsulation, dimensions,
    offset, count, padding), and those bytes are all the layout check reads: so after a message
    whose layout is valid, one that begins with the very same bytes and is as long only has
    its values read and checked. Any other goes the whole way and becomes the one remembered.
    Either way the sample or the error is decode's.
    """

    def __init__(self, topic: Topic):
        self.topic = topic
        # (bytes before the doubles, message length, rows, run identity, dtype) of the last
        # valid layout, as one tuple so that it is replaced at once.
        self._known: tuple[bytes, int, int, str, str] | None = None
        self.parsed = 0
        """How many messages were read the whole way."""

    def read(self, buffer: bytes) -> Sample:
        """The message's sample (not yet checked for its run: contract.require_run).

        Raises:
            ContractError: as decode, for bytes or a message that break the contract.
        """
        buffer = bytes(buffer)   # (a no-op for the bytes rclpy hands a raw subscription)
        known = self._known
        if known is not None and len(buffer) == known[1] and buffer.startswith(known[0]):
            header, _, rows, run_id, dtype = known
            table = np.frombuffer(buffer, dtype=dtype, offset=len(header)).astype(float)
            return contract.check_data(self.topic, table.reshape(rows, -1), run_id)
        self.parsed += 1
        dims, data, data_offset, at = _parse(buffer, self.topic.name)
        rows, run_id = contract.check_layout(self.topic, dims, len(data), data_offset)
        if len(buffer) == at + 8 * len(data):   # (trailing bytes: read, not remembered)
            endian = _ENCAPSULATIONS[bytes(buffer[:2])][0]
            self._known = (bytes(buffer[:at]), len(buffer), rows, run_id, endian + 'f8')
        return contract.check_data(self.topic, data.reshape(rows, -1), run_id)


Status = tuple[int, str, str, str, Sequence[tuple[str, str]]]
"""(level, name, message, hardware_id, key/values) of a diagnostic_msgs/DiagnosticStatus."""


def encode_diagnostic_array(stamp_sec: int, statuses: Sequence[Status],
                            frame_id: str = '') -> bytes:
    """The serialized diagnostic_msgs/DiagnosticArray (little endian) of `statuses`, stamped
    `stamp_sec` s: the bytes rclpy writes for the same message, padding zeroed.

    Layout after the encapsulation: int32 sec, uint32 nanosec, string frame_id; uint32
    n_status, then per status: byte level, string name, message, hardware_id, uint32
    n_values, per value string key, value (a string: uint32 length with its NUL, aligned to 4,
    the bytes, NUL).
    """
    out = bytearray(_LITTLE)

    def align4() -> None:
        out.extend(b'\x00' * (-(len(out) - 4) % 4))

    def string(text: str) -> None:
        data = text.encode() + b'\x00'
        align4()
        out.extend(struct.pack('<I', len(data)))
        out.extend(data)

    out.extend(struct.pack('<iI', stamp_sec, 0))
    string(frame_id)
    align4()
    out.extend(struct.pack('<I', len(statuses)))
    for level, name, message, hardware_id, values in statuses:
        out.append(level)
        string(name)
        string(message)
        string(hardware_id)
        align4()
        out.extend(struct.pack('<I', len(values)))
        for key, value in values:
            string(key)
            string(value)
    return bytes(out)


def decode_diagnostic_array(buffer: bytes, topic: str = '/diagnostics') -> list[Status]:
    """The statuses of a serialized diagnostic_msgs/DiagnosticArray (the layout of
    `encode_diagnostic_array`, either byte order; the header is skipped, not checked).

    The bag reader counts a run's health with it: mcap_ros2's decoder, built from the schema
    text, took about three times as long a message (`bench/bench_message_codec.py`), a
    quarter of the time to read a bag. Strings are read as mcap_ros2 read them (length 0 or 1:
    empty; the terminator, the string's last byte, is not checked).

    Raises:
        ContractError: naming `topic`, for bytes that end inside the message, a string that is
            not UTF-8, or an encapsulation that is not plain CDR.
    """
    kind = _encapsulation(buffer, topic)
    body = bytes(buffer[4:])   # (every field here aligns to 4 at most: both kinds alike)
    u32 = struct.Struct(kind[0] + 'I')
    at = 0

    def string() -> str:
        nonlocal at
        at += -at % 4
        (length,) = u32.unpack_from(body, at)
        at += 4
        if at + length > len(body):
            raise struct.error('string past the end')
        text = body[at:at + length - 1] if length > 1 else b''
        at += length
        try:
            return text.decode()
        except UnicodeDecodeError as error:
            raise ContractError(f'{topic}: string {text[:80]!r} is not UTF-8') from error

    statuses: list[Status] = []
    try:
        at = 8   # int32 sec, uint32 nanosec
        string()   # frame_id
        at += -at % 4
        (n_status,) = u32.unpack_from(body, at)
        at += 4
        for _ in range(n_status):   # each takes 17 bytes or more: a forged count ends soon
            if at >= len(body):
                raise struct.error('status past the end')
            level = body[at]
            at += 1
            name, message, hardware_id = string(), string(), string()
            at += -at % 4
            (n_values,) = u32.unpack_from(body, at)
            at += 4
            values = [(string(), string()) for _ in range(n_values)]
            statuses.append((level, name, message, hardware_id, values))
    except struct.error as error:
        raise ContractError(f'{topic}: CDR payload of {len(buffer)} bytes ends inside its '
                            f'DiagnosticArray (at byte {at + 4})') from error
    return statuses


def stamp_ns(buffer: bytes, topic: str = 'message') -> int:
    """The time [ns] a serialized message begins with: rosgraph_msgs/Clock's clock, or a
    std_msgs/Header's stamp (DiagnosticArray); its other fields are not read.

    Raises:
        ContractError: for bytes too short or not plain CDR.
    """
    kind = _ENCAPSULATIONS.get(bytes(buffer[:2]))
    if kind is None or len(buffer) < 12:
        raise ContractError(f'{topic}: {len(buffer)} bytes ({bytes(buffer[:4]).hex()!r}...) do '
                            'not begin with a plain-CDR time stamp')
    sec, nanosec = struct.unpack_from(kind[0] + 'iI', buffer, 4)
    return sec * 10 ** 9 + nanosec
