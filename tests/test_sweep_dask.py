"""flm sweep on Dask, held against a single-process run of the same design: a LocalCluster of
two workers; a scheduler and two workers started as separate processes (``dask scheduler``,
``dask worker``, distributed's own command line) with one of them killed mid-sweep; and the
command killed mid-sweep, then run again. The tables must be the single-process table, bit for
bit (the workers run the same compiled code on the same inputs)."""

from __future__ import annotations

import json
import math
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from flm_sim.sweep.cases import SweepSettings, grid_design
from flm_sim.sweep.engine import run_sweep
from flm_sim.sweep.store import PARTS, RESULTS

sys.path.insert(0, str(Path(__file__).parent))
from process_output import WatchedProcess

#: a design big enough that work is still queued when a worker or the command is killed
GRID = [("cables.pretension", [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]),
        ("payload.mass", [0.06, 0.09, 0.12, 0.15, 0.18])]
OVERRIDES = {"link.segments": 12}


def settings() -> SweepSettings:
    return SweepSettings(overrides=OVERRIDES, settle_s=0.5)


def same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(
        a[k] == b[k] or (isinstance(a[k], float) and math.isnan(a[k]) and math.isnan(b[k]))
        for k in a)


def assert_same_table(rows: list[dict], reference: list[dict]) -> None:
    assert len(rows) == len(reference)
    by_key = {r["key"]: r for r in rows}
    for ref in reference:
        assert same(by_key[ref["key"]], ref), (by_key[ref["key"]], ref)


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> list[dict]:
    out = tmp_path_factory.mktemp("serial")
    return run_sweep(settings(), grid_design(GRID), out, serial=True, progress=False).rows


def test_a_local_cluster_of_two_gives_the_single_process_table(tmp_path, reference):
    outcome = run_sweep(settings(), grid_design(GRID), tmp_path, workers=2, progress=False)
    assert outcome.workers == 2 and outcome.engine == "a LocalCluster"
    assert_same_table(pq.read_table(tmp_path / RESULTS).to_pylist(), reference)


def wait_for_file(path: Path, proc: subprocess.Popen, timeout: float = 60.0) -> dict:
    """Until the scheduler's file is written whole (it appears before its JSON is complete);
    its contents."""
    deadline = time.monotonic() + timeout
    while True:
        assert proc.poll() is None, f"{proc.args} exited with {proc.returncode}"
        assert time.monotonic() < deadline, f"{path} not written in {timeout} s"
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError):
            time.sleep(0.05)


@pytest.fixture
def cluster(tmp_path):
    """``dask scheduler`` and two ``dask worker`` processes on localhost (no nanny: a killed
    worker stays dead), with their scheduler's address."""
    dask = shutil.which("dask")
    assert dask, "the dask command line (distributed) is not on PATH"
    info = tmp_path / "scheduler.json"
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(info)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        address = wait_for_file(info, procs[0])["address"]
        for name in ("w1", "w2"):
            procs.append(subprocess.Popen(
                [dask, "worker", address, "--nthreads", "1", "--no-nanny", "--no-dashboard",
                 "--name", name, "--host", "127.0.0.1"],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from distributed import Client

        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
        yield address, procs
    finally:
        # the workers hold nothing worth a graceful exit
        for proc in procs[1:]:
            proc.kill()
        procs[0].terminate()
        for proc in procs:
            try:
                proc.wait(20)
            except subprocess.TimeoutExpired:
                proc.kill()


def test_separate_scheduler_and_workers_lose_nothing_when_a_worker_dies(tmp_path, cluster,
                                                                        reference):
    address, procs = cluster
    worker = procs[2]
    killed_at = []

    def kill_a_worker(done: int, total: int) -> None:
        if not killed_at:
            worker.send_signal(signal.SIGKILL)
            worker.wait(10)
            killed_at.append((done, total))

    outcome = run_sweep(settings(), grid_design(GRID), tmp_path, scheduler=address,
                        batch_size=2, progress=False, on_batch=kill_a_worker)
    done, total = killed_at[0]
    assert done < total  # killed with work left, some of it on that worker
    assert outcome.workers == 2 and outcome.ran == total == 30
    assert_same_table(pq.read_table(tmp_path / RESULTS).to_pylist(), reference)


def test_the_command_killed_mid_sweep_resumes_where_it_stopped(tmp_path, reference):
    flm = shutil.which("flm")
    args = [flm, "sweep", "--set", "link.segments=12", "--settle", "0.5",
            "--grid", "cables.pretension=0:5:6", "--grid", "payload.mass=0.06:0.18:5",
            "--serial", "--batch-size", "1", "--out", str(tmp_path), "--no-report", "--json"]
    first = WatchedProcess(args)
    deadline = time.monotonic() + 60
    while len(list((tmp_path / PARTS).glob("*.parquet"))) < 3:
        assert first.poll() is None, first.err.text()
        assert time.monotonic() < deadline, "no batch stored in 60 s"
        time.sleep(0.02)
    first.proc.send_signal(signal.SIGKILL)
    first.proc.wait(10)
    stored = len(list((tmp_path / PARTS).glob("*.parquet")))
    assert 3 <= stored < 30 and not (tmp_path / RESULTS).exists()
    again = subprocess.run(args, capture_output=True, text=True, timeout=120)
    assert again.returncode == 0, again.stderr
    summary = json.loads(again.stdout)
    assert summary["reused"] >= stored and summary["reused"] + summary["ran"] == 30
    assert_same_table(pq.read_table(tmp_path / RESULTS).to_pylist(), reference)


def test_an_unreachable_scheduler_is_one_line(tmp_path):
    done = subprocess.run([shutil.which("flm"), "sweep", "--grid", "cables.pretension=0,1",
                           "--scheduler", "tcp://127.0.0.1:9", "--connect-timeout", "2",
                           "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert done.stderr.startswith("flm sweep: error: the sweep could not reach its scheduler"), \
        done.stderr
    assert "Traceback" not in done.stderr


if __name__ == "__main__":
    sys.exit(pytest.main([__file__]))
