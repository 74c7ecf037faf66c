"""The rig set-up a bag was recorded with (flm_common.rig_setup), from what the bag stores, and
the one the user gives for bags that store none. Where a bag says it, in this order:

- ``setup``: the set-up file the recorder was given (``flm bringup rig --setup FILE``), or the
  one the twin wrote of itself (its bags, ``flm simulate --bag``);
- ``node.twin``: the twin node's parameters (a twin bringup's recorder stores them);
- ``run.cable_pairs`` and ``run.payload_kg``: the recorder's run parameters (older bags).

No set-up is ever assumed: a bag that says nothing, with nothing given, gets a one-line
refusal naming what is missing and how to give it. No rclpy."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import yaml

from flm_analysis.run_metrics import hub_rotation_deg
from flm_common.bag.moves import Run
from flm_common.bag.reader import BagError
from flm_common.rig_setup import (
    CUSTOM_DATA_KEY,
    REQUIRED,
    RigSetup,
    SetupError,
    load_setup,
    parse_setup,
)

__all__ = ["GivenSetup", "bag_setup", "run_setup", "twin_values"]


@dataclass(frozen=True)
class GivenSetup:
    """What the user gives on the command line: a set-up file and/or single fields, which take
    the place of the bag's."""

    file: Path | None = None
    cable_pairs: int | None = None
    payload_kg: float | None = None
    preset: str | None = None

    def any(self) -> bool:
        """Whether any set-up option was given."""
        return self.file is not None or self.cable_pairs is not None \
            or self.payload_kg is not None


def bag_setup(config: Mapping[str, str], where: str) -> tuple[RigSetup | None, str]:
    """The set-up ``config`` (a bag's custom_data) says, and which key says it ("" : none).
    BagError: a stored set-up that cannot be used."""
    try:
        if CUSTOM_DATA_KEY in config:
            return parse_setup(yaml.safe_load(config[CUSTOM_DATA_KEY]),
                               f"{where}: its stored set-up"), CUSTOM_DATA_KEY
        if "node.twin" in config:
            from flm_sim.twin.parameters import BY_NAME, twin_config
            from flm_sim.twin.setup import setup_of_config

            values = {k: v for k, v in json.loads(config["node.twin"]).items() if k in BY_NAME}
            return setup_of_config(twin_config(values), str(values.get("preset", "nominal")),
                                   "the twin"), "node.twin"
        run = {key: float(config[f"run.{key}"]) for key in REQUIRED if f"run.{key}" in config}
        if run:
            return parse_setup(run, f"{where}: its run.* parameters"), "run.*"
    except SetupError as exc:
        raise BagError(str(exc)) from exc
    except (ValueError, TypeError, yaml.YAMLError) as exc:
        raise BagError(f"{where}: its stored set-up cannot be read ({exc})") from exc
    return None, ""


def run_setup(config: Mapping[str, str], where: str, given: GivenSetup) -> RigSetup:
    """The set-up of a run: the user's where given, else the bag's. BagError (one line): none
    known, or not enough of one."""
    stored, _ = bag_setup(config, where)
    fields: dict[str, Any] = {}
    try:
        if given.file is not None:
            fields = asdict(load_setup(given.file))
        elif stored is not None:
            fields = asdict(stored)
    except SetupError as exc:
        raise BagError(str(exc)) from exc
    if given.cable_pairs is not None:
        fields["cable_pairs"] = given.cable_pairs
    if given.payload_kg is not None:
        fields["payload_kg"] = given.payload_kg
    if given.preset is not None and given.file is None and stored is None:
        fields["preset"] = given.preset
    missing = [k for k in REQUIRED if fields.get(k) is None]
    if missing:
        said = f"does not say {' or '.join(missing)}" if len(missing) < len(REQUIRED) else \
            "says nothing of how the rig was set up"
        raise BagError(f"{where}: the bag {said}, and the twin would be a guess: give "
                       "--setup FILE (docs/setup.md), or --pairs N and --payload KG")
    try:
        return parse_setup(fields, f"{where}: the set-up")
    except SetupError as exc:
        raise BagError(str(exc)) from exc


def twin_values(run: Run, given: GivenSetup) -> dict[str, Any]:
    """The twin node's parameters for ``run``'s set-up and move. BagError: no set-up known."""
    from flm_sim.twin.parameters import BY_NAME
    from flm_sim.twin.setup import twin_values as setup_values

    config = run.config
    if "node.twin" in config and not given.any():
        stored = json.loads(config["node.twin"])
        values = {k: v for k, v in stored.items() if k in BY_NAME}
    else:
        values = setup_values(run_setup(config, run.name, given))
    for key in ("speed", "startup_delay_s", "autostart_move_at_s", "stop_after_s"):
        values.pop(key, None)
    rotation = hub_rotation_deg(run)
    if math.isfinite(rotation):
        values["move.target_deg"] = round(rotation, 3)
    else:
        values.setdefault("move.target_deg", 45.0)
    values["move.duration_s"] = round(run.move_s, 3)
    return values
