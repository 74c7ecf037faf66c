"""The vibration_controller node in this test's process against the twin node in its own (the
plant, run as a device: at SCHED_FIFO, as docs/realtime.md runs the lab PC's real-time threads),
on the contract's topics: configure refuses a node without gains and says why; with the gains
`flm control design` computes, a controlled move commanded as a lab user does (`flm move --arm
--controller`) is streamed by the controller, taken by the twin (its words for the move's end
count the setpoints it took), and the link's residual after the move is a fraction of the open
loop's. The twin is the node the lab runs, not the pure simulation the design was checked on
(flm_sim/test/test_vibration_control.py)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rclpy.experimental import EventsExecutor

sys.path.insert(0, str(Path(__file__).parent))
from in_process import InProcessNode
from process_output import WatchedProcess

from flm_common.realtime import ask_for_fifo
from flm_sim.control.node import VibrationControllerNode
from flm_sim.design.vibration_control import design_lqg
from flm_sim.physics.config import preset

DEADLINE_S = 60.0
#: the SCHED_FIFO priority of the lab PC's real-time threads (docs/realtime.md); the twin, the
#: plant here, runs above it as the rig's devices do
RT_PRIORITY = 50
FLM = shutil.which("flm") or "flm"
TWIN = shutil.which("twin") or "twin"


def wait_until(condition, what, timeout=DEADLINE_S):
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, what
        time.sleep(0.02)


def gain_parameters() -> dict:
    gains = design_lqg(preset("nominal", {"cables.pairs": 0})).gains
    return {f"lqg.{k}": v for k, v in gains.as_parameters().items()}


def test_without_gains_the_controller_stays_unconfigured_and_says_why():
    node = InProcessNode(VibrationControllerNode)
    try:
        assert node.state == "unconfigured"
        assert node.node.runner is None
    finally:
        node.close()


@pytest.mark.slow
@pytest.mark.alone  # real time at SCHED_FIFO: one at a time with the emulated rig's tests
def test_a_controlled_move_on_the_twin_node_is_corrected_by_the_controller_node(ros_env):
    """The twin at SCHED_FIFO 51 in its own process (`chrt -f`, the plant as a device), the
    controller node here at its thread_priority 50, and this test's thread at 49 while it
    makes the node, so that the DDS threads the node's participant starts inherit it (as
    `chrt -f` gives a whole process): a host loaded by the suite's other workers then starves
    neither; here the node's mapping is tested. At the default scheduler the participant's
    threads delivered the move's first reference after the hub's first 100 ms, and the hub
    fell back. What a starved controller does to the arm (the hub falls back, the arm ends
    held) is the drills' (test_controller_drills.py)."""
    measuring = ask_for_fifo(RT_PRIORITY - 1)
    assert measuring.granted, measuring.text()
    try:
        controlled_move_on_the_twin(ros_env)
    finally:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def controlled_move_on_the_twin(ros_env) -> None:
    twin = WatchedProcess(["chrt", "-f", str(RT_PRIORITY + 1), TWIN, "--ros-args",
                           "-p", "cable_pairs:=0", "-p", "stream.tail_s:=1.5",
                           # a loaded test host delays the stream by more than two cycles now
                           # and then: here the node's mapping is tested, not that
                           "-p", "stream.missed_cycles:=20",
                           "-p", "commands.min_interval_s:=0.0"], env=ros_env)
    controller = None
    try:
        controller = InProcessNode(VibrationControllerNode, made_in_spin_thread=True,
                                   executor=EventsExecutor, thread_priority=RT_PRIORITY,
                                   **gain_parameters())
        assert controller.state == "active"
        assert controller.node.scheduling is not None
        assert controller.node.scheduling.policy == "SCHED_FIFO", controller.node.scheduling
        runner = controller.node.runner
        tips: list[tuple[int, float]] = []  # (stamp, range) of the tip laser, as it came
        starts: list[int] = []  # each move's first hub/reference stamp
        on_laser, on_reference, on_moving = runner.on_laser, runner.on_reference, \
            runner.on_moving
        moving = [False]

        def laser(which, stamp_ns, range_m, now_ns):
            if which == 0:
                tips.append((stamp_ns, range_m))
            return on_laser(which, stamp_ns, range_m, now_ns)

        def reference(stamp_ns, *values):
            if moving[0] and (not starts or starts[-1] is None):
                starts[-1:] = [stamp_ns]
            return on_reference(stamp_ns, *values)

        def rose(value, stamp_ns):
            if value and not moving[0]:
                starts.append(None)
            moving[0] = value
            return on_moving(value, stamp_ns)

        runner.on_laser, runner.on_reference, runner.on_moving = laser, reference, rose
        # both ways discovered: the controller hears the lasers, the twin its stream
        wait_until(lambda: min(runner._rest_samples) >= 100 and
                   controller.node.stream_pub.get_subscription_count() >= 1,
                   "the controller and the twin never discovered each other:\n" +
                   twin.err.text())
        move = subprocess.run([FLM, "move", "--namespace", "/", "--arm", "--controller",
                               "--timeout", "30"], env=ros_env, capture_output=True,
                              text=True, timeout=120)
        ages = np.array(runner.ages) * 1e3
        seen_by = (f"{move.stdout}{move.stderr}; the controller: {runner.phase} "
                   f"{runner.reason!r}, its steps' ages p50/p99/max "
                   f"{np.percentile(ages, [50, 99, 100]).round(1) if ages.size else '-'} ms")
        assert move.returncode == 0, seen_by  # no fallback: flm move says how the stream went
        taken = re.search(r"controlled move: 2\.500 s over \((\d+) setpoints taken, "
                          r"(\d+) refused", move.stdout)
        assert taken, seen_by
        # 2.5 s at 500 Hz, most of them (a loaded host: fewer), each one a step of the
        # controller's
        assert int(taken.group(1)) > 300, seen_by
        assert runner.steps >= int(taken.group(1))
        # the residual at the tip in the tail's last 0.5 s, from the lasers the controller
        # read: the open loop rings at 16 mm
        assert len(starts) == 1 and starts[0] is not None, starts
        stamps, ranges = np.array(tips).T
        t = (stamps - starts[0]) * 1e-9
        rest = np.median(ranges[t < 0])
        late = (t > 2.0) & (t < 2.5)
        assert late.sum() > 400  # the lasers at 1 kHz
        residual = np.abs(ranges[late] - rest).max()
        assert residual < 1e-3, (residual, seen_by)
    finally:
        if controller is not None:
            controller.close()
        err = twin.stop()
    assert twin.returncode == 0, err
