"""rosbag2's bag metadata for our MCAP files, so ROS users' own tools open a run's bag.

rosbag2 (Jazzy: metadata version 9, rosbag2_storage/yaml.hpp) describes a bag twice: in the
MCAP file, as a metadata record named 'rosbag2' whose key 'serialized_metadata' holds the
BagMetadata YAML (what `ros2 bag info FILE.mcap` reads, with the channels' `offered_qos_profiles`
and `topic_type_hash`), and in the bag folder, as `metadata.yaml` under the key
`rosbag2_bagfile_information` (what `ros2 bag info DIR`, `ros2 bag play DIR` and the rosbags
library read). Both are written when the file is closed; a file cut short has neither
(`ros2 bag reindex` rebuilds them, our reader does not need them).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from greenhouse_ros.errors import GreenhouseError

VERSION = 9
"""BagMetadata version of ROS 2 Jazzy."""
METADATA_FILE = 'metadata.yaml'
MCAP_RECORD = 'rosbag2'
ROS_DISTRO = 'jazzy'


@dataclass(frozen=True)
class TopicInfo:
    """One channel as rosbag2 lists it: offered QoS as a list of profile mappings."""

    name: str
    type_name: str
    offered_qos_profiles: list[dict[str, Any]]
    type_hash: str
    message_count: int


def bag_metadata(file_name: str, topics: list[TopicInfo], *, start_ns: int, end_ns: int,
                 custom_data: dict[str, str] | None = None) -> dict[str, Any]:
    """BagMetadata of a one-file MCAP bag (log times start_ns..end_ns [ns])."""
    count = sum(t.message_count for t in topics)
    duration = {'nanoseconds': max(0, end_ns - start_ns)}
    starting_time = {'nanoseconds_since_epoch': start_ns}
    return {
        'version': VERSION,
        'storage_identifier': 'mcap',
        'duration': duration,
        'starting_time': starting_time,
        'message_count': count,
        'topics_with_message_count': [
            {'topic_metadata': {'name': t.name, 'type': t.type_name,
                                'serialization_format': 'cdr',
                                'offered_qos_profiles': t.offered_qos_profiles,
                                'type_description_hash': t.type_hash},
             'message_count': t.message_count} for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [file_name],
        'files': [{'path': file_name, 'starting_time': starting_time, 'duration': duration,
                   'message_count': count}],
        'custom_data': dict(custom_data or {}),
        'ros_distro': ROS_DISTRO,
    }


class _PlainDumper(yaml.SafeDumper):
    """Writes a mapping used twice twice, as rosbag2 does: no YAML anchors and aliases."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


def serialize(metadata: Any) -> str:
    """YAML as rosbag2 writes it: keys in the given order, no anchors."""
    return yaml.dump(metadata, Dumper=_PlainDumper, sort_keys=False)


def described_files(folder: Path) -> list[str]:
    """The files a folder's metadata.yaml lists; [] if it has none."""
    path = folder / METADATA_FILE
    if not path.is_file():
        return []
    try:
        info = yaml.safe_load(path.read_text())['rosbag2_bagfile_information']
        return [str(f) for f in info['relative_file_paths']]
    except (yaml.YAMLError, KeyError, TypeError) as error:
        raise GreenhouseError(f'{path}: not a rosbag2 metadata file ({error})') from error


def check_folder_free(mcap_path: Path) -> None:
    """Refuse to record into a folder whose metadata.yaml describes another bag: one folder
    is one rosbag2 bag, and overwriting its metadata would hide that bag from ROS tools."""
    others = [f for f in described_files(mcap_path.parent) if f != mcap_path.name]
    if others:
        raise GreenhouseError(
            f'bag_path={str(mcap_path)!r}: {mcap_path.parent / METADATA_FILE} already '
            f'describes another bag ({", ".join(others)}); record into a folder of its own')


def write_metadata_file(mcap_path: Path, metadata: dict[str, Any]) -> Path:
    """metadata.yaml beside the MCAP file, written atomically."""
    path = mcap_path.parent / METADATA_FILE
    partial = path.with_name(f'.{METADATA_FILE}.partial')
    partial.write_text(serialize({'rosbag2_bagfile_information': metadata}))
    partial.replace(path)
    return path
