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
# One BLAS thread a process: make test runs three workers and their subprocesses on two cores,
# where OpenBLAS's own threads, spinning while they wait for work, take the CPU from the others
# (the suite's CPU time grew by half when the numerical tests ran together)
for _key in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_key, "1")
# The emulated devices (the servo's and the DAQ's threads, in this process and in `flm
# emulate`'s) at SCHED_FIFO 60, as the brief's load tests run them: the hardware is not what the
# PC's load (the other workers, the real-time tests' own nodes at 50) starves; the product is
os.environ.setdefault("FLM_EMULATOR_PRIORITY", "60")


@pytest.fixture
def ros_env() -> dict[str, str]:
    """Environment for a subprocess that joins this test run's isolated ROS graph."""
    return dict(os.environ)


#: the xdist group of the tests marked `alone` (the emulated rig's processes in real time, the
#: real-time node test): one worker runs them one after another while the others run the rest
REALTIME_GROUP = "realtime"


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Under `--dist loadgroup` (make test): each test file is one work unit, as under
    `--dist loadfile` (its module fixtures made once), except the tests marked `alone`, which
    are one unit of their own, so that no two of them run at once. Their devices and the rig's
    nodes run at SCHED_FIFO as on a lab PC given rtprio, so the other workers' load does not
    starve them (make test-repeat LOAD=2 passes them beside two CPU-bound processes a core)."""
    # xdist tells its workers so (their "dist" is "no"); without xdist (colcon test) no such option
    if not config.getoption("loadgroup", False):
        return
    for item in items:
        if item.get_closest_marker("xdist_group") is not None:
            continue
        group = REALTIME_GROUP if item.get_closest_marker("alone") is not None \
            else item.nodeid.split("::", 1)[0]
        item.add_marker(pytest.mark.xdist_group(group))
