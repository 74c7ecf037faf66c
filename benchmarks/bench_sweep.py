"""flm sweep's throughput: configurations per second for 2-s runs (the paper's 45 deg move in
1 s and 1 s after it) at N = 20 with one pair, over a Latin hypercube of pretension and payload:
a plain loop in one process, then Dask (a LocalCluster) with 1 and 2 workers, for 100, 1,000
and 10,000 configurations, in the same run. Targets: 150 configurations/s with 2
workers and 85 % parallel efficiency from 1 to 2 workers. The rate counts from the first batch
sent to the last one on disk; the cluster's start (and each worker's first kernel load) is
printed apart.

    python benchmarks/bench_sweep.py [COUNT ...]
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from pathlib import Path

from common import save

from flm_sim.sweep.cases import SweepSettings, parse_range, sample_design
from flm_sim.sweep.engine import run_sweep

TARGET_RATE = 150.0
TARGET_EFFICIENCY = 0.85
COUNTS = (100, 1000, 10000)


def main(counts: tuple[int, ...]) -> int:
    settings = SweepSettings(overrides={"link.segments": 20, "cables.pairs": 1})
    ranges = [parse_range("cables.pretension=0:10"), parse_range("payload.mass=0.05:0.2")]
    results = []
    print(f"{'configs':>8} {'engine':>14} {'rate /s':>9} {'run s':>8} {'start s':>8}")
    for count in counts:
        design = sample_design(count, ranges, seed=1)
        rates = {}
        for label, kwargs in (("plain loop", {"serial": True}),
                              ("dask 1 worker", {"workers": 1}),
                              ("dask 2 workers", {"workers": 2})):
            out = Path(tempfile.mkdtemp(prefix="flm-bench-sweep-"))
            try:
                t0 = time.perf_counter()
                outcome = run_sweep(settings, design, out, progress=False, **kwargs)
                total = time.perf_counter() - t0
            finally:
                shutil.rmtree(out, ignore_errors=True)
            assert outcome.ran == count and outcome.failed == 0, outcome
            rates[label] = outcome.rate
            start = total - outcome.wall_s
            print(f"{count:>8} {label:>14} {outcome.rate:>9.1f} {outcome.wall_s:>8.2f} "
                  f"{start:>8.2f}", flush=True)
            results.append({"configurations": count, "engine": label, "rate": outcome.rate,
                            "run_s": outcome.wall_s, "total_s": total})
        efficiency = rates["dask 2 workers"] / (2.0 * rates["dask 1 worker"])
        rate2 = rates["dask 2 workers"]
        print(f"{count:>8} 2 workers: {rate2:.1f}/s against the target {TARGET_RATE:.0f}/s "
              f"({'met' if rate2 >= TARGET_RATE else 'NOT met'}); parallel efficiency "
              f"{100 * efficiency:.0f} % against {100 * TARGET_EFFICIENCY:.0f} % "
              f"({'met' if efficiency >= TARGET_EFFICIENCY else 'NOT met'}); "
              f"2 workers / plain loop {rate2 / rates['plain loop']:.2f}x", flush=True)
    save("sweep", results)
    return 0


if __name__ == "__main__":
    sys.exit(main(tuple(int(a) for a in sys.argv[1:]) or COUNTS))
