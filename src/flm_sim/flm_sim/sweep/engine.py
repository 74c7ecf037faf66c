"""Running a sweep's design on Dask: a LocalCluster sized to the machine that the command starts
and stops, or an existing cluster by its scheduler's address; or a plain loop in this process.

Work goes out in batches of one shape (flm_sim.sweep.cases.shape_of), about eight per worker so that
the last ones even out the load and the scheduler's cost per task (a millisecond) is small
against a batch's (seconds). A worker process loads the compiled kernels once (a configuration
evaluated before the clock starts) and keeps them for every batch. Each finished batch is on
disk (flm_sim.sweep.store) before the next result is looked at; a worker lost mid-sweep has its
batches run again by the scheduler on another
one, and a killed command resumes from its table.
"""

from __future__ import annotations

import logging
import math
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from flm_sim.sweep.cases import SweepSettings, case_key, evaluate, run_batch, shape_of
from flm_sim.sweep.store import SweepStore

__all__ = ["BATCHES_PER_WORKER", "MAX_BATCH", "Batch", "SweepOutcome", "make_batches", "run_sweep"]

#: batches per worker (more: better balance at the end; fewer: less scheduling). Three, not
#: eight: each batch costs the client a few milliseconds (its result's trip through the
#: scheduler, its part file written and synced) on a core the workers keep busy; a sweep of 100
#: on 2 workers ran at 81-89 % parallel efficiency in 16 batches, 88-90 % in 6
BATCHES_PER_WORKER = 3
MAX_BATCH = 50

Batch = list[tuple[str, Mapping[str, float]]]


@dataclass
class SweepOutcome:
    """What a sweep did: its rows, how many ran, were reused or failed."""

    rows: list[dict[str, Any]]
    ran: int  # configurations run by this call
    reused: int  # found in the table already
    failed: int  # rows with an error
    workers: int  # 0: in this process
    engine: str
    wall_s: float  # from the first batch sent to the last stored
    warnings: list[str] = field(default_factory=list)

    @property
    def rate(self) -> float:
        """Configurations per second of this call's runs."""
        return self.ran / self.wall_s if self.wall_s > 0 else math.inf


def make_batches(settings: SweepSettings, todo: Sequence[tuple[str, Mapping[str, float]]],
                 workers: int, size: int | None = None) -> list[Batch]:
    """``todo`` cut into batches of one shape, in design order within each: of ``size`` each,
    or (by default) about BATCHES_PER_WORKER per worker of at most MAX_BATCH, their sizes
    within one of each other (100 configurations on 2 workers: 6 of 16 or 17, so that both
    workers finish together)."""
    by_shape: dict[tuple[int, int], Batch] = {}
    for key, values in todo:
        by_shape.setdefault(shape_of(settings, values), []).append((key, values))
    batches: list[Batch] = []
    for cases in by_shape.values():
        if size is not None:
            batches += [cases[i:i + size] for i in range(0, len(cases), size)]
            continue
        share = BATCHES_PER_WORKER * workers * len(cases) / len(todo)
        count = min(len(cases), max(math.ceil(len(cases) / MAX_BATCH), round(share), 1))
        edges = [len(cases) * k // count for k in range(count + 1)]
        batches += [cases[edges[k]:edges[k + 1]] for k in range(count)]
    return batches


def _warm_up(settings: SweepSettings, values: Mapping[str, float]) -> None:
    """One configuration evaluated and thrown away, on each worker before the clock starts: a
    process's first one costs some 0.2 s more (numba loading each kernel's cached code, the
    analyses' imports), which a short sweep would count as its rate. The table's writer is
    warmed the same way where the rows are stored."""
    evaluate(settings, values)


def _warm_store() -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.Table.from_pylist([{"warm": 0.0}]), pa.BufferOutputStream())


def run_sweep(settings: SweepSettings, design: Sequence[Mapping[str, float]], out: Path,
              scheduler: str | None = None, workers: int | None = None, serial: bool = False,
              batch_size: int | None = None, progress: bool = True,
              on_batch: Callable[[int, int], None] | None = None,
              connect_timeout: float = 30.0) -> SweepOutcome:
    """Run every configuration of ``design`` not already in ``out``'s table and write the
    table. ``scheduler``: a Dask scheduler's address (``tcp://HOST:8786``); otherwise a
    LocalCluster of ``workers`` processes (default: one per core), or with ``serial`` a plain
    loop here. ``on_batch(done, total)`` after each stored batch."""
    store = SweepStore(out, settings.fingerprint())
    done = store.done_keys()
    keyed = {case_key(values): values for values in design}
    todo = [(key, values) for key, values in keyed.items() if key not in done]
    reused = len(keyed) - len(todo)
    bar = _progress_bar(len(todo), progress)
    finished = 0

    def stored(rows: list[dict[str, Any]]) -> None:
        nonlocal finished
        store.add(rows)
        finished += len(rows)
        bar.update(len(rows))
        if on_batch is not None:
            on_batch(finished, len(todo))

    try:
        if todo:
            _warm_store()
        if serial or not todo:
            if todo:
                _warm_up(settings, todo[0][1])
            t0 = time.perf_counter()
            for batch in make_batches(settings, todo, 1, batch_size):
                stored(run_batch(settings, batch))
            count, engine = 0, "this process"
            wall = time.perf_counter() - t0
        else:
            count, engine, wall = _on_dask(settings, todo, scheduler, workers, batch_size,
                                           stored, connect_timeout)
    finally:
        bar.close()
    rows = store.finish(keyed)
    return SweepOutcome(rows=rows, ran=len(todo), reused=reused,
                        failed=sum(1 for r in rows if r.get("error")), workers=count,
                        engine=engine, wall_s=wall, warnings=store.warnings)


def _on_dask(settings: SweepSettings, todo: Sequence[tuple[str, Mapping[str, float]]],
             scheduler: str | None, workers: int | None, batch_size: int | None,
             stored: Callable[[list[dict[str, Any]]], None],
             connect_timeout: float) -> tuple[int, str, float]:
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                               processes=True, host="127.0.0.1", dashboard_address=None,
                               silence_logs=logging.ERROR)
        client = Client(cluster)
        engine = "a LocalCluster"
    else:
        client = Client(scheduler, timeout=connect_timeout)
        engine = f"the cluster at {scheduler}"
    try:
        count = len(client.scheduler_info(n_workers=-1)["workers"]) \
            if scheduler else (workers or os.cpu_count() or 1)
        if scheduler and count == 0:
            client.wait_for_workers(1, timeout=60)
            count = len(client.scheduler_info(n_workers=-1)["workers"])
        client.run(_warm_up, settings, todo[0][1])
        batches = make_batches(settings, todo, count, batch_size)
        t0 = time.perf_counter()
        futures = [client.submit(run_batch, settings, batch, pure=False) for batch in batches]
        for future in as_completed(futures):
            stored(future.result())
            future.release()
        return count, engine, time.perf_counter() - t0
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _progress_bar(total: int, enabled: bool) -> Any:
    from tqdm import tqdm

    # on a terminal only (disable=None), so logs and tests stay clean
    return tqdm(total=total, unit="config", desc="flm sweep", file=sys.stderr,
                disable=None if enabled else True, dynamic_ncols=True)
