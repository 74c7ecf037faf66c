"""Test isolation for the whole workspace: every test run gets its own ROS domain and discovery
stays on this host, so parallel runs (two CI jobs, a developer's twin) never cross-talk."""

import os
import sys
from pathlib import Path

import pytest

# The venv's executables (flm, twin, colcon, ...) are found as on an activated venv.
os.environ["PATH"] = str(Path(sys.executable).parent) + os.pathsep + os.environ["PATH"]
# A domain id from the process id: 1..101 stays clear of the default 0 and of the ids that
# Fast DDS maps onto ports beyond 65535 (domain ids above 232). pytest-xdist's workers (make
# test: two) each get their own: consecutive numbers from the run's controller process, never
# one domain for both.
_WORKER = os.environ.get("PYTEST_XDIST_WORKER", "")
_RUN = os.getppid() if _WORKER else os.getpid()
_INDEX = int(_WORKER[2:]) if _WORKER.startswith("gw") and _WORKER[2:].isdigit() else 0
os.environ["ROS_DOMAIN_ID"] = str(1 + (2 * _RUN + _INDEX) % 101)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "1")
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture
def ros_env() -> dict[str, str]:
    """Environment for a subprocess that joins this test run's isolated ROS graph."""
    return dict(os.environ)
