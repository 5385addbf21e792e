"""Float64MultiArray <-> contract samples; the only place that builds or reads those messages."""

from __future__ import annotations

from typing import Sequence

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
