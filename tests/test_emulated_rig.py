"""The rig's own nodes end to end against `flm emulate` (a virtual H54 and a virtual serial DAQ
backed by the twin), as a lab user runs them: `flm bringup rig` on the emulated ports, a 45 deg
/ 1 s move through hub/move (`flm move --arm`), the bag compared by `flm compare` with a
`flm simulate` bag of the same move; and the fault drill (the servo unplugged mid-move).

The unstiffened link (0 cable pairs) is used: its 23 mm tip deflection is far above the lasers'
noise and the 1 kHz trigger's half-sample alignment, so 5 % of its peak is a test of the chain,
not of the sampling."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from flm_common.bag_reader import BagError, open_bag

from flm_analysis.run_metrics import load_run

sys.path.insert(0, str(Path(__file__).parent))
from bag_readers import read_by_others
from process_output import WatchedProcess
from ros_listener import Listener
from sensor_msgs.msg import JointState, Range

from flm_common import contract

FLM = shutil.which("flm") or "flm"
PAIRS = "0"
#: a gap between two hub_driver cycles (4 ms apart) beyond this is the host stalling it
STALL_MS = 10
#: hub_driver's control period (hub_driver.yaml: 250 Hz) [s]
PERIOD_S = 0.004
#: a setpoint this late against its slot of the move's schedule moves its trigger edge, and so
#: the measured move, by as much: beyond it the run is the host's, not the rig's
LATE_MS = 1.0
#: runs recorded at most until one the host did not disturb (each ~18 s: the suite's budget)
ATTEMPTS = 2


class Emulator:
    def __init__(self, env: dict[str, str], links: Path) -> None:
        self.proc = WatchedProcess([FLM, "emulate", "--pairs", PAIRS, "--links", str(links),
                                    "--json"], env=env)
        self.paths = json.loads(self.proc.out.wait_for("{", 60.0))

    def stop(self) -> str:
        err = self.proc.stop(20.0)
        assert self.proc.returncode == 0, err
        return err


def bringup(env: dict[str, str], emulator: Emulator, bag: Path) -> WatchedProcess:
    sets = [arg for item in emulator.paths["bringup_sets"] for arg in ("--set", item)]
    return WatchedProcess([FLM, "bringup", "rig", "--bag", str(bag), *sets], env=env)


def rig_listener() -> tuple[Listener, str, str]:
    """A listener on the bringup's tip laser and joint states (under /flm)."""
    tip = dataclasses.replace(contract.TOPIC_LASER_TIP, name="/flm/laser/tip")
    joints = dataclasses.replace(contract.TOPIC_JOINT_STATES, name="/flm/joint_states")
    return Listener([(tip, Range), (joints, JointState)], name="rig_watcher"), tip.name, \
        joints.name


def wait_ready(proc: WatchedProcess, listener: Listener, tip: str) -> None:
    """Until the recorder records, hub_driver is active (either may come first) and the daq's
    lasers flow (a loaded host may bring the daq up last: a move before then has no
    baseline in the bag)."""
    for text in ("recording", "hub_driver]: active at"):
        proc.err.wait_for(text, 60.0)
    assert listener.wait_for(lambda m: len(m[tip]) >= 1000, 60.0), \
        "the daq published no lasers within 60 s:\n" + proc.err.text()


def wait_for_samples(listener: Listener, topic: str, count: int, what: str) -> None:
    """Until ``count`` more messages of ``topic`` came: a stretch of the run measured in the
    rig's own samples, which a loaded host may deliver late but delivers."""
    with listener.lock:
        start = len(listener.messages[topic])
    assert listener.wait_for(lambda m: len(m[topic]) >= start + count, 60.0), \
        f"{what}: fewer than {count} messages on {topic} within 60 s"


