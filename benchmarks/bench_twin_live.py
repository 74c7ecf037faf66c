"""The live twin and `flm simulate --bag`.

- The `twin` node publishing at 1 kHz for 20 s: its CPU use (target under 30 % of one core)
  and its publishing lag behind wall time, as the node reports it on /diagnostics (target:
  never more than 5 ms), next to this machine's floor: how late a bare sleeping loop wakes;
  once at the default scheduler and once with ``thread_priority`` 50 (its physics thread at
  SCHED_FIFO: docs/realtime.md).
- `flm simulate --bag`: real-time factor of the 3 s scenario at N = 20, bag writing included
  (target: at least 50x).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common import executable, median_wall, save

RUN_S = 20.0
FLOOR_S = 10.0
CPU_LIMIT = 0.30
LAG_LIMIT_MS = 5.0
RTF_TARGET = 50.0


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def live(thread_priority: int = 0) -> dict[str, float]:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray

    env = dict(os.environ, ROS_DOMAIN_ID=str(150 + os.getpid() % 50),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    os.environ.update(env)
    proc = subprocess.Popen([executable("twin"),
                             "--ros-args", "-p", "autostart_move_at_s:=2.0",
                             "-p", f"thread_priority:={thread_priority}"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    rclpy.init()
    node = rclpy.create_node("bench_listener")
    lags: list[float] = []

    def on_diag(msg: DiagnosticArray) -> None:
        for status in msg.status:
            for kv in status.values:
                if kv.key == "max_publish_lag_ms":
                    lags.append(float(kv.value))

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    try:
        time.sleep(4.0)  # start-up and kernel loading
        cpu0, t0 = cpu_seconds(proc.pid), time.monotonic()
        lags.clear()
        end = t0 + RUN_S
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.2)
        cpu = (cpu_seconds(proc.pid) - cpu0) / (time.monotonic() - t0)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=15)
        node.destroy_node()
        rclpy.try_shutdown()
    return {"cpu_fraction": cpu, "max_lag_ms": max(lags) if lags else float("nan"),
            "lag_reports": len(lags), "lags_ms": lags}


def sleep_floor(seconds: float) -> list[float]:
    """The machine's own floor: a bare Python loop sleeping to a 1 ms grid, its worst lateness
    in each second [ms]. No process can publish on time more reliably than this."""
    start = time.monotonic()
    worst: list[float] = []
    current = 0.0
    for k in range(1, round(seconds * 1000) + 1):
        due = start + k * 1e-3
        time.sleep(max(0.0, due - time.monotonic()))
        current = max(current, time.monotonic() - due)
        if k % 1000 == 0:
            worst.append(1e3 * current)
            current = 0.0
    return worst


def bag_rtf() -> float:
    from flm_sim.twin.bag import write_scenario

    tmp = Path(tempfile.mkdtemp())
    count = iter(range(100))

    def one() -> None:
        write_scenario(tmp / f"run{next(count)}", {}, 3.0, 0.5)

    wall, _ = median_wall(one, repeats=3)
    shutil.rmtree(tmp)
    return 3.0 / wall


def main() -> int:
    rtf = bag_rtf()
    floor = sleep_floor(FLOOR_S)
    results = {prio: live(prio) for prio in (0, 50)}
    result = results[0]
    print(f"live twin, 1 kHz lasers + 250 Hz joint states, {RUN_S:.0f} s: CPU "
          f"{100 * result['cpu_fraction']:.1f} % of one core (limit {100 * CPU_LIMIT:.0f} %): "
          f"{'met' if result['cpu_fraction'] < CPU_LIMIT else 'NOT met'}")
    for prio, res in results.items():
        lags = sorted(res["lags_ms"])
        print(f"live twin publishing lag behind wall time, thread_priority {prio}: worst "
              f"{res['max_lag_ms']:.2f} ms over {res['lag_reports']} 1-s reports (limit "
              f"{LAG_LIMIT_MS:g} ms): {'met' if res['max_lag_ms'] <= LAG_LIMIT_MS else 'NOT met'}"
              f"; per-second worst lag: median {lags[len(lags) // 2]:.2f} ms, "
              f"{sum(x > LAG_LIMIT_MS for x in lags)} of {len(lags)} seconds over the limit")
    print(f"  this machine's floor (a bare 1 ms sleep loop, {FLOOR_S:.0f} s, same run, default "
          f"scheduler): worst {max(floor):.2f} ms, median per second "
          f"{sorted(floor)[len(floor) // 2]:.2f} ms")
    print(f"flm simulate --bag, 3 s scenario, N = 20, MCAP: {rtf:.1f}x real time (target "
          f"{RTF_TARGET:g}x): {'met' if rtf >= RTF_TARGET else 'NOT met'}")
    save("twin_live", {"by_thread_priority": {str(k): v for k, v in results.items()},
                       "bag_rtf": rtf, "sleep_floor_ms": floor})
    return 0


if __name__ == "__main__":
    sys.exit(main())
