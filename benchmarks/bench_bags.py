"""Bags.

- `flm compare` of two one-hour runs (two lasers at 1 kHz, joint_states at 250 Hz, a move every
  10 s), against the time rosbags alone needs to iterate the same two bags raw, in the same run
  (target: at most 2x that, and under 2 GB of memory);
- the recorder at the rig's full rate (the live twin: lasers 2 x 1 kHz, joint states, reference,
  tensions, curve) for FLM_BENCH_RECORDER_S (default 600 s): loss (target zero) and CPU
  (target under 35 % of one core).
"""

from __future__ import annotations

import math
import os
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from common import executable, save

from flm_common import contract
from flm_common.bag.mcap_writer import McapBagWriter
from flm_common.bag.topics import mcap_topic
from flm_common.message_templates import encode_joint_states, encode_ranges

HOUR_S = float(os.environ.get("FLM_BENCH_BAG_S", "3600"))
RECORDER_S = float(os.environ.get("FLM_BENCH_RECORDER_S", "600"))
MEMORY_LIMIT_GB = 2.0
CPU_LIMIT = 0.35
PERIOD_S = 10.0  # a move every 10 s


def write_long_run(path: Path, seconds: float, seed: int) -> None:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import TimeReference

    rng = np.random.default_rng(seed)
    specs = [contract.TOPIC_LASER_TIP, contract.TOPIC_LASER_MID, contract.TOPIC_JOINT_STATES,
             contract.TOPIC_TRIGGER]
    base = 10**18  # an epoch time, ns
    with McapBagWriter(path, [mcap_topic(s) for s in specs]) as bag:
        for block in range(math.ceil(seconds / PERIOD_S)):
            t0 = block * PERIOD_S
            t = t0 + np.arange(round(PERIOD_S * 1000)) * 1e-3
            s = t - t0 - 1.0
            y = np.where((s > 0) & (s < 1), 0.004 * np.sin(np.pi * np.clip(s, 0, 1)),
                         np.where(s >= 1, 0.002 * np.exp(-0.6 * (s - 1)) * np.sin(
                             31.4 * (s - 1)), 0.0))
            stamps = base + np.round(t * 1e9).astype(np.int64)
            tips = encode_ranges(stamps, "laser_tip", 0.1 + y + rng.normal(0, 1e-5, len(t)))
            mids = encode_ranges(stamps, "laser_mid", 0.1 + 0.5 * y)
            jt = t[::4]
            jstamps = stamps[::4]
            angle = np.clip(jt - t0 - 1.0, 0, 1)[:, None] * 0.785
            joints = encode_joint_states(jstamps, ["hub_joint"], {
                "position": angle, "velocity": np.zeros_like(angle),
                "effort": np.zeros_like(angle)})
            items = [(int(ts), 0, d) for ts, d in zip(stamps.tolist(), tips, strict=True)]
            items += [(int(ts), 1, d) for ts, d in zip(stamps.tolist(), mids, strict=True)]
            items += [(int(ts), 2, d) for ts, d in zip(jstamps.tolist(), joints, strict=True)]
            for edge_t, rising in ((t0 + 1.0, True), (t0 + 2.0, False)):
                msg = TimeReference()
                ns = base + round(edge_t * 1e9)
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 10**9)
                msg.time_ref = msg.header.stamp
                msg.source = "rising" if rising else "falling"
                items.append((ns, 3, serialize_message(msg)))
            items.sort(key=lambda i: i[0])
            bag.write_many(items)


def rosbags_raw(paths: list[Path]) -> float:
    from rosbags.rosbag2 import Reader

    start = time.perf_counter()
    n = 0
    for path in paths:
        with Reader(path) as reader:
            for _ in reader.messages():
                n += 1
    return time.perf_counter() - start


