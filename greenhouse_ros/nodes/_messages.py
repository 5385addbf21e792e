"""Float64MultiArray <-> contract samples, and diagnostics as DiagnosticArray: the only place
that builds or reads those messages.

The nodes publish and take the contract's topics as CDR bytes (`to_cdr`, `from_cdr`, through
bag/cdr.py; `/diagnostics` as `to_diagnostic_cdr`) rather than as rclpy messages: the same
bytes on the wire at a fraction of the Python work per message. `to_msg` and `from_msg` are
the same contract as messages, for code that holds an rclpy message (your own node, the
tests' strangers)."""

from __future__ import annotations

import re
from typing import Any, Sequence

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from numpy.typing import NDArray
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from greenhouse_ros.bag import cdr, contract
from greenhouse_ros.bag.contract import Sample, Topic
from greenhouse_ros.diagnostics import Diagnostic, HARDWARE_ID


def to_msg(topic: Topic, step: int, values: Sequence[float] | NDArray[np.float64],
           run_id: str) -> Float64MultiArray:
    """The message of `topic` for step k, naming run `run_id` ('' : none)."""
    dims, data = contract.encode(topic, step, values, run_id)
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=size, stride=stride)
                      for label, size, stride in dims]
    msg.layout.data_offset = 0
    msg.data = data
    return msg


def from_msg(topic: Topic, msg: Float64MultiArray, run_id: str) -> Sample:
    """The message's sample if it keeps the contract and a node of run `run_id` sent it.

    Raises:
        ContractError: naming topic, field and value; ForeignMessageError (a ContractError)
            for a message of another run.
    """
    dims = [(d.label, d.size, d.stride) for d in msg.layout.dim]
    sample = contract.decode(topic, dims, msg.data, msg.layout.data_offset)
    return contract.require_run(topic, sample, run_id)


def to_cdr(topic: Topic, step: int, values: Sequence[float] | NDArray[np.float64],
           run_id: str) -> bytes:
    """The serialized message of `topic` for step k, naming run `run_id`: `to_msg`'s bytes."""
    return cdr.encode(*contract.encode_table(topic, step, values, run_id))


def from_cdr(topic: Topic, data: bytes, run_id: str) -> Sample:
    """`from_msg` of a serialized message (a raw subscription's bytes).

    Raises:
        ContractError: as from_msg, and for bytes that are no Float64MultiArray.
    """
    return contract.require_run(topic, _READERS[topic].read(data), run_id)


_READERS = {topic: cdr.TopicReader(topic) for topic in contract.TOPICS}
"""One per topic, shared by the nodes of a process: what a reader remembers is only which
layout bytes it found valid, the same for every node."""


def to_diagnostic_array(step: int, diagnostics: Sequence[Diagnostic], run_id: str, *,
                        step_s: float = 900.0) -> DiagnosticArray:
    """The statuses of one step, stamped with its simulated time (as /clock says it); a
    node of a run adds the key `run_id` to each status, so a bag's health is its run's."""
    msg = DiagnosticArray()
    msg.header.stamp = Time(sec=int(step * step_s), nanosec=0)
    run = [KeyValue(key=contract.RUN_ID_KEY, value=run_id)] if run_id else []
    msg.status = [DiagnosticStatus(level=bytes([int(d.level)]), name=d.name, message=d.message,
                                   hardware_id=HARDWARE_ID,
                                   values=[KeyValue(key=k, value=v) for k, v in d.values] + run)
                  for d in diagnostics]
    return msg


def to_diagnostic_cdr(step: int, diagnostics: Sequence[Diagnostic], run_id: str, *,
                      step_s: float = 900.0) -> bytes:
    """`to_diagnostic_array`'s message, serialized (what the nodes publish)."""
    run = [(contract.RUN_ID_KEY, run_id)] if run_id else []
    return cdr.encode_diagnostic_array(int(step * step_s), [
        (int(d.level), d.name, d.message, HARDWARE_ID, [*d.values, *run]) for d in diagnostics])


class Rejections:
    """Counts dropped messages per topic and logs them: every one of the first few, the first
    of each kind (the error with its numbers left out, so 'step 3: u_vent=nan' and 'step 9:
    u_vent=nan' are one kind), then at powers of ten, so a flood cannot drown the log but each
    kind of fault is named, whatever order the messages come in."""

    FIRST = 5
    KINDS = 100
    """At most this many kinds are told apart (labels are free text a sender chooses)."""

    def __init__(self, logger: Any):
        self.logger = logger
        self.counts: dict[str, int] = {}
        self._kinds: set[tuple[str, str]] = set()

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def report(self, topic: str, error: Exception) -> None:
        n = self.counts[topic] = self.counts.get(topic, 0) + 1
        kind = (topic, fault_kind(str(error)))
        new_kind = kind not in self._kinds and len(self._kinds) < self.KINDS
        if new_kind:
            self._kinds.add(kind)
        if n <= self.FIRST or new_kind:
            self.logger.error(f'dropped: {error}')
        elif n & (n - 1) == 0 or str(n).rstrip('0') == '1':
            self.logger.error(f'dropped {n} messages on {topic} so far; latest: {error}')


_NUMBER = re.compile(r'[-+]?\d+(\.\d*)?([eE][-+]?\d+)?')


def fault_kind(text: str) -> str:
    """An error's kind: its text with every number replaced by '#'."""
    return _NUMBER.sub('#', text)
