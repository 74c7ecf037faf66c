"""`make test-repeat N=5 LOAD=1`: the whole suite N times in a row with LOAD extra CPU-bound
processes beside it (default one, as CI's busy 2-core machine has; LOAD=2 a lab PC with a
compile or `flm sweep` running), each run's failures reported, and a summary.
Exit status 0 only when every run passed. Not a test module itself (pytest does not collect it).
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BUSY = "while True:\n    pass\n"


def run_suite(index: int, runs: int, log_dir: Path,
              pytest_args: list[str]) -> tuple[bool, float, str, list[str]]:
    """One run as `make test` makes it (``pytest_args``: its -n 3 --dist loadgroup)."""
    log = log_dir / f"run{index}.log"
    start = time.monotonic()
    base = [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-q", "-rfE"]
    with log.open("w") as out:
        done = subprocess.run([*base, *pytest_args], cwd=ROOT, stdout=out,
                              stderr=subprocess.STDOUT, check=False)
        ok = done.returncode == 0
    seconds = time.monotonic() - start
    text = log.read_text()
    summaries = [line.strip("= ") for line in text.splitlines()
                 if re.search(r"\d+ (passed|failed|error)", line)]
    summary = "; ".join(summaries) or "no summary"
    failures = [line for line in text.splitlines() if line.startswith(("FAILED", "ERROR"))]
    print(f"run {index}/{runs}: {'passed' if ok else 'FAILED'} in {seconds:.0f} s: {summary}",
          flush=True)
    for line in failures:
        print(f"    {line}", flush=True)
    return ok, seconds, summary, failures


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5, help="how many runs of the suite (5)")
    parser.add_argument("--load", type=int, default=1,
                        help="CPU-bound processes kept running beside the suite (1)")
    parser.add_argument("--logs", type=Path, default=ROOT / "out" / "test-repeat",
                        help="where each run's full output goes (out/test-repeat)")
    parser.add_argument("pytest_args", nargs="*",
                        help="after --: pytest's own (make test's -n 3 --dist loadgroup)")
    args = parser.parse_args()
    if args.runs < 1:
        parser.error("--runs must be at least 1")
    if args.load < 0:
        parser.error("--load must be 0 or more")
    args.logs.mkdir(parents=True, exist_ok=True)
    busy = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(args.load)]
    print(f"make test-repeat: {args.runs} runs of the suite, {args.load} CPU-bound processes "
          f"beside it (pids {[b.pid for b in busy]}); logs in {args.logs}", flush=True)
    try:
        results = [run_suite(k + 1, args.runs, args.logs, args.pytest_args)
                   for k in range(args.runs)]
    finally:
        for process in busy:
            process.kill()
            process.wait()
    passed = sum(ok for ok, *_ in results)
    slowest = max(seconds for _, seconds, *_ in results)
    print(f"test-repeat: {passed} of {args.runs} runs passed (slowest {slowest:.0f} s)")
    return 0 if passed == args.runs else 1


if __name__ == "__main__":
    raise SystemExit(main())
