"""Makes daq_arrivals_loaded.npz: a loaded host's arrival pattern of the serial DAQ's blocks,
for tests of flm_sensors.clock_sync
(``python src/flm_sensors/test/data/capture_daq_arrivals.py``, as root).

The emulated DAQ (flm_sensors.daq_emulator, 1 kHz, its clock 100 ppm fast, bursts of 4 ms)
runs in its own process at SCHED_FIFO 20 on a pseudo-terminal: it is the hardware, which the
PC's load does not starve. The real serial backend (flm_sensors.backend_serial) reads it here,
at the default scheduler, beside two CPU-bound processes per core started with it, for
``SECONDS``: each block's device time of its newest sample and the host time it arrived are
kept, as the daq hands them to ClockSync.observe. Saved: device_s, host_s, clock_ppm,
period_s, load (processes)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

SECONDS = 30.0
CLOCK_PPM = 100.0
OUT = Path(__file__).with_name("daq_arrivals_loaded.npz")
EMULATOR = f"""
import sys
from flm_sensors.daq_emulator import DaqEmulator
emulator = DaqEmulator(lambda t: ((30000, 30000), 0), clock_ppm={CLOCK_PPM}, log_frames=False)
print(emulator.path, flush=True)
emulator.start()
sys.stdin.read()
emulator.close()
"""


def main() -> int:
    from flm_common.clock import SYSTEM_CLOCK
    from flm_sensors.backend_serial import SerialBackend
    from flm_sensors.daq_settings import daq_settings

    load = 2 * (os.cpu_count() or 2)
    emulator = subprocess.Popen(["chrt", "-f", "20", sys.executable, "-c", EMULATOR],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    path = emulator.stdout.readline().strip()
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(load)]
    device, host = [], []
    try:
        backend = SerialBackend(daq_settings({"serial.port": path}), SYSTEM_CLOCK.monotonic)
        backend.open()
        end = time.monotonic() + SECONDS
        while time.monotonic() < end:
            for block in backend.read(0.02):
                n = len(next(iter(block.channels.values())))
                device.append(block.device_time + (n - 1) * block.period)
                host.append(block.host_time)
        backend.close()
    finally:
        for hog in hogs:
            hog.kill()
        emulator.stdin.close()
        emulator.wait(timeout=10)
    np.savez_compressed(OUT, device_s=np.array(device), host_s=np.array(host),
                        clock_ppm=CLOCK_PPM, period_s=1e-3, load=load)
    print(f"{OUT}: {len(device)} blocks over {SECONDS:g} s beside {load} CPU-bound processes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
