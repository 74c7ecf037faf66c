"""The vibration controller's targets (docs/control.md), each next to its limit:

1. the bare nominal link (180 g), 45 deg / 1 s, on the twin's chain (flm_sim.design.closed_loop,
   the hub's stream rules): the tip's residual below 0.1 mm within 0.5 s of the move's end
   (open loop beside it), within the servo's velocity and acceleration limits, the move's
   duration unchanged;
2. the same controller across the robustness grid (flm study control's): every closed-loop
   pole inside the unit circle, settling within 2x of nominal;
3. the emulated rig's closed loop (flm emulate, flm bringup rig --controller, flm move
   --controller) against the twin's on the same move: the tip's residual RMS after the move
   within 10 %;
4. laser stamp -> setpoint on the wire (hub_driver's own figure on /diagnostics) at 500 Hz,
   idle and with two CPU-bound processes per core; the emulator and the measuring listener
   at SCHED_FIFO, the product's nodes at their defaults.
FLM_BENCH_CONTROL_QUICK=1 skips 3 and 4.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from common import executable, save

from flm_common.bag.moves import load_run
from flm_common.trajectory import Move345
from flm_sim.design.closed_loop import HUB_LIMITS, run_move
from flm_sim.design.control_study import run_study
from flm_sim.design.vibration_control import design_lqg
from flm_sim.physics.config import preset

FLM = executable("flm")
MOVE = Move345(0.0, math.radians(45.0), 1.0)
QUICK = os.environ.get("FLM_BENCH_CONTROL_QUICK") == "1"


def twin_targets() -> dict:
    config = preset("nominal", {"cables.pairs": 0})
    design = design_lqg(config)
    closed = run_move(config, design.gains, MOVE).figures()
    opened = run_move(config, None, MOVE).figures()
    ok = (closed["settle_s"] <= 0.5 and closed["peak_rate"] <= HUB_LIMITS.max_velocity
          and closed["peak_accel"] <= HUB_LIMITS.max_acceleration)
    print(f"bare nominal link, 45 deg / 1 s (move unchanged: 1.000 s): tip below 0.1 mm "
          f"{closed['settle_s']:.3f} s after the move (target 0.5 s; open loop: "
          f"{'never' if math.isinf(opened['settle_s']) else opened['settle_s']}, residual "
          f"{opened['peak_tip_after_mm']:.1f} mm): "
          f"{'met' if closed['settle_s'] <= 0.5 else 'NOT met'}")
    print(f"  peak hub velocity {closed['peak_rate']:.2f} rad/s (limit "
          f"{HUB_LIMITS.max_velocity:g}), acceleration {closed['peak_accel']:.2f} rad/s^2 (limit "
          f"{HUB_LIMITS.max_acceleration:g}), correction {closed['peak_correction_deg']:.2f} deg: "
          f"{'met' if ok else 'NOT met'}")
    return {"closed": closed, "open": opened, "met": ok}


def robustness() -> dict:
    study = run_study(MOVE, ["nominal"], robust=True)
    rows = study["robust"]
    base = rows[0].figures["settle_s"]
    out = []
    print("robustness grid (the bare nominal link's controller):")
    for r in rows:
        ratio = r.figures["settle_s"] / base
        pole_ok = not math.isfinite(r.max_pole) or r.max_pole < 1.0
        ok = pole_ok and ratio <= 2.0
        print(f"  {r.label:26s} settle {r.figures['settle_s']:.3f} s = {ratio:.2f}x nominal "
              f"(limit 2x), largest |z| "
              f"{'-' if not math.isfinite(r.max_pole) else f'{r.max_pole:.5f}'} (limit 1): "
              f"{'met' if ok else 'NOT met'}{'  (' + r.note + ')' if r.note else ''}")
        out.append({"case": r.label, "settle_s": r.figures["settle_s"], "ratio": ratio,
                    "max_pole": r.max_pole, "met": ok, "note": r.note})
    return {"rows": out}


def burn() -> None:
    while True:
        pass


def rig_run(gains: Path, folder: Path, load: int, rate_hz: float, priority: int) -> dict:
    """One controlled move on the emulated rig (hub_driver at ``rate_hz``, it, the daq and
    the controller at SCHED_FIFO ``priority``, 0: none) beside ``load`` CPU-bound processes;
    its bag's figures and hub_driver's latency figures."""
    burners = [multiprocessing.Process(target=burn, daemon=True) for _ in range(load)]
    for b in burners:
        b.start()
    env = dict(os.environ)
    dev = folder / "dev"
    emu = subprocess.Popen(["chrt", "-f", "60", FLM, "emulate", "--pairs", "0", "--links",
                            str(dev), "--json", "--duration", "60"], env=env,
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        paths = json.loads(emu.stdout.readline())
        sets = [a for item in paths["bringup_sets"] for a in ("--set", item)]
        bag = folder / "bag"
        bring = subprocess.Popen([FLM, "bringup", "rig", "--bag", str(bag), "--controller",
                                  str(gains), "--set", f"hub_driver.control_rate_hz={rate_hz:g}",
                                  "--set", f"vibration_controller.hub_rate_hz={rate_hz:g}",
                                  *(a for node in ("hub_driver", "daq", "vibration_controller")
                                    for a in ("--set", f"{node}.thread_priority={priority}")),
                                  *sets], env=env, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.PIPE, text=True)
        time.sleep(12.0)  # discovery and the daq's baseline (a benchmark, not a test)
        move = subprocess.run([FLM, "move", "--arm", "--controller", "--timeout", "20"],
                              env=env, capture_output=True, text=True, timeout=120)
        time.sleep(4.0)
        diag = subprocess.run([sys.executable, "-c", DIAG], env=env, capture_output=True,
                              text=True, timeout=30).stdout
        bring.send_signal(2)
        bring.wait(60)
    finally:
        emu.send_signal(2)
        emu.wait(30)
        for b in burners:
            b.terminate()
    run = load_run(bag)
    t, tip = run.t["tip"], run.deflection["tip"]
    after = (t > run.move_s) & (t < run.move_s + 1.5)
    return {"rms_after_mm": 1e3 * float(np.sqrt(np.nanmean(tip[after] ** 2))),
            "fallback": "fallback" in move.stdout, "move": move.stdout.strip().splitlines(),
            "diagnostics": diag.strip()}


#: hub_driver's latency figures, then the controller's, from the running bringup's
#: /diagnostics (one message of each)
DIAG = """
import rclpy, time
from diagnostic_msgs.msg import DiagnosticArray
rclpy.init()
n = rclpy.create_node('bench_diag')
got = {}
n.create_subscription(DiagnosticArray, '/diagnostics', lambda m: got.update(
    (s.name.split(': ')[-1], s) for s in m.status
    if s.name.endswith((': servo', ': vibration_controller'))), 10)