def compare_bags(paths: list[Path], out: Path) -> tuple[float, float]:
    start = time.perf_counter()
    done = subprocess.run([executable("flm"),
                           "compare", *map(str, paths), "--out", str(out)],
                          capture_output=True, text=True)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(done.stderr)
    peak_gb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024**2
    return wall, peak_gb


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def recorder_run(tmp: Path) -> dict[str, float]:
    from flm_common.bag.reader import open_bag
    from flm_sim.twin.parameters import PARAMETERS

    env = dict(os.environ, ROS_DOMAIN_ID=str(150 + os.getpid() % 50),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    bin_dir = Path(sys.executable).parent
    bag = tmp / "recorded"
    recorder = subprocess.Popen([str(bin_dir / "recorder"), "--ros-args", "-p", f"bag:={bag}",
                                 "-p", "nodes:=['']"], env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
    time.sleep(3.0)
    twin = subprocess.Popen([str(bin_dir / "twin"), "--ros-args", "-p", "startup_delay_s:=3.0",
                             "-p", f"stop_after_s:={RECORDER_S}"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(6.0)
    cpu0, t0 = cpu_seconds(recorder.pid), time.monotonic()
    twin.wait(timeout=RECORDER_S + 120)
    cpu = (cpu_seconds(recorder.pid) - cpu0) / (time.monotonic() - t0)
    time.sleep(1.0)
    recorder.send_signal(signal.SIGINT)
    recorder.wait(timeout=60)
    contents = open_bag(bag)
    stamps = {}
    for topic in ("laser/tip", "laser/mid"):
        from flm_common.bag.reader import columns

        stamps[topic] = columns(contents, topic)["stamp"]
    # the twin stamps each laser sample when it was measured, its output lag before the
    # sample; none before its t = 0, the last at stop_after_s - lag: every one of these must be
    # in the bag, on the 1 kHz grid
    lag = next(p.default for p in PARAMETERS if p.name == "laser.lag_s")
    expected = round((RECORDER_S - lag) * 1000) + 1
    lost = {t: expected - len(s) for t, s in stamps.items()}
    gaps = {t: int(np.count_nonzero(np.diff(s) != 1_000_000)) for t, s in stamps.items()}
    return {"cpu_fraction": cpu, "lost_tip": lost["laser/tip"], "lost_mid": lost["laser/mid"],
            "gaps_tip": gaps["laser/tip"], "gaps_mid": gaps["laser/mid"],
            "messages": sum(contents.counts.values())}


def main() -> int:
    tmp = Path(tempfile.mkdtemp(prefix="flm_bench_bags_"))
    try:
        start = time.perf_counter()
        paths = [tmp / "run_a", tmp / "run_b"]
        for i, path in enumerate(paths):
            write_long_run(path, HOUR_S, i)
        written = time.perf_counter() - start
        size_gb = sum(p.stat().st_size for p in tmp.rglob("*.mcap")) / 1e9
        raw = rosbags_raw(paths)
        wall, peak_gb = compare_bags(paths, tmp / "compare")
        ratio = wall / raw
        print(f"two {HOUR_S / 3600:g}-hour runs ({size_gb:.2f} GB of MCAP, written in "
              f"{written:.0f} s): rosbags iterating them raw {raw:.1f} s; flm compare "
              f"{wall:.1f} s = {ratio:.2f}x (limit 2x): {'met' if ratio <= 2 else 'NOT met'}; "
              f"peak memory {peak_gb:.2f} GB (limit {MEMORY_LIMIT_GB:g} GB): "
              f"{'met' if peak_gb < MEMORY_LIMIT_GB else 'NOT met'}")
        for path in paths:
            shutil.rmtree(path)
        rec = recorder_run(tmp)
        lost = max(abs(rec["lost_tip"]), abs(rec["lost_mid"]), rec["gaps_tip"], rec["gaps_mid"])
        print(f"recorder at the twin's full rate for {RECORDER_S:.0f} s ({rec['messages']} "
              f"messages): lasers lost {rec['lost_tip']} / {rec['lost_mid']}, stamp gaps "
              f"{rec['gaps_tip']} / {rec['gaps_mid']} (target 0): "
              f"{'met' if lost == 0 else 'NOT met'}; CPU {100 * rec['cpu_fraction']:.1f} % of "
              f"one core (limit {100 * CPU_LIMIT:.0f} %): "
              f"{'met' if rec['cpu_fraction'] < CPU_LIMIT else 'NOT met'}")
        save("bags", {"raw_s": raw, "compare_s": wall, "ratio": ratio, "peak_gb": peak_gb,
                      "size_gb": size_gb, **rec})
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
