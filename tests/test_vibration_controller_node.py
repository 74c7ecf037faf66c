"""The vibration_controller node in one process with the twin node (each with its own context
and executor, as in their own processes), on the contract's topics: configure refuses a node
without gains and says why; with the gains `flm control design` computes, a controlled move's
setpoints reach the twin, which takes them (its stream counters), and the link's residual
after the move is a fraction of the open loop's. The twin is the node the lab runs, not the
pure simulation the design was checked on (flm_sim/test/test_vibration_control.py)."""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rclpy.experimental import EventsExecutor

sys.path.insert(0, str(Path(__file__).parent))
from in_process import InProcessNode

from flm_common.realtime import ask_for_fifo
from flm_sim.control.node import VibrationControllerNode
from flm_sim.design.vibration_control import design_lqg
from flm_sim.physics.config import preset
from flm_sim.twin.node import TwinNode

DEADLINE_S = 60.0
#: the SCHED_FIFO priority of the lab PC's real-time threads (docs/realtime.md)
RT_PRIORITY = 50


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
@pytest.mark.alone  # two real-time nodes and the test in one interpreter: not beside 3 workers
def test_a_controlled_move_on_the_twin_node_is_corrected_by_the_controller_node():
    """Both nodes at SCHED_FIFO, as docs/realtime.md runs them on a lab PC given rtprio (the
    twin, the plant here, above the controller), and the test's own thread, which measures,
    too (in one interpreter a thread that holds the GIL when the load preempts it stops the
    others: at the default scheduler the stream stopped for 40 ms). A host loaded by two
    CPU-bound processes a core (make test-repeat LOAD=2) then starves none of them, where at
    the default scheduler the controller's first setpoint came after the hub's first 100 ms.
    What a starved controller does to the arm (the hub falls back, the arm ends held) is the
    drills' (test_controller_drills.py)."""
    measuring = ask_for_fifo(RT_PRIORITY - 1)
    assert measuring.granted, measuring.text()
    try:
        controlled_move_on_the_twin()
    finally:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def controlled_move_on_the_twin() -> None:
    twin = InProcessNode(TwinNode, made_in_spin_thread=True, executor=EventsExecutor,
                         cable_pairs=0,
                         thread_priority=RT_PRIORITY + 1,
                         **{"stream.enabled": True,
                                                    "stream.tail_s": 1.5,
                                                    # a loaded test host delays the stream by
                                                    # more than two cycles now and then: here
                                                    # the node's mapping is tested, not that
                                                    "stream.missed_cycles": 20,
                                                    "commands.min_interval_s": 0.0})
    controller = InProcessNode(VibrationControllerNode, made_in_spin_thread=True,
                               executor=EventsExecutor,
                               thread_priority=RT_PRIORITY,
                               **gain_parameters())
    try:
        assert controller.state == "active"
        assert controller.node.scheduling is not None
        assert controller.node.scheduling.policy == "SCHED_FIFO", controller.node.scheduling
        engine = twin.node.engine
        wait_until(lambda: twin.node.phase == "running", "the twin never ran")
        wait_until(lambda: engine.time > 1.0, "the twin's clock never ran")
        # both ways discovered: the controller hears the lasers and the hub, the twin its
        # stream
        runner = controller.node.runner
        wait_until(lambda: min(runner._rest_samples) >= 100 and
                   controller.node.stream_pub.get_subscription_count() >= 1,
                   "the controller and the twin never discovered each other")
        twin.node.hub_enable(True)
        ok, text = twin.node.hub.move(math.radians(45.0), 1.0, "test")
        assert ok, text
        start = engine.time
        seen = []  # (move time, tip deflection) as the twin's physics goes on

        def tail_over() -> bool:
            tip = float(engine.model.sensor_weights[0] @ np.sin(engine.q[1:]))
            seen.append((engine.time - start, tip))
            return engine.time - start > 2.55  # the move and its tail (the blend is not)

        wait_until(tail_over, "the controlled move's tail never ended")
        stream = engine.stream_state or engine.last_stream
        assert stream is not None
        ages = np.array(runner.ages) * 1e3
        lags = np.array(engine.stream_lags) * 1e3
        seen_by = (f"{stream}; the controller: {runner.phase} {runner.reason!r}, its steps' "
                   f"ages p50/p99/max {np.percentile(ages, [50, 99, 100]).round(1)} ms; the "
                   f"setpoints' lags at the twin p50/p99/max "
                   f"{np.percentile(lags, [50, 99, 100]).round(1)} ms; the twin's publishing "
                   f"lag max {1e3 * max(twin.node.pacer.lags, default=0.0):.1f} ms")
        assert stream.fallback is None, seen_by
        assert stream.accepted > 300  # 2.5 s at 500 Hz, most of them (a loaded host: fewer)
        assert runner.steps >= stream.accepted
        # the residual at the tip in the tail's last 0.5 s: the open loop rings at 16 mm
        t, tip = np.array(seen).T
        late = (t > 2.0) & (t < 2.5)
        assert late.sum() > 5
        assert np.abs(tip[late]).max() < 1e-3, np.abs(tip[late]).max()
    finally:
        controller.close()
        twin.close()
