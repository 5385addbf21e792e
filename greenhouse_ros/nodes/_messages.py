"""Float64MultiArray <-> contract samples; the only place that builds or reads those messages."""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from greenhouse_ros.bag import contract
from greenhouse_ros.bag.contract import Sample, Topic


def to_msg(topic: Topic, step: int, values: Sequence[float] | NDArray[np.float64]
           ) -> Float64MultiArray:
    dims, data = contract.encode(topic, step, values)
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=size, stride=stride)
                      for label, size, stride in dims]
    msg.layout.data_offset = 0
    msg.data = data
    return msg


def from_msg(topic: Topic, msg: Float64MultiArray) -> Sample:
    """Raises ContractError naming topic, field and value."""
    dims = [(d.label, d.size, d.stride) for d in msg.layout.dim]
    return contract.decode(topic, dims, msg.data, msg.layout.data_offset)


class Rejections:
    """Counts dropped messages per topic and logs them: every one of the first few, then at
    powers of ten, so a flood cannot drown the log but each kind of fault is named."""

    FIRST = 5

    def __init__(self, logger: Any):
        self.logger = logger
        self.counts: dict[str, int] = {}

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def report(self, topic: str, error: Exception) -> None:
        n = self.counts[topic] = self.counts.get(topic, 0) + 1
        if n <= self.FIRST:
            self.logger.error(f'dropped: {error}')
        elif n & (n - 1) == 0 or str(n).rstrip('0') == '1':
            self.logger.error(f'dropped {n} messages on {topic} so far; latest: {error}')
