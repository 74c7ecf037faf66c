"""Where a package's installed files (config/, launch/) are, in a colcon install or a venv."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

__all__ = ["node_config", "node_parameters", "package_share"]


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


def node_parameters(path: Path, node_fqn: str) -> dict[str, Any]:
    """What the ROS 2 parameter file ``path`` gives the node ``node_fqn`` (``/flm/twin``), by
    rcl's matching rules (flm_common.parameter_files); a ValueError when no key of the file
    applies to it (the node itself would refuse to start with it)."""
    from flm_common.parameter_files import file_parameters, unmatched_file_error

    result = file_parameters(path, node_fqn)
    if not result.matched:
        raise ValueError(unmatched_file_error(result, node_fqn))
    return result.values
