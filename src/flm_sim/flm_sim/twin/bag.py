"""`flm simulate --bag`: the twin's scenario written straight to a rosbag2 bag, faster than real
time, with exactly the messages the live node publishes (same core, same serialized bytes from
flm_sim.twin.messages), stamped on the simulation clock from a stated epoch (by default the
wall time at the run's start, in whole milliseconds: never ROS's unset time 0, and on the time
line of the rig's bags; written in the bag's custom data as ``epoch_ns`` and
``started_utc``, as the recorder writes the latter), under the fully qualified names
the bringup's twin publishes (``/flm/laser/tip``: ``namespace``), through flm_common.bag.writer
(MCAP or sqlite3)."""

from __future__ import annotations

import datetime
import json
import math
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from flm_common import contract
from flm_common.bag.frames import HubFrames, description_cdr, static_frames_cdr
from flm_common.bag.writer import STORAGES, BagWriter, absolute_namespace, qualified
from flm_common.message_templates import stream_message
from flm_common.move_validation import shaper_from_parameters
from flm_common.rig_setup import CUSTOM_DATA_KEY
from flm_common.setpoint_stream import StreamedSetpoint
from flm_common.stamps import run_epoch_ns
from flm_common.trajectory import Move345
from flm_sim.control.lqg_step import LqgGains
from flm_sim.design.closed_loop import ClosedLoopRun, run_move
from flm_sim.design.residual_modes import shaper_modes
from flm_sim.physics.chain import ChainModel
from flm_sim.physics.config import TwinConfig
from flm_sim.twin.core import Chunk, TwinEngine
from flm_sim.twin.messages import (
    Stamped,
    chunk_messages,
    initial_messages,
    result_message,
)
from flm_sim.twin.parameters import check, twin_config, twin_settings
from flm_sim.twin.setup import setup_of_config

__all__ = ["BAG_CHUNK_STEPS", "EPOCH_KEY", "bag_topics", "write_closed_loop", "write_scenario"]

#: DAQ steps per advance: larger than the live node's, which gives the same run
BAG_CHUNK_STEPS = 500


#: the bag's custom-data key of the run's epoch: the wall time [ns] at simulated time 0
EPOCH_KEY = "epoch_ns"


def bag_topics() -> list[contract.TopicSpec]:
    """What the bag holds: everything the live twin publishes but /diagnostics (about the
    process, not the rig), hub/result (a batch run answers no requests) and /clock, and what
    robot_state_publisher would beside it (the description and the frames, for a viewer's 3D
    panel)."""
    skip = {contract.TOPIC_DIAGNOSTICS.name, contract.TOPIC_CLOCK.name,
            contract.TOPIC_HUB_TRAJECTORY.name, contract.TOPIC_HUB_RESULT.name}
    return [*(t for t in contract.TOPICS if t.name not in skip), *contract.VIEW_TOPICS]


def write_scenario(path: Path, values: Mapping[str, Any], t_end: float, move_at: float,
                   storage: str = "mcap", custom_data: Mapping[str, str] | None = None,
                   namespace: str = contract.NAMESPACE,
                   epoch_ns: int | None = None) -> dict[str, Any]:
    """Run the twin from rest, command the move of ``move.*`` at ``move_at`` [s] (negative:
    none) and record until ``t_end`` [s]. Simulated time t is stamped (and logged) at
    ``epoch_ns`` + t (default: flm_common.stamps.run_epoch_ns). Returns the message count of
    each topic (``messages``), the wall time, the real-time factor and the epoch. The bag's
    custom_data holds the twin's parameters (``node.twin``, JSON), the ``namespace``, the
    epoch (``epoch_ns``, ``started_utc``) and ``custom_data``."""
    if not (math.isfinite(t_end) and t_end > 0.0):
        raise ValueError(f"the bag's duration must be > 0 s, got {t_end}")
    if storage not in STORAGES:
        raise ValueError(f"storage must be one of {STORAGES}, got {storage!r}")
    config = twin_config(values)
    engine = TwinEngine(config, twin_settings(values, config))
    target = math.radians(float(values.get("move.target_deg", 45.0)))
    duration = float(values.get("move.duration_s", 1.0))
    # the move of hub/move, shaped as the twin node shapes it
    shaper = shaper_from_parameters(
        str(values.get("move.shaper", "none")), float(values.get("move.shaper_hz", 0.0)),
        float(values.get("move.shaper_zeta", 0.0)),
        lambda: shaper_modes(config, Move345(0.0, target, duration)),
        list(values.get("move.shaper_more_hz", ())), list(values.get("move.shaper_more_zeta", ())))
    epoch = run_epoch_ns() if epoch_ns is None else int(epoch_ns)
    if epoch <= 0:
        raise ValueError(f"the run's epoch must be > 0 ns (0 is ROS's unset time), got {epoch}")
    specs = bag_topics()
    index = {spec.name: i for i, spec in enumerate(specs)}
    counts = dict.fromkeys(index, 0)
    wall = time.perf_counter()
    hub_frames = HubFrames()
    joint_states, tf = contract.TOPIC_JOINT_STATES.name, contract.TOPIC_TF.name

    def run(write: Callable[[list[tuple[int, int, bytes]]], None]) -> None:
        def emit(items: list[Stamped]) -> None:
            rows = []
            for t, topic, data in items:
                log_ns = epoch + round(t * 1e9)
                rows.append((log_ns, index[topic], data))
                counts[topic] += 1
                if topic == joint_states and (frame := hub_frames.offer(log_ns, data)):
                    rows.append((log_ns, index[tf], frame))
                    counts[tf] += 1
            write(rows)

        emit([(0.0, contract.TOPIC_ROBOT_DESCRIPTION.name, description_cdr()),
              (0.0, contract.TOPIC_TF_STATIC.name, static_frames_cdr(epoch)),
              *initial_messages()])
        steps_total = math.floor(t_end / engine.dt + 1e-9)
        move_step = round(move_at / engine.dt) if move_at >= 0.0 else -1
        while engine.step < steps_total:
            if engine.step == move_step:
                engine.enable(True)  # the scripted move arms the twin, as autostart does
                engine.command_move(target, duration, shaper)
            stop = steps_total if move_step <= engine.step else move_step
            n = min(BAG_CHUNK_STEPS, stop - engine.step)
            emit(chunk_messages(engine.advance(n), epoch, engine.model.cable_names))

    # the set-up the twin runs, as a rig's bag carries the bench's (flm_common.rig_setup)
    setup = setup_of_config(config, str(check(values)["preset"]), "the twin")
    recorded = {"node.twin": json.dumps(check(values), sort_keys=True),
                "namespace": absolute_namespace(namespace), CUSTOM_DATA_KEY: setup.to_yaml(),
                EPOCH_KEY: str(epoch),
                "started_utc": datetime.datetime.fromtimestamp(epoch / 1e9,
                                                               datetime.UTC).isoformat(),
                **(custom_data or {})}
    with BagWriter(path, [(spec, qualified(spec.name, namespace)) for spec in specs], storage,
                   recorded) as bag:
        run(bag.write_many)
    wall = time.perf_counter() - wall
    return {"messages": {k: v for k, v in counts.items() if v},
            "real_time_factor": t_end / wall, "wall_s": wall, "epoch_ns": epoch}


