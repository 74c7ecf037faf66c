"""ROS 2 parameter files (``--params-file``) read by rcl's rules, so that flm's own tools apply
the same values a node gets, and a node can tell when a file it was given applies to nothing.

rcl's rules (checked against rclpy itself in test_parameter_files.py): the file's top-level keys
are node names; a key without a leading ``/`` is taken from the root (``twin`` is ``/twin``); a
key applies to a node when it matches the node's fully qualified name, where ``/*`` stands for
one name token and ``/**`` for any number of them (``/**`` applies to every node, ``/**/twin``
to a node called twin in any namespace). Entries apply in file order, later ones overriding.
No rclpy."""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["PARAMETERS_KEY", "FileParameters", "file_parameters", "flatten", "key_applies",
           "key_pattern", "params_files", "read_parameter_file", "unknown_parameters",
           "unmatched_file_error"]

PARAMETERS_KEY = "ros__parameters"


def key_pattern(key: str) -> re.Pattern[str]:
    """The regular expression rcl builds from a parameter file's node-name key."""
    name = key if key.startswith("/") else "/" + key
    parts = re.split(r"(/\*\*|/\*)", name)
    regex = "".join(r"(/\w+)*" if p == "/**" else r"/\w+" if p == "/*" else re.escape(p)
                    for p in parts)
    return re.compile(regex)


def key_applies(key: str, node_fqn: str) -> bool:
    """Whether a parameter file's top-level key applies to the node ``node_fqn`` (rcl's rules: the
    node's name, a wildcard, ``/**``)."""
    return key_pattern(key).fullmatch(node_fqn) is not None


@dataclass
class FileParameters:
    """What one parameter file gives one node."""

    path: Path
    keys: list[str]  # every node-name key of the file
    matched: list[str] = field(default_factory=list)  # the keys that apply to the node
    values: dict[str, Any] = field(default_factory=dict)


def read_parameter_file(path: Path) -> dict[str, Any]:
    """The file's node entries; raises ValueError naming the file when it is not a ROS 2
    parameter file."""
    import yaml

    try:
        data = yaml.load(Path(path).read_text(),
                         Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"cannot read the parameter file {path}: {exc}") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{path} is not a ROS 2 parameter file (a mapping of node names)")
    return data


def flatten(values: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested mappings as rcl reads them: ``limits: {max_deg: 5}`` is ``limits.max_deg``."""
    out: dict[str, Any] = {}
    for key, value in values.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, name + "."))
        else:
            out[name] = value
    return out


def file_parameters(path: Path, node_fqn: str) -> FileParameters:
    """The values ``path`` gives the node ``node_fqn`` (e.g. ``/flm/twin``) under rcl's rules."""
    data = read_parameter_file(path)
    result = FileParameters(Path(path), [str(k) for k in data])
    for key, entry in data.items():
        if not key_applies(str(key), node_fqn):
            continue
        result.matched.append(str(key))
        if isinstance(entry, dict) and isinstance(entry.get(PARAMETERS_KEY), dict):
            result.values.update(flatten(entry[PARAMETERS_KEY]))
    return result


def params_files(argv: Sequence[str]) -> list[Path]:
    """The ``--params-file`` arguments inside the ``--ros-args`` sections of a command line."""
    files: list[Path] = []
    in_ros_args = False
    args = list(argv)
    for i, arg in enumerate(args):
        if arg == "--ros-args":
            in_ros_args = True
        elif arg == "--":
            in_ros_args = False
        elif in_ros_args and arg == "--params-file" and i + 1 < len(args):
            files.append(Path(args[i + 1]))
    return files


def unmatched_file_error(result: FileParameters, node_fqn: str) -> str:
    """The error for a parameter file none of whose keys applies to the node."""
    keys = ", ".join(repr(k) for k in result.keys) or "none"
    return (f"the parameter file {result.path} has no entry for {node_fqn} (its keys: {keys}): "
            f"nothing in it would apply. Key it '/**:' (any node) or '{node_fqn}:'")


def unknown_parameters(results: Sequence[FileParameters], declared: set[str]) -> list[str]:
    """Names a node's matching entries set that the node does not declare (typos)."""
    names = {name for r in results for name in r.values}
    return sorted(names - declared)
