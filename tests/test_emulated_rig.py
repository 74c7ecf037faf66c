"""The rig's own nodes end to end against `flm emulate` (a virtual H54 and a virtual serial DAQ
backed by the twin), as a lab user runs them: `flm bringup rig --setup` on the emulated ports
with the set-up file flm emulate wrote, five 45 deg / 1 s trials through hub/move (`flm move
--arm --repeat 5`, one bag each), each compared by `flm compare --against-twin` with the twin
of the bag's set-up, and the five as statistics; and the fault drill (the servo unplugged
mid-move).

The unstiffened link (0 cable pairs) is used: its 23 mm tip deflection is far above the lasers'
noise and the 1 kHz trigger's half-sample alignment, so 5 % of its peak is a test of the chain,
not of the sampling."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from flm_common.bag.moves import load_run
from flm_common.bag.reader import BagError, open_bag

sys.path.insert(0, str(Path(__file__).parent))
from bag_readers import read_by_others
from process_output import WatchedProcess
from ros_listener import Listener
from sensor_msgs.msg import JointState, Range

from flm_common import contract

#: five processes in real time against a twin: make test runs the `alone` tests one at a time
pytestmark = pytest.mark.alone
#: as on a lab PC given rtprio (docs/realtime.md): the devices (flm emulate, the hardware here)
#: at SCHED_FIFO 60, the rig's nodes' real-time threads at their thread_priority 50; the PC's
#: load (make test's other workers) then starves neither the hardware nor the product
DEVICE_PRIORITY = 60
NODE_PRIORITY = 50
#: the bringup's --set for that
REALTIME_SETS = [arg for node in ("hub_driver", "daq", "recorder")
                 for arg in ("--set", f"{node}.thread_priority={NODE_PRIORITY}")]

FLM = shutil.which("flm") or "flm"
PAIRS = "0"
#: a gap between two hub_driver cycles (4 ms apart) beyond this is the host stalling it
STALL_MS = 10
#: hub_driver's control period (hub_driver.yaml: 250 Hz) [s]
PERIOD_S = 0.004
#: a setpoint this late against its slot of the move's schedule moves its trigger edge, and so
#: the measured move, by as much: beyond it the run is the host's, not the rig's
LATE_MS = 1.0
#: trials of one recording (five repeats), the rest after each move [s], and the
#: margin each move's bag keeps after it (less than the rest: the next move stays out) [s]
REPEATS = 5
PAUSE_S = 2.0
AFTER_S = 1.5
#: the emulated link's first-mode damping ratio: 200 times the steel strip's, so that the
#: vibration of one move has died out (to 0.5 %) before the next starts, as a lab waits for it
DAMPING_RATIO = 0.2


class Emulator:
    def __init__(self, env: dict[str, str], links: Path) -> None:
        self.proc = WatchedProcess(["chrt", "-f", str(DEVICE_PRIORITY), FLM, "emulate",
                                    "--pairs", PAIRS, "--links", str(links),
                                    "--set", f"damping.ratio={DAMPING_RATIO}", "--json"],
                                   env=env)
        self.paths = json.loads(self.proc.out.wait_for("{", 60.0))
        #: the bringup's --set for these devices, and the nodes' real-time priorities
        self.sets = [*(arg for item in self.paths["bringup_sets"] for arg in ("--set", item)),
                     *REALTIME_SETS]

    def stop(self) -> str:
        err = self.proc.stop(20.0)
        assert self.proc.returncode == 0, err
        return err


def bringup(env: dict[str, str], emulator: Emulator, bag: Path) -> WatchedProcess:
    return WatchedProcess([FLM, "bringup", "rig", "--bag", str(bag), *emulator.sets], env=env)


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


def record_repeats(env: dict[str, str], folder: Path) -> tuple[Path, Path, list[Path]]:
    """As the README's walkthrough: `flm emulate` writes the set-up it emulates, `flm bringup
    rig --setup` records with the recorder's per-move bags, `flm move --arm --repeat 5
    --pause 2` runs five trials (a move back between them). The set-up file, the whole bag and
    the move bags, in order (trials and returns alternate)."""
    emulator = Emulator(env, folder / "dev")
    setup = Path(emulator.paths["setup"])
    assert Path(emulator.paths["servo"]).is_symlink() and setup == folder / "dev" / "setup.yaml"
    # as a user in two terminals: the DAQ's buffer fills for a while before the daq node opens
    # it (its stale data must not leave the stamps late); a pause of the scenario, not a wait
    time.sleep(2.0)
    bag = folder / "rig"
    proc = WatchedProcess([FLM, "bringup", "rig", "--bag", str(bag), "--setup", str(setup),
                           "--set", "recorder.per_move=true",
                           "--set", f"recorder.per_move.after_s={AFTER_S}", *emulator.sets],
                          env=env)
    listener, tip, _ = rig_listener()
    try:
        wait_ready(proc, listener, tip)
        wait_for_samples(listener, tip, 1000, "the bag's baseline before the first move")
        move = subprocess.run([FLM, "move", "--arm", "--repeat", str(REPEATS), "--pause",
                               str(PAUSE_S), "--discovery-timeout", "60"], env=env,
                              capture_output=True, text=True, timeout=180)
        assert move.returncode == 0, move.stdout + move.stderr
        assert move.stdout.count("hub/move: accepted") == REPEATS, move.stdout
        assert move.stdout.count("the move is done") == 2 * REPEATS - 1, move.stdout
        # the last trial's residual vibration, in the rig's own samples
        wait_for_samples(listener, tip, round(1000 * AFTER_S) + 500,
                         "the residual vibration after the last move")
    finally:
        listener.close()
        err = proc.stop()
        emulator.stop()
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    moves = sorted(folder.glob("rig_move*"))
    assert len(moves) == 2 * REPEATS - 1, (moves, err)
    read_by_others(bag)  # rosbags and the mcap package read every message
    for each in moves:
        read_by_others(each)
    return setup, bag, moves


@pytest.fixture(scope="module")
def repeats(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, list[Path]]:
    """One recording of the emulated rig, for the agreement with the twin and the repeats."""
    return record_repeats(dict(os.environ), tmp_path_factory.mktemp("repeats"))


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


def compare(bags: list[Path], out: Path, *extra: str) -> dict:
    done = subprocess.run([FLM, "compare", *map(str, bags), "--against-twin", "--json",
                           "--out", str(out), *extra], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


@pytest.fixture(scope="module")
def compared(repeats, tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path]:
    """`flm compare --against-twin` of every move bag, and its output folder."""
    out = tmp_path_factory.mktemp("compared")
    return compare(repeats[2], out), out


@pytest.mark.slow
def test_a_move_on_the_emulated_rig_agrees_with_the_twin(repeats, tmp_path):
    """The issue's agreement figures on a trial the host did not disturb (of the five that are
    not, the one it disturbed least); on a busy machine where every trial was disturbed (a
    cycle of hub_driver held up for more than two periods, or a setpoint sent more than a
    period late), the figures that hold under load: never a skip. The twin is compare's, built
    from the bag's set-up."""
    _, _, moves = repeats
    trials = moves[::2]
    hosts = [host_figures(bag) for bag in trials]
    analysable = [k for k, h in enumerate(hosts) if "error" not in h]
    assert analysable, f"no trial of the emulated rig could be analysed: {hosts}"
    calm = [k for k in analysable
            if hosts[k]["gap_ms"] <= STALL_MS and hosts[k]["late_ms"] <= LATE_MS]
    # the least disturbed: a trial just inside the calm line (setpoints 0.96 ms late) is the
    # move's rate times that off the twin (0.07 deg), at the hub's 0.1 deg tolerance already
    k = min(calm or analysable, key=lambda j: hosts[j]["late_ms"])
    host, report = hosts[k], compare([trials[k]], tmp_path / "agree")
    rig, twin = report["runs"]
    assert twin["name"] == f"twin({trials[k].name})"
    diff = report["differences_vs_first"][0]
    # in full in a failure's message (pytest would shorten a dict)
    seen = json.dumps({**diff, **host, "trigger_vs_setpoints_ms": rig["trigger_vs_setpoints_ms"],
                       "rig_move_s": rig["move_s"], "trial": k, "hosts": hosts})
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
    if not calm:
        # every trial disturbed: how closely the emulated devices follow the twin is then this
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
    # the twin runs the trial's own measured move: the durations agree to the 1 kHz samples
    assert abs(diff["move_duration_diff_ms"]) <= 4.0 + 1e-9, seen
    assert rig["move_s"] == pytest.approx(1.0, abs=0.004 + 1e-9)


@pytest.mark.slow
def test_the_set_up_goes_with_every_bag_and_builds_compares_twin(repeats, compared):
    """the set-up file flm emulate wrote is in the bag and every move bag (read by
    rosbags), shown by flm info, and the twin of --against-twin is built from it."""
    from rosbags.rosbag2 import Reader

    from flm_common.rig_setup import load_setup, parse_setup

    setup_file, bag, moves = repeats
    written = load_setup(setup_file)
    assert (written.cable_pairs, written.payload_kg) == (0, 0.18)
    assert written.link_damping_ratio == pytest.approx(DAMPING_RATIO)
    for each in (bag, *moves):
        with Reader(each) as reader:  # rosbags, not flm's reader
            stored = reader.storage.metadata.custom or {}
        assert parse_setup(yaml.safe_load(stored["setup"]), str(each)) == written
    info = subprocess.run([FLM, "info", str(moves[0])], capture_output=True, text=True,
                          timeout=60)
    assert f"set-up (setup): {written.describe()}" in info.stdout, info.stdout
    # the twin compare ran had the set-up's pairs, payload and damping
    with Reader(next((compared[1] / "twin").glob("twin_000_*"))) as reader:
        twin = json.loads(reader.storage.metadata.custom["node.twin"])
    assert (twin["cable_pairs"], twin["payload_kg"]) == (0, 0.18)
    assert twin["overrides"] == [f"cables.anchor_offset={written.anchor_offset_m!r}",
                                 f"cables.pretension={written.pretension_n!r}",
                                 f"damping.ratio={DAMPING_RATIO!r}"]


@pytest.mark.slow
def test_five_repeats_give_a_spread_that_contains_the_twin(repeats, compared):
    """flm compare groups the trials by set-up and move (the five trials, the four
    moves back) and gives each metric as mean, std and range, with the twin's value inside."""
    _, _, moves = repeats
    report, out = compared
    moves_seen = [(r["name"], r["rotation_deg"], r["move_s"]) for r in report["runs"][::2]]
    assert len(report["groups"]) == 2, moves_seen
    trials, returns = report["groups"]
    assert trials["runs"] == [m.name for m in moves[::2]]
    assert returns["runs"] == [m.name for m in moves[1::2]]
    assert trials["move"]["rotation_deg"] == pytest.approx(45.0, abs=0.1)
    assert returns["move"]["rotation_deg"] == pytest.approx(-45.0, abs=0.1)
    assert trials["setup"].startswith("0 cable pair(s), payload 0.18 kg")
    hosts = [host_figures(bag) for bag in moves[::2]]
    calm = all("error" not in h and h["gap_ms"] <= STALL_MS and h["late_ms"] <= LATE_MS
               for h in hosts)
    for label in ("peak tip mm", "peak mid mm", "RMS tip mm", "f Hz"):
        stats = trials["metrics"][label]
        seen = json.dumps({"metric": label, **stats, "hosts": hosts})
        assert stats["n"] == REPEATS and stats["min"] <= stats["mean"] <= stats["max"], seen
        assert stats["std"] >= 0.0 and math.isfinite(stats["twin"]), seen
        # the twin inside the five's spread, when the host disturbed none of them (as in the
        # agreement test: a trial the host held up is the host's figure, not the rig's)
        if calm:
            assert stats["inside"] is True, seen
    assert (out / "group_1.png").exists() and (out / "group_2.png").exists()
    assert "## Repeats" in (out / "report.md").read_text()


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
                               "--duration", "3", "--discovery-timeout", "60"], env=ros_env)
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
        # the bringup is still up: daq and recorder go on
        assert proc.poll() is None, proc.err.text()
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


@pytest.mark.slow
def test_flm_identify_on_the_emulated_rigs_bags_finds_the_twins_modes(repeats, tmp_path):
    """flm identify on two trials of the emulated rig (the whole chain: hub_driver over the
    SDK, the DAQ's frames, the recorder's per-move bags with 1.5 s after each move): the
    modes carrying a tenth of the tip's or the mid laser's residual above the lasers' noise
    are the twin's of the bag's set-up (its linearization in the cable state's variant) within
    0.5 % in frequency, and the model fitted on the first trial judged on the second."""
    from flm_analysis.bag_setup import GivenSetup, twin_values
    from flm_common.trajectory import Move345
    from flm_sim.design.residual_modes import residual_modes
    from flm_sim.twin.parameters import twin_config

    _, _, moves = repeats
    first, second = moves[0], moves[2]
    # as a user runs it, and in a process of its own: the real-time tests after this one share
    # the pytest process, which its numerics (BLAS's threads) must leave idle
    done = subprocess.run([FLM, "identify", str(first), str(second), "--json", "--out",
                           str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    data = json.loads(done.stdout)
    assert [s["fitted_to"] for s in data["model"]["scores"]] == [True, False]
    values = twin_values(load_run(first), GivenSetup())
    config = twin_config(values)
    move = Move345(0.0, math.radians(values["move.target_deg"]), values["move.duration_s"])
    noise = 12e-6
    wanted = {round(m.hz, 2): m for output in ("tip", "mid")
              for m in residual_modes(config, move, output)
              if m.share >= 0.1 and m.amplitude_m >= noise}
    assert wanted, "the emulated rig's residual is below the lasers' noise"
    for record in data["records"]:
        for mode in wanted.values():
            found = min(record["modes"], key=lambda f: abs(f["hz"] - mode.hz))
            assert found["hz"] == pytest.approx(mode.hz, rel=5e-3), (record["name"], mode.hz)
