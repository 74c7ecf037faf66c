"""`flm compare --against-twin`: each recorded run next to the twin running the same move.

The twin's parameters come from the bag's stored configuration: the twin's own parameters
(``node.twin``) when the bag was recorded from the twin, else the rig's ``run.cable_pairs`` and
``run.payload_kg`` on the given preset. The move is the run's: its hub rotation (from
joint_states, else 45 deg) in the trigger's rising-to-falling time."""

from __future__ import annotations

import json
import math
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from flm_common.bag_reader import BagError

from flm_analysis.run_metrics import Run, load_run

__all__ = ["MOVE_AT_S", "twin_runs", "twin_values"]

MOVE_AT_S = 0.5


def twin_values(run: Run, preset: str) -> dict[str, Any]:
    from flm_sim.twin_parameters import BY_NAME

    config = run.config
    if "node.twin" in config:
        stored = json.loads(config["node.twin"])
        values = {k: v for k, v in stored.items() if k in BY_NAME}
    else:
        values = {"preset": preset}
        if "run.cable_pairs" in config:
            values["cable_pairs"] = int(float(config["run.cable_pairs"]))
        if "run.payload_kg" in config:
            values["payload_kg"] = float(config["run.payload_kg"])
    for key in ("speed", "startup_delay_s", "autostart_move_at_s", "stop_after_s"):
        values.pop(key, None)
    if len(run.hub_angle) > 1:
        start = float(np.interp(0.0, run.hub_t, run.hub_angle))
        end = float(np.interp(run.move_s, run.hub_t, run.hub_angle))
        values["move.target_deg"] = round(math.degrees(end - start), 3)
    else:
        values.setdefault("move.target_deg", 45.0)
    values["move.duration_s"] = round(run.move_s, 3)
    return values


def twin_runs(runs: Sequence[Run], folder: Path, preset: str) -> list[Run]:
    from flm_sim.config import ConfigError
    from flm_sim.twin_bag import write_scenario

    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    out = []
    for run in runs:
        values = twin_values(run, preset)
        path = folder / f"twin_{run.name}"
        t_end = MOVE_AT_S + max(float(run.t["tip"][-1]), run.move_s + 0.5)
        try:
            write_scenario(path, values, t_end, MOVE_AT_S)
        except (ConfigError, ValueError) as exc:
            raise BagError(f"{run.name}: the twin cannot run this bag's move: {exc}") from exc
        twin = load_run(path)
        twin.name = f"twin({run.name})"
        out.append(twin)
    return out
