"""Where a package's installed files (config/, launch/) and executables are, in a colcon install
or a venv."""

from __future__ import annotations

import importlib.util
import shutil
import sys
from pathlib import Path
from typing import Any

__all__ = ["find_executable", "installed_executable", "node_config", "node_parameters",
           "package_share"]


def installed_executable(package: str, executable: str) -> str | None:
    """Where ``ros2 run package executable`` finds it (lib/<package>/ of its ament prefix), or
    None when the package is not installed so (a venv has no ament index)."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    except ImportError:
        return None
    try:
        path = Path(get_package_prefix(package)) / "lib" / package / executable
    except (PackageNotFoundError, OSError, ValueError):  # OSError: no ament index at all
        return None
    return str(path) if path.exists() else None


def find_executable(package: str, executable: str) -> str | None:
    """An flm executable as the command that runs it would find it: in a colcon install where
    ``ros2 run`` does (lib/<package>/, not on PATH), in a venv beside this interpreter (its
    console scripts), else on PATH. The install and the venv come first: a stale ``twin`` of
    another Python first on PATH (a pyenv shim without rclpy) was once started instead."""
    beside = Path(sys.executable).parent / executable
    return (installed_executable(package, executable)
            or (str(beside) if beside.exists() else None)
            or shutil.which(executable))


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
