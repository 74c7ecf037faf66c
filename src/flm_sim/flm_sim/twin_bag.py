"""`flm simulate --bag`: the twin's scenario written straight to a rosbag2 bag, faster than real
time, with exactly the messages the live node publishes (same core, same serialized bytes from
flm_sim.twin_messages), stamped on the simulation clock from 0, under the fully qualified names
the bringup's twin publishes (``/flm/laser/tip``: ``namespace``), through flm_common.bag_writer
(MCAP or sqlite3)."""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from flm_common.bag_writer import STORAGES, BagWriter, absolute_namespace, qualified
from flm_common.move_validation import shaper_from_parameters
from flm_common.rig_setup import CUSTOM_DATA_KEY

from flm_common import contract
from flm_sim.modes import first_mode
from flm_sim.setup_twin import setup_of_config
from flm_sim.twin_core import TwinEngine
from flm_sim.twin_messages import Stamped, chunk_messages, initial_messages
from flm_sim.twin_parameters import check, twin_config, twin_settings

__all__ = ["BAG_CHUNK_STEPS", "bag_topics", "write_scenario"]

#: DAQ steps per advance: larger than the live node's, which gives the same run
BAG_CHUNK_STEPS = 500


def bag_topics() -> list[contract.TopicSpec]:
    """What the bag holds: everything the live twin publishes but /diagnostics (about the
    process, not the rig) and /clock."""
    skip = {contract.TOPIC_DIAGNOSTICS.name, contract.TOPIC_CLOCK.name,
            contract.TOPIC_HUB_TRAJECTORY.name}
    return [t for t in contract.TOPICS if t.name not in skip]


def write_scenario(path: Path, values: Mapping[str, Any], t_end: float, move_at: float,
                   storage: str = "mcap", custom_data: Mapping[str, str] | None = None,
                   namespace: str = contract.NAMESPACE) -> dict[str, Any]:
    """Run the twin from rest, command the move of ``move.*`` at ``move_at`` [s] (negative:
    none) and record until ``t_end`` [s]. Returns the message count of each topic
    (``messages``), the wall time and the real-time factor. The bag's custom_data holds the
    twin's parameters (``node.twin``, JSON), the ``namespace`` and ``custom_data``."""
    if not (math.isfinite(t_end) and t_end > 0.0):
        raise ValueError(f"the bag's duration must be > 0 s, got {t_end}")
    if storage not in STORAGES:
        raise ValueError(f"storage must be one of {STORAGES}, got {storage!r}")
    config = twin_config(values)
    engine = TwinEngine(config, twin_settings(values, config))
    target = math.radians(float(values.get("move.target_deg", 45.0)))
    duration = float(values.get("move.duration_s", 1.0))
    # the move of hub/move, shaped as the twin node shapes it
    shaper = shaper_from_parameters(str(values.get("move.shaper", "none")),
                                    float(values.get("move.shaper_hz", 0.0)),
                                    float(values.get("move.shaper_zeta", 0.0)),
                                    lambda: first_mode(config))
    specs = bag_topics()
    index = {spec.name: i for i, spec in enumerate(specs)}
    counts = dict.fromkeys(index, 0)
    wall = time.perf_counter()

    def run(write: Callable[[list[tuple[int, int, bytes]]], None]) -> None:
        def emit(items: list[Stamped]) -> None:
            write([(round(t * 1e9), index[topic], data) for t, topic, data in items])
            for _, topic, _ in items:
                counts[topic] += 1

        emit(initial_messages())
        steps_total = math.floor(t_end / engine.dt + 1e-9)
        move_step = round(move_at / engine.dt) if move_at >= 0.0 else -1
        while engine.step < steps_total:
            if engine.step == move_step:
                engine.enable(True)  # the scripted move arms the twin, as autostart does
                engine.command_move(target, duration, shaper)
            stop = steps_total if move_step <= engine.step else move_step
            n = min(BAG_CHUNK_STEPS, stop - engine.step)
            emit(chunk_messages(engine.advance(n), 0, engine.model.cable_names))

    # the set-up the twin runs, as a rig's bag carries the bench's (flm_common.rig_setup)
    setup = setup_of_config(config, str(check(values)["preset"]), "the twin")
    recorded = {"node.twin": json.dumps(check(values), sort_keys=True),
                "namespace": absolute_namespace(namespace), CUSTOM_DATA_KEY: setup.to_yaml(),
                **(custom_data or {})}
    with BagWriter(path, [(spec, qualified(spec.name, namespace)) for spec in specs], storage,
                   recorded) as bag:
        run(bag.write_many)
    wall = time.perf_counter() - wall
    return {"messages": {k: v for k, v in counts.items() if v},
            "real_time_factor": t_end / wall, "wall_s": wall}