end = time.monotonic() + 5
while time.monotonic() < end and len(got) < 2:
    rclpy.spin_once(n, timeout_sec=0.1)
hub = {k.key: k.value for k in got['servo'].values} if 'servo' in got else {}
ctl = {k.key: k.value for k in got['vibration_controller'].values} \
    if 'vibration_controller' in got else {}
print(hub.get('stream_stamp_to_wire_p50_ms', '-'), hub.get('stream_stamp_to_wire_p99_ms', '-'),
      ctl.get('step_delay_p50_ms', '-'), ctl.get('step_delay_p99_ms', '-'),
      ctl.get('laser_stamp_to_setpoint_p99_ms', '-'))
"""


def twin_rms(gains_config: Any, latency_s: float = 0.003) -> float:
    config = preset("nominal", {"cables.pairs": 0})
    run = run_move(config, gains_config, MOVE, latency_s=latency_s)
    after = (run.t > 1.0) & (run.t < 2.5)
    return 1e3 * float(np.sqrt(np.mean(run.tip[after] ** 2)))


def main() -> int:
    results: dict = {"twin": twin_targets(), "robustness": robustness()}
    if not QUICK:
        folder = Path("/tmp/flm_bench_control")
        shutil.rmtree(folder, ignore_errors=True)
        folder.mkdir(parents=True)
        gains = folder / "gains.yaml"
        subprocess.run([FLM, "control", "design", "--pairs", "0", "--out", str(gains)],
                       check=True, capture_output=True)
        design = design_lqg(preset("nominal", {"cables.pairs": 0}))
        twin = twin_rms(design.gains)
        # the lab PC's configuration (docs/realtime.md: thread_priority 50), idle and loaded,
        # and the nodes at the default scheduler for contrast
        for rate, load, priority in ((250.0, 0, 50), (250.0, 4, 50), (250.0, 0, 0),
                                     (500.0, 0, 50)):
            sub = folder / f"rig_{rate:g}_{load}_{priority}"
            sub.mkdir()
            rig = rig_run(gains, sub, load, rate, priority)
            within = abs(rig["rms_after_mm"] - twin) <= 0.1 * twin
            fields = rig["diagnostics"].split()
            p50, p99, step50, step99, published99 = [*fields, *["-"] * 5][:5]
            print(f"emulated rig, hub at {rate:g} Hz, nodes at "
                  f"{'SCHED_FIFO ' + str(priority) if priority else 'the default scheduler'}, "
                  f"{load} CPU-bound processes: tip residual "
                  f"RMS in the 1.5 s after the move {rig['rms_after_mm']:.2f} mm against the "
                  f"twin's {twin:.2f} mm (within 10 %: {'met' if within else 'NOT met'}); "
                  f"controller fell back: {rig['fallback']}")
            print(f"  laser stamp -> setpoint on the wire p50 {p50} ms, p99 {p99} ms (target "
                  f"p99 < 2 ms; the stamp is the lasers' measurement, 2 ms before the DAQ "
                  f"samples it)")
            print(f"    of which: the DAQ's sample -> the controller's step p50 {step50} ms, "
                  f"p99 {step99} ms (the DAQ's delivery); stamp -> published p99 "
                  f"{published99} ms; the rest the hub's wait for its cycle")
            results[f"rig_{rate:g}_{load}_{priority}"] = {**rig, "twin_rms_mm": twin,
                                                         "within": within}
    save("control", results)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
