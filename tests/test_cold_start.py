"""A first start on a machine whose numba cache is empty (a fresh clone before `make env`, a
colcon install built with FLM_SKIP_PRECOMPILE): the twin and `flm simulate` say on one line
that they compile, and the twin reports `warming up` on /diagnostics instead of being silent.
An empty NUMBA_CACHE_DIR stands for the empty cache (numba looks there first). How long a start
takes is a figure of benchmarks/bench_cold_start.py, not of a test."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

from flm_common import contract

sys.path.insert(0, str(Path(__file__).parent))
from ros_listener import Listener

DEADLINE_S = 60.0


def empty_cache_env(env: dict[str, str], tmp_path: Path) -> dict[str, str]:
    cache = tmp_path / "numba-cache"
    cache.mkdir()
    return {**env, "NUMBA_CACHE_DIR": str(cache)}


def test_with_the_cache_in_place_nothing_is_announced():
    from flm_sim.physics.kernel_cache import announce, kernels_cached

    said: list[str] = []
    # make env compiled them (and the suite has run the twin by now)
    assert kernels_cached() and not announce(said.append) and said == []


def test_a_touched_source_is_still_cached_and_an_edited_one_is_not(ros_env, tmp_path):
    """numba stamps its cache with a hash of the source's content (numba.core.caching), not
    its time: a checkout or an install that only touches chain_kernels.py loads the cache (and
    nothing is announced); an edit compiles. Held on a copy of flm_sim with its cache."""
    import flm_sim

    copy = tmp_path / "flm_sim"
    shutil.copytree(Path(flm_sim.__file__).parent, copy)
    kernels = copy / "physics" / "chain_kernels.py"
    probe = [sys.executable, "-c", "from flm_sim.physics.kernel_cache import kernels_cached; "
             "print(kernels_cached())"]
    env = {**ros_env, "PYTHONPATH": str(tmp_path)}

    def cached() -> str:
        done = subprocess.run(probe, env=env, capture_output=True, text=True, timeout=60,
                              cwd=tmp_path)
        assert done.returncode == 0, done.stderr
        return done.stdout.strip()

    kernels.touch()  # newer than every index file: the old check said "not cached"
    assert cached() == "True"
    # the other side: numba itself loads them (it writes no cache file when it loads)
    before = {f: f.stat().st_mtime_ns for f in copy.rglob("__pycache__/*.nb[ic]")}
    warm = subprocess.run([sys.executable, "-c", "from flm_sim.physics.chain import warm_up; "
                           "warm_up()"], env=env, capture_output=True, text=True, timeout=120,
                          cwd=tmp_path)
    assert warm.returncode == 0, warm.stderr
    assert {f: f.stat().st_mtime_ns for f in copy.rglob("__pycache__/*.nb[ic]")} == before
    kernels.write_text(kernels.read_text() + "\n# edited\n")
    assert cached() == "False"


def test_an_empty_cache_is_seen_and_announced_on_one_line(ros_env, tmp_path):
    done = subprocess.run(
        [sys.executable, "-c", "from flm_sim.physics.kernel_cache import announce, kernels_cached; "
         "print(kernels_cached()); announce(print)"],
        env=empty_cache_env(ros_env, tmp_path), capture_output=True, text=True, timeout=60)
    lines = done.stdout.splitlines()
    assert lines[0] == "False"
    assert len(lines) == 2 and lines[1].startswith("compiling the twin's physics kernels")


@pytest.mark.slow
def test_the_twin_says_warming_up_while_it_compiles(ros_env, tmp_path):
    listener = Listener([(contract.TOPIC_DIAGNOSTICS, DiagnosticArray)], name="cold_listener")
    proc = subprocess.Popen([shutil.which("twin")], env=empty_cache_env(ros_env, tmp_path),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        def warming(messages):
            return any(s.name.startswith("twin") and s.message.startswith("warming up")
                       and s.level == DiagnosticStatus.WARN
                       for d in messages["/diagnostics"] for s in d.status)

        seen = listener.wait_for(warming, DEADLINE_S)
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        listener.close()
    assert seen, err
    assert sum("compiling the twin's physics kernels" in line for line in err.splitlines()) == 1
