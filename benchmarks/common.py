"""Helpers shared by the benchmarks: timing, the peer's environment, result files."""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
PEER_DIR = Path(os.environ.get("FLM_PEERS", ROOT.parent / "shared" / "peers"))
PEER_VENV = ROOT / "benchmarks" / ".peer-venv"


def median_wall(fn: Callable[[], Any], repeats: int = 5) -> tuple[float, Any]:
    """Median wall time [s] of ``repeats`` calls, after one untimed warm-up call."""
    result = fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def executable(name: str) -> str:
    """The suite's own ``name`` (twin, flm, daq), beside the interpreter running the benchmark:
    a ``shutil.which`` found a stale ``twin`` of another Python first on PATH (a pyenv shim
    without rclpy), and the live twin's figures were of a process that never started."""
    return str(Path(sys.executable).parent / name)


def peer_python() -> Path:
    """The peer's interpreter, creating its venv (pinned mujoco) on first use."""
    python = PEER_VENV / "bin" / "python"
    if not python.exists():
        subprocess.run([sys.executable, "-m", "venv", str(PEER_VENV)], check=True)
        subprocess.run([str(python), "-m", "pip", "install", "--quiet", "-r",
                        str(ROOT / "benchmarks" / "peer-requirements.txt")], check=True)
    return python


def save(name: str, data: Any) -> Path:
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}.json"
    path.write_text(json.dumps(data, indent=1, default=float))
    return path
