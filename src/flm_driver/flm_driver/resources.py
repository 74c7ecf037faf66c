"""Where a package's installed files (config/, launch/) are, in a colcon install or a venv."""

from __future__ import annotations

import importlib.util
from pathlib import Path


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
