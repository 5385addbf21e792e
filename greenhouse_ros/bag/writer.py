"""MCAP writer for runs of the graph: ROS 2 profile, ros2msg schemas, CDR messages (SPEC §7).

Messages arrive as CDR bytes (from rclpy's serialiser or a raw subscription), so this module
needs only the mcap package. Log time is simulated time. Chunks are written as they fill, so a
file cut short keeps every complete chunk; `close()` writes rosbag2's metadata (bag.rosbag2:
the 'rosbag2' record in the file and metadata.yaml beside it), the summary and the footer.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

from mcap.writer import CompressionType, Writer

from greenhouse_ros import __version__
from greenhouse_ros.bag import rosbag2
from greenhouse_ros.bag.schema import message_definition, type_hash


@dataclass(frozen=True)
class OfferedQos:
    """The QoS a publisher offers, as rosbag2 records it in `offered_qos_profiles`."""

    depth: int
    reliability: str = 'reliable'
    durability: str = 'volatile'
    history: str = 'keep_last'

    def profile(self) -> dict[str, Any]:
        """The profile as rosbag2's metadata.yaml lists it (the mapping yaml() writes)."""
        unset = {'sec': 0, 'nsec': 0}
        return {'history': self.history, 'depth': self.depth, 'reliability': self.reliability,
                'durability': self.durability, 'deadline': unset, 'lifespan': unset,
                'liveliness': 'automatic', 'liveliness_lease_duration': unset,
                'avoid_ros_namespace_conventions': False}

    def yaml(self) -> str:
        """rosbag2's YAML of the profile (version 9: policies as strings; unset durations as 0),
        as the channel metadata `offered_qos_profiles` holds it."""
        return rosbag2.serialize([self.profile()])


class BagWriter:
    """Writes one MCAP file; register each topic once, then write CDR messages."""

    def __init__(self, path: str | Path, *, metadata: dict[str, str] | None = None,
                 chunk_size: int = 256 * 1024, describe_folder: bool = True):
        """describe_folder: write metadata.yaml beside the file on close, so its folder is a
        rosbag2 bag (refused if that folder's metadata.yaml describes another file)."""
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.describe_folder = describe_folder
        if describe_folder:
            rosbag2.check_folder_free(self.path)
        self._custom = {k: str(v) for k, v in (metadata or {}).items()}
        self._topics: dict[str, tuple[str, OfferedQos]] = {}
        self._counts: dict[str, int] = {}
        self._first_ns: int | None = None
        self._last_ns = 0
        self._stream: BinaryIO = self.path.open('wb')
        self._writer = Writer(self._stream, chunk_size=chunk_size,
                              compression=CompressionType.ZSTD)
        self._writer.start(profile='ros2', library=f'greenhouse_ros {__version__}')
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence = 0
        self.messages = 0
        self._closed = False
        if metadata:
            self._writer.add_metadata('greenhouse_ros', {k: str(v) for k, v in metadata.items()})

    def add_topic(self, topic: str, type_name: str, qos: OfferedQos) -> None:
        if topic in self._channels:
            return
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding='ros2msg',
                data=message_definition(type_name).encode())
        self._channels[topic] = self._writer.register_channel(
            topic=topic, message_encoding='cdr', schema_id=self._schemas[type_name],
            metadata={'offered_qos_profiles': qos.yaml(),
                      'topic_type_hash': type_hash(type_name)})
        self._topics[topic] = (type_name, qos)
        self._counts[topic] = 0

    def write(self, topic: str, cdr: bytes, log_time_ns: int, publish_time_ns: int | None = None
              ) -> None:
        """One message; log_time_ns is simulated time [ns]."""
        self._writer.add_message(channel_id=self._channels[topic], log_time=log_time_ns,
                                 data=cdr, publish_time=publish_time_ns or log_time_ns,
                                 sequence=self._sequence)
        self._sequence += 1
        self.messages += 1
        self._counts[topic] += 1
        if self._first_ns is None or log_time_ns < self._first_ns:
            self._first_ns = log_time_ns
        self._last_ns = max(self._last_ns, log_time_ns)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._writer.add_metadata(name, {k: str(v) for k, v in data.items()})

    def close(self) -> None:
        """Write the summary and footer; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        metadata = self.rosbag2_metadata()
        self._writer.add_metadata(rosbag2.MCAP_RECORD,
                                  {'serialized_metadata': rosbag2.serialize(metadata)})
        self._writer.finish()
        self._stream.close()
        if self.describe_folder:
            rosbag2.write_metadata_file(self.path, metadata)

    def rosbag2_metadata(self) -> dict[str, Any]:
        """What rosbag2 would record for this file so far (bag.rosbag2.bag_metadata)."""
        topics = [rosbag2.TopicInfo(name, type_name, [qos.profile()], type_hash(type_name),
                                    self._counts[name])
                  for name, (type_name, qos) in self._topics.items()]
        first = self._first_ns or 0
        return rosbag2.bag_metadata(self.path.name, topics, start_ns=first,
                                    end_ns=max(first, self._last_ns),
                                    custom_data=self._custom)
