"""How the rig is set up for a run: what the person at the bench knows and the software cannot
see (how many cable pairs are mounted, the payload, where the second pair is, the pretension if
measured, the link's and cables' material if not the preset's, a note). A YAML file of flat
keys (docs/setup.md):

    cable_pairs: 1
    payload_kg: 0.18
    note: new cables, pretension by hand

``flm bringup rig --setup FILE`` (launch: ``setup:=FILE``) gives it to the recorder, which
stores it with every bag (custom_data ``setup``, this module's YAML); ``flm info`` shows it and
``flm compare --against-twin`` builds the twin from it. No rclpy."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import yaml

from flm_common.errors import ParameterError

__all__ = ["CUSTOM_DATA_KEY", "REQUIRED", "RigSetup", "SetupError", "load_setup", "parse_setup"]

#: the bag's custom_data key holding the set-up (YAML)
CUSTOM_DATA_KEY = "setup"
#: what a set-up must say: without these the twin of a run is a guess
REQUIRED = ("cable_pairs", "payload_kg")


class SetupError(ParameterError):
    """A set-up file that cannot be used: the message names the file and the key."""


@dataclass(frozen=True)
class RigSetup:
    """The rig's set-up that goes with every bag: cable pairs, payload, the second pair's place, the
    anchors' offset, pretension."""

    cable_pairs: int  # pairs mounted: 0, 1 or 2
    payload_kg: float  # at the tip [kg]
    second_pair_x_m: float | None = None  # the second pair's attachment along the link [m]
    anchor_offset_m: float | None = None  # the hub anchors off the shaft axis [m]
    pretension_n: float | None = None  # per cable, if measured [N]
    preset: str = "nominal"  # the twin preset whose link and cables these are
    link_youngs_modulus_pa: float | None = None  # if not the preset's [Pa]
    link_density_kg_m3: float | None = None
    cable_youngs_modulus_pa: float | None = None
    link_damping_ratio: float | None = None  # the first mode's, if measured (flm calibrate)
    note: str = ""

    def to_yaml(self) -> str:
        """The canonical text: the keys in this order, the unknown ones left out."""
        values = {k: v for k, v in asdict(self).items() if v is not None and v != ""}
        return str(yaml.safe_dump(values, sort_keys=False))

    def describe(self) -> str:
        """One line for a person: what is mounted."""
        parts = [f"{self.cable_pairs} cable pair(s)", f"payload {self.payload_kg:g} kg"]
        if self.second_pair_x_m is not None:
            parts.append(f"second pair at {self.second_pair_x_m:g} m")
        if self.pretension_n is not None:
            parts.append(f"pretension {self.pretension_n:g} N")
        if self.link_damping_ratio is not None:
            parts.append(f"damping ratio {self.link_damping_ratio:g}")
        parts.append(f"preset {self.preset}")
        return ", ".join(parts) + (f" ({self.note})" if self.note else "")


_BOUNDS: dict[str, tuple[float, float]] = {
    "payload_kg": (0.0, 10.0), "second_pair_x_m": (0.0, 1.0), "anchor_offset_m": (0.0, 0.5),
    "pretension_n": (0.0, 1e4), "link_youngs_modulus_pa": (1e6, 1e13),
    "link_density_kg_m3": (1.0, 1e5), "cable_youngs_modulus_pa": (1e6, 1e13),
    "link_damping_ratio": (0.0, 1.0)}


def parse_setup(data: Any, where: str) -> RigSetup:
    """A set-up from its YAML mapping; SetupError names ``where`` and what is wrong."""
    if not isinstance(data, dict):
        raise SetupError(f"{where}: a set-up is a mapping of keys (cable_pairs, payload_kg, "
                         f"...), got {type(data).__name__}")
    known = [f.name for f in fields(RigSetup)]
    unknown = sorted(set(map(str, data)) - set(known))
    if unknown:
        raise SetupError(f"{where}: unknown key(s) {unknown}; a set-up has {known}")
    missing = [k for k in REQUIRED if data.get(k) is None]
    if missing:
        raise SetupError(f"{where}: says nothing of {missing} (both are needed)")
    values: dict[str, Any] = {}
    for key, value in data.items():
        if value is None:
            continue
        if key in ("preset", "note"):
            values[key] = str(value)
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SetupError(f"{where}: {key} must be a number, got {value!r}")
        if key == "cable_pairs":
            if value not in (0, 1, 2):
                raise SetupError(f"{where}: cable_pairs must be 0, 1 or 2, got {value!r}")
            values[key] = int(value)
            continue
        low, high = _BOUNDS[key]
        if not (math.isfinite(value) and low <= value <= high):
            raise SetupError(f"{where}: {key} must lie in [{low:g}, {high:g}], got {value!r}")
        values[key] = float(value)
    setup = RigSetup(**values)
    if setup.cable_pairs == 2 and setup.second_pair_x_m is None:
        raise SetupError(f"{where}: with 2 cable pairs, say where the second is "
                         "(second_pair_x_m)")
    return setup


def load_setup(path: str | Path) -> RigSetup:
    """A set-up file; SetupError (one line) when it cannot be read or used."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise SetupError(f"set-up file {path}: {exc.strerror or exc}") from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise SetupError(f"set-up file {path}: not YAML ({exc})".replace("\n", " ")) from exc
    return parse_setup(data, f"set-up file {path}")