def record_move(ros_env: dict[str, str], tmp_path: Path, name: str) -> Path:
    """`flm emulate` + `flm bringup rig`, the 45 deg / 1 s move by `flm move --arm`, the bag."""
    emulator = Emulator(ros_env, tmp_path / f"dev_{name}")
    assert Path(emulator.paths["servo"]).is_symlink()
    # as a user in two terminals: the DAQ's buffer fills for a while before the daq node opens
    # it (its stale data must not leave the stamps late); a pause of the scenario, not a wait
    time.sleep(2.0)
    bag = tmp_path / name
    proc = bringup(ros_env, emulator, bag)
    listener, tip, _ = rig_listener()
    try:
        wait_ready(proc, listener, tip)
        wait_for_samples(listener, tip, 1000, "the bag's baseline before the move")
        move = subprocess.run([FLM, "move", "--arm"], env=ros_env, capture_output=True,
                              text=True, timeout=60)
        assert move.returncode == 0, move.stdout + move.stderr
        assert "hub/move: accepted" in move.stdout and "the move is done" in move.stdout
        wait_for_samples(listener, tip, 2500, "the residual vibration after the move")
    finally:
        listener.close()
        err = proc.stop()
        emulator.stop()
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    read_by_others(bag)  # rosbags and the mcap package read every message
    return bag


def host_figures(bag: Path) -> dict[str, float]:
    """How this host treated hub_driver during the move: the longest gap between two of its
    cycles (4 ms apart), and the latest setpoint against its slot of the move's schedule (a
    cycle over a period late drops its slots; the grid's origin is that of the earliest
    setpoints) [ms]."""
    try:
        run = load_run(bag)
    except BagError as exc:
        # seen once in 5 loaded runs: no laser samples stamped in the 0.2 s before the edge
        return {"gap_ms": math.inf, "late_ms": math.inf, "error": str(exc)}
    during = (run.hub_t >= 0.0) & (run.hub_t <= run.move_s)
    t = run.ref_t
    slot = np.round((t - t[0]) / PERIOD_S)
    offsets = t - slot * PERIOD_S
    lateness = offsets - offsets.min()
    return {"gap_ms": 1e3 * float(np.diff(run.hub_t[during]).max()),
            "late_ms": 1e3 * float(lateness.max())}


def compare_with_twin(rig_bag: Path, tmp_path: Path) -> dict:
    twin_bag = tmp_path / f"twin_{rig_bag.name}"
    simulate = subprocess.run([FLM, "simulate", "--bag", str(twin_bag), "--pairs", PAIRS,
                               "--t-end", "4"], capture_output=True, text=True, timeout=120)
    assert simulate.returncode == 0, simulate.stderr
    compare = subprocess.run([FLM, "compare", str(rig_bag), str(twin_bag), "--json", "--out",
                              str(tmp_path / f"compare_{rig_bag.name}")], capture_output=True,
                             text=True, timeout=120)
    assert compare.returncode == 0, compare.stderr
    return json.loads(compare.stdout)