def write_closed_loop(path: Path, config: TwinConfig, preset_name: str, gains: LqgGains | None,
                      move: Move345, custom_data: Mapping[str, str] | None = None,
                      namespace: str = contract.NAMESPACE, lead_s: float = 0.5,
                      **run: Any) -> ClosedLoopRun:
    """flm_sim.design.closed_loop.run_move written as a bag, as the live twin and its
    controller would have been recorded: the twin's topics and the controller's
    hub/setpoint_stream, stamped from the run's epoch, with the twin's set-up (so that flm
    compare and flm info read it as any other). ``run``: run_move's options."""
    specs = [*bag_topics(), contract.TOPIC_HUB_RESULT]
    index = {spec.name: i for i, spec in enumerate(specs)}
    epoch = run_epoch_ns()
    hub_frames = HubFrames()
    joint_states, tf = contract.TOPIC_JOINT_STATES.name, contract.TOPIC_TF.name
    cable_names = ChainModel(config).cable_names
    setup = setup_of_config(config, preset_name, "the twin")
    recorded = {"namespace": absolute_namespace(namespace), CUSTOM_DATA_KEY: setup.to_yaml(),
                EPOCH_KEY: str(epoch),
                "started_utc": datetime.datetime.fromtimestamp(epoch / 1e9,
                                                               datetime.UTC).isoformat(),
                **(custom_data or {})}
    with BagWriter(path, [(spec, qualified(spec.name, namespace)) for spec in specs], "mcap",
                   recorded) as bag:
        def emit(items: list[Stamped]) -> None:
            rows = []
            for t, topic, data in items:
                log_ns = epoch + round(t * 1e9)
                rows.append((log_ns, index[topic], data))
                if topic == joint_states and (frame := hub_frames.offer(log_ns, data)):
                    rows.append((log_ns, index[tf], frame))
            bag.write_many(rows)

        emit([(0.0, contract.TOPIC_ROBOT_DESCRIPTION.name, description_cdr()),
              (0.0, contract.TOPIC_TF_STATIC.name, static_frames_cdr(epoch)),
              *initial_messages()])
        t0 = [0.0]

        def on_step(chunk: Chunk, sent: list[StreamedSetpoint]) -> None:
            items = chunk_messages(chunk, epoch, cable_names)
            if chunk.moving and chunk.moving[0][1]:
                t0[0] = chunk.moving[0][0]
            for setpoint in sent:
                at = t0[0] + setpoint.move_time
                items.append((at, contract.TOPIC_HUB_SETPOINT_STREAM.name,
                              stream_message(epoch + round(at * 1e9), setpoint)))
            emit(sorted(items, key=lambda item: item[0]))

        result = run_move(config, gains, move, on_step=on_step, lead_s=lead_s, **run)
        if result.fallback:
            end = (t0[0] + result.t[-1]) if len(result.t) else 0.0
            emit([(end, contract.TOPIC_HUB_RESULT.name, result_message(
                epoch + round(end * 1e9), contract.TOPIC_HUB_SETPOINT_STREAM.name,
                f"controller fallback at {result.fallback_at_s:.3f} s: {result.fallback}"))])
    return result
