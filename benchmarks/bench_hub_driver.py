"""hub_driver's control loop against the emulated servo.

The emulator runs in its own process on a pseudo-terminal (as `flm emulate` will), the loop
(flm_driver.hub_control through the real dynamixel-sdk) in this one. For 250, 500 and 1000 Hz
requested: the achieved rate, the p99 jitter of the cycle period, the loop thread's CPU per
cycle and as a share of one core, next to the bus-time limit of the configured baud: 57 bytes
per cycle on the wire (sync write 19 + sync read 15 + status 23), and with the servo's default
Return Delay Time of 0.5 ms. Target: 500 Hz sustained, p99 jitter < 1 ms, < 30 % of one core.

Then real-time scheduling (flm_common.realtime, the node's ``thread_priority``): 500 Hz beside
two CPU-bound processes per core, the loop at the default scheduler and at SCHED_FIFO 50; the
emulated servo (the hardware) at SCHED_FIFO in both (``chrt -f 20``), so that only the loop is
what the load can starve.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time

from common import save

from flm_common.move_validation import MoveLimits
from flm_driver.hub_bus import HubBus
from flm_driver.hub_control import ControlSettings, HubController

RATES = (250.0, 500.0, 1000.0)
RUN_S = 6.0
BAUD = 1_000_000
BYTES_PER_CYCLE = 57
RETURN_DELAY_S = 0.5e-3
TARGET_HZ, JITTER_LIMIT_MS, CPU_LIMIT = 500.0, 1.0, 0.30

EMULATOR = """
import sys, time
from flm_driver.servo_emulator import EmulatedServo, ServoPty
pty = ServoPty([EmulatedServo()])
print(pty.path, flush=True)
sys.stdin.read()
"""


def run(path: str, rate: float, thread_priority: int = 0) -> dict[str, float]:
    bus = HubBus(path, BAUD, 1)
    bus.open()
    bus.configure()
    controller = HubController(bus, ControlSettings(rate, thread_priority=thread_priority),
                               MoveLimits(-1.6, 1.6, 2.0, 10.0), lambda sample: None)
    controller.start(torque_on=True)
    time.sleep(0.5)
    controller.stats.periods.clear()
    controller.stats.cycle_cpu.clear()
    # moves back and forth for the whole run: setpoints change every cycle
    end = time.monotonic() + RUN_S
    target = math.radians(45)
    while time.monotonic() < end:
        if not controller.moving:
            controller.command_move(target, 1.5)
            target = -target if target > 0 else math.radians(45)
        time.sleep(0.05)
    figures = controller.loop_figures()
    figures["cpu_share"] = figures["cpu_per_cycle_ms"] * 1e-3 * figures["rate_hz"]
    figures["read_failures"] = controller.stats.read_failures
    figures["scheduling"] = controller.scheduling.text() if controller.scheduling else ""
    controller.join()
    bus.close()
    return figures


def loaded(path: str) -> dict[int, dict[str, float]]:
    """500 Hz beside 2 CPU-bound processes per core, at thread_priority 0 and 50."""
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"])
            for _ in range(2 * (os.cpu_count() or 2))]
    try:
        return {prio: run(path, TARGET_HZ, prio) for prio in (0, 50)}
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()


def main() -> int:
    emulator = subprocess.Popen(["chrt", "-f", "20", sys.executable, "-c", EMULATOR],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    path = emulator.stdout.readline().strip()
    try:
        rows = {rate: run(path, rate) for rate in RATES}
        busy = loaded(path)
    finally:
        emulator.stdin.close()
        emulator.wait(timeout=10)
    wire = BYTES_PER_CYCLE * 10 / BAUD
    print(f"bus-time limit at {BAUD} baud: {wire * 1e3:.2f} ms per cycle on the wire = "
          f"{1 / wire:.0f} Hz; with the default Return Delay Time (0.5 ms): "
          f"{1 / (wire + RETURN_DELAY_S):.0f} Hz")
    print("requested Hz | achieved Hz | p99 jitter ms | CPU per cycle ms | CPU % of a core | "
          "lost replies")
    for rate, f in rows.items():
        print(f"{rate:12.0f} | {f['rate_hz']:11.1f} | {f['jitter_p99_ms']:13.3f} | "
              f"{f['cpu_per_cycle_ms']:16.3f} | {100 * f['cpu_share']:15.1f} | "
              f"{f['read_failures']:12.0f}")
    t = rows[TARGET_HZ]
    met = (t["rate_hz"] >= 0.99 * TARGET_HZ and t["jitter_p99_ms"] < JITTER_LIMIT_MS
           and t["cpu_share"] < CPU_LIMIT)
    print(f"target at {TARGET_HZ:.0f} Hz: sustained, p99 jitter < {JITTER_LIMIT_MS:g} ms, "
          f"< {100 * CPU_LIMIT:.0f} % of one core: {'met' if met else 'NOT met'} "
          f"({t['rate_hz']:.1f} Hz, {t['jitter_p99_ms']:.3f} ms, {100 * t['cpu_share']:.1f} %)")
    print(f"{TARGET_HZ:.0f} Hz beside {2 * (os.cpu_count() or 2)} CPU-bound processes (the "
          "emulated servo at SCHED_FIFO 20):")
    print("thread_priority | achieved Hz | p99 jitter ms | lost replies | scheduling")
    for prio, f in busy.items():
        print(f"{prio:15d} | {f['rate_hz']:11.1f} | {f['jitter_p99_ms']:13.3f} | "
              f"{f['read_failures']:12.0f} | {f['scheduling']}")
    save("hub_driver", {**{str(k): v for k, v in rows.items()},
                        **{f"loaded_priority_{k}": v for k, v in busy.items()}})
    return 0


if __name__ == "__main__":
    sys.exit(main())
