"""Where a package's installed files (config/, launch/) are, in a colcon install or a venv."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any


def package_share(package: str) -> Path:
    """The package's share directory: from the ament index on a colcon install, else the
    package's source folder (editable venv installs, where no share/ is laid out)."""
    try:
        from ament_index_python.packages import (
            PackageNotFoundError,
            get_package_share_directory,
        )

        try:
            return Path(get_package_share_directory(package))
        except (PackageNotFoundError, KeyError, ValueError, OSError):
            pass
    except ImportError:
        pass
    spec = importlib.util.find_spec(package)
    if spec is None or spec.origin is None:
        raise FileNotFoundError(f"package {package!r} is not installed")
    source = Path(spec.origin).resolve().parents[1]
    if not (source / "package.xml").exists():
        raise FileNotFoundError(f"no share directory for {package!r} (looked in {source})")
    return source


def node_config(package: str, node: str, config_dir: Path | None = None) -> Path:
    """A node's parameter file: ``<config_dir>/<node>.yaml`` when it exists, else the
    package's own ``config/<node>.yaml`` (one rule for every tool that reads them)."""
    if config_dir is not None and (config_dir / f"{node}.yaml").exists():
        return config_dir / f"{node}.yaml"
    return package_share(package) / "config" / f"{node}.yaml"


def node_parameters(path: Path, node: str) -> dict[str, Any]:
    """The ``ros__parameters`` of ``node`` in a ROS 2 parameter file (``/**`` entries too)."""
    import yaml

    try:
        data = yaml.load(path.read_text(), Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"cannot read the parameter file {path}: {exc}") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{path} is not a ROS 2 parameter file (a mapping of node names)")
    values: dict[str, Any] = {}
    for key in ("/**", node, f"/{node}"):
        entry = data.get(key)
        if isinstance(entry, dict) and isinstance(entry.get("ros__parameters"), dict):
            values.update(entry["ros__parameters"])
    return values
