"""Named YAML files shipped in config/<kind>/ (scenarios, dataset plans): found by name in the
source tree or the install tree, or given as a path; read as a mapping of known keys."""

from __future__ import annotations

from pathlib import Path
import sys
from typing import Any, Iterable

import yaml

from greenhouse_ros.errors import ConfigError

_ROOTS = (Path(__file__).resolve().parents[1] / 'config',                   # source tree
          Path(sys.prefix) / 'share' / 'greenhouse_ros' / 'config')         # installed


def config_dirs(kind: str) -> tuple[Path, ...]:
    return tuple(root / kind for root in _ROOTS)


def named_file(name: str, kind: str, field: str, shipped: Iterable[str]) -> Path:
    """The file of a name in config/<kind>/, or the path itself if it is a file; the error
    names `field` and the shipped names."""
    if Path(name).is_file():
        return Path(name)
    for folder in config_dirs(kind):
        if (folder / f'{name}.yaml').is_file():
            return folder / f'{name}.yaml'
    raise ConfigError(f'{field}={name!r}: neither a file nor one of {", ".join(shipped)}')


def read_mapping(path: Path, known: set[str], required: Iterable[str]) -> dict[str, Any]:
    """The file's mapping; an unknown or a missing key is refused, naming it."""
    data = yaml.safe_load(path.read_text())
    if not isinstance(data, dict):
        raise ConfigError(f'{path}: expected a mapping with {", ".join(sorted(required))}')
    unknown = sorted(set(data) - known)
    if unknown:
        raise ConfigError(f'{path}: unknown key {unknown[0]!r}; expected {sorted(known)}')
    missing = sorted(set(required) - set(data))
    if missing:
        raise ConfigError(f'{path}: missing key {missing[0]!r}')
    return data
