"""The daq node at 1 kHz with both lasers and the trigger.

The emulated serial DAQ streams in this process (on a pseudo-terminal, in 4 ms bursts as USB
delivers); the `daq` node runs as its own process; an EventsExecutor subscriber in this process
takes every laser message. Figures: the node's CPU (target under 15 % of one core), the latency
from the emulator's write to the subscriber (p50, p99), and the loss over the run (target: none
over 10 minutes; FLM_BENCH_DAQ_S shortens the run for a quick look).
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
from common import executable, save

from flm_common import contract
from flm_common.ros_qos import qos_profile
from flm_sensors.daq_emulator import DaqEmulator
from flm_sensors.scaling import AdcSpec, ChannelScaling

RUN_S = float(os.environ.get("FLM_BENCH_DAQ_S", "600"))
CPU_LIMIT = 0.15
SCALING, ADC = ChannelScaling(), AdcSpec()


def waveform(t: float) -> tuple[tuple[int, int], int]:
    return ((SCALING.counts_for(0.1 + 0.03 * math.sin(12.0 * t), ADC),
             SCALING.counts_for(0.1 + 0.01 * math.sin(30.0 * t), ADC)), int(t % 2.0 > 1.0))


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def main() -> int:
    import rclpy
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import Range

    os.environ.update(ROS_DOMAIN_ID=str(150 + os.getpid() % 50),
                      ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    emulator = DaqEmulator(waveform)
    proc = subprocess.Popen([executable("daq"),
                             "--ros-args", "-p", f"serial.port:={emulator.path}"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    rclpy.init()
    node = rclpy.create_node("bench_daq_listener")
    arrivals: dict[str, list[float]] = {"laser/tip": [], "laser/mid": []}
    for topic, spec in (("laser/tip", contract.TOPIC_LASER_TIP),
                        ("laser/mid", contract.TOPIC_LASER_MID)):
        node.create_subscription(Range, topic, lambda msg, t=topic: arrivals[t].append(
            time.monotonic()), qos_profile(spec))
    executor = EventsExecutor()
    executor.add_node(node)
    stop = False

    def spin() -> None:
        while not stop:
            executor.spin_once(timeout_sec=0.05)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    try:
        deadline = time.monotonic() + 20
        while node.count_publishers("laser/tip") == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(2.0)  # matched both ways
        emulator.start()
        cpu0, t0 = cpu_seconds(proc.pid), time.monotonic()
        time.sleep(RUN_S)
        cpu = (cpu_seconds(proc.pid) - cpu0) / (time.monotonic() - t0)
        emulator.close()
        sent = emulator.index
        deadline = time.monotonic() + 10
        while min(len(a) for a in arrivals.values()) < sent and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=15)
        stop = True
        thread.join(timeout=5)
        node.destroy_node()
        rclpy.try_shutdown()
    # the write time of each sample: the end of the burst that carried it
    ends = np.array([i for i, _ in emulator.writes])
    times = np.array([t for _, t in emulator.writes])
    written = times[np.searchsorted(ends, np.arange(sent), side="right")]
    tip = np.array(arrivals["laser/tip"][:sent])
    latency = (tip - written[:len(tip)]) * 1e3
    lost = {t: sent - len(a) for t, a in arrivals.items()}
    print(f"daq node, serial backend, 1 kHz, 2 lasers + trigger, {RUN_S:.0f} s: CPU "
          f"{100 * cpu:.1f} % of one core (limit {100 * CPU_LIMIT:.0f} %): "
          f"{'met' if cpu < CPU_LIMIT else 'NOT met'}")
    print(f"latency emulator write -> subscriber in another process: p50 "
          f"{np.percentile(latency, 50):.2f} ms, p99 {np.percentile(latency, 99):.2f} ms, "
          f"max {latency.max():.2f} ms")
    print(f"loss over {sent} samples per laser (EventsExecutor subscriber): tip "
          f"{lost['laser/tip']}, mid {lost['laser/mid']} (target 0): "
          f"{'met' if not any(lost.values()) else 'NOT met'}")
    save("daq", {"cpu_fraction": cpu, "latency_p50_ms": float(np.percentile(latency, 50)),
                 "latency_p99_ms": float(np.percentile(latency, 99)), "lost": lost,
                 "samples": int(sent), "run_s": RUN_S})
    return 0


if __name__ == "__main__":
    sys.exit(main())
