"""ROS 2 message definitions as MCAP schemas (`ros2msg`: rosbag2's concatenated format).

The text is the type's own .msg file followed by each message type it uses, every section
headed by a line of 80 '=' and 'MSG: <package>/msg/<Type>'. It is read from the installed
.msg files (AMENT_PREFIX_PATH or this interpreter's prefix); without a ROS install the
definitions below, which are those files without their comments, are used. The type's hash
(REP 2011's RIHS01, which rosbag2 stores per topic) comes from the installed .json type
description beside the .msg file, or the table below.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import re
import sys

PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
              'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'}

_BUILTIN = {
    'std_msgs/msg/Float64MultiArray': 'MultiArrayLayout  layout\nfloat64[]         data\n',
    'std_msgs/msg/MultiArrayLayout': 'MultiArrayDimension[] dim\nuint32 data_offset\n',
    'std_msgs/msg/MultiArrayDimension': 'string label\nuint32 size\nuint32 stride\n',
    'rosgraph_msgs/msg/Clock': 'builtin_interfaces/Time clock\n',
    'builtin_interfaces/msg/Time': 'int32 sec\nuint32 nanosec\n',
    'diagnostic_msgs/msg/DiagnosticArray': 'std_msgs/Header header\nDiagnosticStatus[] status\n',
    'diagnostic_msgs/msg/DiagnosticStatus': (
        'byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\nbyte level\nstring name\n'
        'string message\nstring hardware_id\nKeyValue[] values\n'),
    'diagnostic_msgs/msg/KeyValue': 'string key\nstring value\n',
    'std_msgs/msg/Header': 'builtin_interfaces/Time stamp\nstring frame_id\n',
}


_BUILTIN_HASH = {
    'std_msgs/msg/Float64MultiArray':
        'RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f',
    'rosgraph_msgs/msg/Clock':
        'RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564',
    'diagnostic_msgs/msg/DiagnosticArray':
        'RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e',
}


def _share_dirs() -> list[Path]:
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    return [Path(p) / 'share' for p in [*prefixes, sys.prefix]]


def _installed(type_name: str, suffix: str) -> Path | None:
    package, _, name = type_name.split('/')
    for share in _share_dirs():
        path = share / package / 'msg' / f'{name}{suffix}'
        if path.is_file():
            return path
    return None


def _own_text(type_name: str) -> str:
    path = _installed(type_name, '.msg')
    return path.read_text() if path else _BUILTIN[type_name]


def type_hash(type_name: str) -> str:
    """The type's RIHS01 hash, e.g. 'RIHS01_1025dd...' for std_msgs/msg/Float64MultiArray."""
    path = _installed(type_name, '.json')
    if path:
        for entry in json.loads(path.read_text())['type_hashes']:
            if entry['type_name'] == type_name:
                return str(entry['hash_string'])
    return _BUILTIN_HASH[type_name]


def _dependencies(type_name: str, text: str) -> list[str]:
    package = type_name.split('/')[0]
    found = []
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        field_type = re.sub(r'\[.*\]$', '', line.split()[0])   # float64[] -> float64
        if field_type in PRIMITIVES:
            continue
        dep_package, _, dep_name = field_type.rpartition('/')
        found.append(f'{dep_package or package}/msg/{dep_name}')
    return found


def message_definition(type_name: str) -> str:
    """Full concatenated definition text of a message type, e.g. 'rosgraph_msgs/msg/Clock'."""
    text = _own_text(type_name)
    sections, seen, queue = [], {type_name}, _dependencies(type_name, text)
    while queue:
        dep = queue.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        dep_text = _own_text(dep)
        sections.append(f'{"=" * 80}\nMSG: {dep}\n{dep_text}')
        queue.extend(_dependencies(dep, dep_text))
    return '\n'.join([text.rstrip('\n'), *(s.rstrip('\n') for s in sections)]) + '\n'
