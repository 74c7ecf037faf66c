"""`make bench`: every benchmark, in one run, and docs/performance.md from their output."""

from __future__ import annotations

import datetime
import os
import platform
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
BENCHES = ("bench_modes.py", "bench_twin_physics.py", "bench_twin_live.py",
           "bench_hub_driver.py", "bench_daq.py", "bench_bags.py", "bench_cold_start.py",
           "bench_view.py",
           "bench_sweep.py", "bench_control.py")


def main() -> int:
    sections = []
    env = dict(os.environ, PYTHONPATH=str(HERE))
    for name in BENCHES:
        print(f"== {name}", flush=True)
        done = subprocess.run([sys.executable, str(HERE / name)], capture_output=True, text=True,
                              env=env)
        print(done.stdout, end="")
        if done.returncode != 0:
            print(done.stderr, file=sys.stderr)
            return done.returncode
        sections.append((name, done.stdout.strip()))
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    doc = HERE.parent / "docs" / "performance.md"
    text = [
        "# Performance",
        "",
        f"Latest figures, made by `make bench` (`python benchmarks/run_all.py`) on {stamp}, "
        f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}. "
        "Each figure stands next to the peer or limit it is compared with, measured in the same "
        "run. Raw results: `benchmarks/results/*.json` (not committed).",
        "",
    ]
    notes = (HERE / "performance_notes.md").read_text()
    for name, out in sections:
        text += [f"## {name}", "", "```", out, "```", ""]
    doc.write_text("\n".join(text) + "\n" + notes)
    print(f"wrote {doc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
