"""Bag stage: the message contract (SPEC §7) and MCAP reading and writing, without rclpy."""

from greenhouse_ros.bag.contract import decode, encode, Sample, Topic, TOPICS
from greenhouse_ros.bag.reader import (Bag, BagConflictError, BagFormatError, BagRunError,
                                       ON_CONFLICT, read_bag, TrajectoryAssembler)
from greenhouse_ros.bag.writer import BagWriter, OfferedQos

__all__ = ['Bag', 'BagConflictError', 'BagFormatError', 'BagRunError', 'BagWriter', 'ON_CONFLICT',
           'OfferedQos', 'Sample', 'TOPICS', 'Topic', 'TrajectoryAssembler', 'decode', 'encode',
           'read_bag']