@pytest.mark.slow
def test_a_move_on_the_emulated_rig_agrees_with_the_twin(ros_env, tmp_path):
    """The issue's agreement figures on a run the host did not disturb; on a busy machine
    where every run was disturbed (a cycle of hub_driver held up for more than two periods, or
    a setpoint sent more than a period late), the figures that hold under load: never a
    skip."""
    runs = []
    for attempt in range(ATTEMPTS):
        rig_bag = record_move(ros_env, tmp_path, f"rig{attempt}")
        host = host_figures(rig_bag)
        report = compare_with_twin(rig_bag, tmp_path) if "error" not in host else None
        runs.append((host, report))
        if host["gap_ms"] <= STALL_MS and host["late_ms"] <= LATE_MS:
            break
    analysed = [(h, r) for h, r in runs if r is not None]
    assert analysed, f"no run of the emulated rig could be analysed: {[h for h, _ in runs]}"
    host, report = analysed[-1]
    diff = report["differences_vs_first"][0]
    rig = report["runs"][0]
    # in full in a failure's message (pytest would shorten a dict)
    seen = json.dumps({**diff, **host, "trigger_vs_setpoints_ms": rig["trigger_vs_setpoints_ms"],
                       "rig_move_s": rig["move_s"], "attempts": [h for h, _ in runs]})
    # Whatever the host did: the move made, on its schedule (a late cycle drops its slots and
    # never stretches the move), each trigger edge with the setpoint it went out with (the
    # emulated servo, held up by a loaded host, may set its port a few ms after the packet; a
    # real one does not), and the vibration after it measured
    start_ms, end_ms = rig["trigger_vs_setpoints_ms"]
    # (the emulated servo's thread, held up as long as the host stalled the rig's processes,
    # sets its port that much after the packet: a real servo does not)
    edge_bound_ms = max(5.0, host["gap_ms"])
    assert abs(start_ms) < edge_bound_ms and abs(end_ms) < edge_bound_ms, seen
    assert rig["move_s"] == pytest.approx(1.0, abs=0.010), seen
    assert math.isfinite(rig["frequency_hz"]), seen
    if host["gap_ms"] > STALL_MS or host["late_ms"] > LATE_MS:
        # every run disturbed: how closely the emulated devices follow the twin is then this
        # host's figure, not flm's (a servo answering late moves another hub than the twin's)
        return
    # each edge within 2 ms of its setpoint: the servo sets its port with the packet, and the
    # daq node places the edge half a sample before the first 1 kHz sample that shows it
    assert abs(start_ms) < 2.0 and abs(end_ms) < 2.0, seen
    # The figures (docs/emulated-rig.md has the runs: 16 in a row within them, the
    # deflections 0.9-3.8 % of their peak, the edges -0.2-1.2 ms from their setpoints, the
    # hub's 99th percentile 0.014-0.077 deg)
    assert diff["tip_max_diff_pct_of_peak"] < 5.0, seen
    assert diff["mid_max_diff_pct_of_peak"] < 5.0, seen
    # a request the emulated servo's thread answered late (this host held it up) carries a
    # later state than its stamp: the 99th percentile is the figure such samples do not move
    assert diff["hub_p99_diff_deg"] < 0.1, seen
    assert diff["hub_max_diff_deg"] < 0.5, seen
    # the move's end against the twin's, aligned on the rise: both edges on 1 kHz samples
    assert abs(diff["move_duration_diff_ms"]) <= 4.0 + 1e-9, seen
    assert rig["move_s"] == pytest.approx(1.0, abs=0.004 + 1e-9)


@pytest.mark.slow
@pytest.mark.fault_drill
def test_fault_drill_unplugging_the_servo_mid_move(ros_env, tmp_path):
    emulator = Emulator(ros_env, tmp_path / "dev")
    bag = tmp_path / "rig"
    proc = bringup(ros_env, emulator, bag)
    listener, tip, joints = rig_listener()
    try:
        wait_ready(proc, listener, tip)
        wait_for_samples(listener, tip, 500, "the bag's baseline before the move")
        # a 3-s move: the listener's joint states may lag a loaded host by a good part of a
        # second, and the unplug must still land before the move's end
        move = WatchedProcess([FLM, "move", "--arm", "--timeout", "8", "--target-deg", "45",
                               "--duration", "3"], env=ros_env)
        proc.err.wait_for("hub/trajectory: accepted", 30.0)
        # mid-move: the hub past a quarter of its 45 deg
        assert listener.wait_for(
            lambda m: any(msg.position[0] > math.radians(11.0) for msg in m[joints][-50:]),
            30.0), "the hub never passed 11 deg:\n" + proc.err.text()
        emulator.proc.send_signal(signal.SIGUSR1)  # the servo's adapter is pulled
        # the driver reports it: an error naming the bus
        proc.err.wait_for("the bus failed", 10.0)
        move.proc.wait(30)
        out = move.out.text()
        assert move.returncode != 0 or "done" not in out  # the move did not complete
        assert proc.poll() is None  # the bringup is still up: daq and recorder go on
    finally:
        listener.close()
        start = time.monotonic()
        err = proc.stop()
        emulator.stop()
    assert time.monotonic() - start < 30.0  # nothing hangs
    assert "Traceback" not in err
    contents = open_bag(bag)
    assert not contents.truncated
    assert contents.counts["laser/tip"] > 1000 and contents.counts["joint_states"] > 100
    # the move's start is in the bag; the trigger stays high (the servo, still powered, holds
    # its output), and compare says so instead of inventing an end
    with pytest.raises(BagError, match="never falls"):
        load_run(bag)
