"""The twin's parameters: one typed, validated configuration, with presets from config/presets.yaml.

SI units throughout. Every value can be overridden by a dotted path (``cables.pairs=2``), which is
how the ``flm`` command line, the twin node's parameters and bag metadata address them.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from flm_common.resources import package_share
from flm_sim.errors import ConfigError

__all__ = ["CLAMP_POSITIONS", "DAMPING_MODES", "HUB_DRIVES", "INTEGRATORS", "CableConfig",
           "ConfigError", "DampingConfig", "HubConfig", "LinkConfig", "PayloadConfig",
           "SolverConfig", "TwinConfig", "from_dict", "load_presets", "preset", "preset_names",
           "presets_path"]

CLAMP_POSITIONS = ("hub", "tip")
DAMPING_MODES = ("ratio", "stiffness", "joint")
HUB_DRIVES = ("prescribed", "servo")
INTEGRATORS = ("gauss4", "midpoint")


def _check(ok: bool, message: str) -> None:
    if not ok:
        raise ConfigError(message)


def _positive(name: str, value: float) -> None:
    _check(math.isfinite(value) and value > 0.0, f"{name} must be finite and > 0, got {value}")


def _non_negative(name: str, value: float) -> None:
    _check(math.isfinite(value) and value >= 0.0, f"{name} must be finite and >= 0, got {value}")


@dataclass(frozen=True)
class LinkConfig:
    """The steel strip (Table 1): length, width, thickness [m], density [kg/m^3], E [Pa]."""

    length: float = 0.5
    width: float = 0.030
    thickness: float = 0.0015
    density: float = 7800.0
    youngs_modulus: float = 200e9
    segments: int = 20

    def __post_init__(self) -> None:
        for name in ("length", "width", "thickness", "density", "youngs_modulus"):
            _positive(f"link.{name}", getattr(self, name))
        _check(isinstance(self.segments, int) and 2 <= self.segments <= 200,
               f"link.segments must be an integer from 2 to 200, got {self.segments}")

    @property
    def area(self) -> float:
        """Cross-section area [m^2]."""
        return self.width * self.thickness

    @property
    def second_moment(self) -> float:
        """Second moment of area about the bending axis [m^4]."""
        return self.width * self.thickness**3 / 12.0

    @property
    def flexural_rigidity(self) -> float:
        """EI [N m^2]."""
        return self.youngs_modulus * self.second_moment

    @property
    def mass(self) -> float:
        """The link's mass [kg]."""
        return self.density * self.area * self.length


@dataclass(frozen=True)
class PayloadConfig:
    """Tip payload [kg] with optional rotary inertia [kg m^2]; the 0.150 kg clamp's place."""

    mass: float = 0.18
    rotary_inertia: float = 0.0
    clamp_mass: float = 0.150
    clamp_at: str = "hub"

    def __post_init__(self) -> None:
        _non_negative("payload.mass", self.mass)
        _non_negative("payload.rotary_inertia", self.rotary_inertia)
        _non_negative("payload.clamp_mass", self.clamp_mass)
        _check(self.clamp_at in CLAMP_POSITIONS,
               f"payload.clamp_at must be one of {CLAMP_POSITIONS}, got {self.clamp_at!r}")

    @property
    def tip_mass(self) -> float:
        """The mass at the tip, with the clamp when it is there [kg]."""
        return self.mass + (self.clamp_mass if self.clamp_at == "tip" else 0.0)


@dataclass(frozen=True)
class CableConfig:
    """0, 1 or 2 pairs of steel cables from the hub (anchors at +-anchor_offset on the hub's y
    axis) to the link at attach_x [m] (first pair: tip, second pair: attach_x[1])."""

    pairs: int = 1
    attach_x: tuple[float, ...] = (0.5, 0.3)
    anchor_offset: float = 0.070
    diameter: float = 0.8e-3
    youngs_modulus: float = 200e9
    pretension: float = 0.0
    damping: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "attach_x", tuple(float(x) for x in self.attach_x))
        _check(self.pairs in (0, 1, 2), f"cables.pairs must be 0, 1 or 2, got {self.pairs}")
        _check(len(self.attach_x) >= self.pairs,
               f"cables.attach_x needs {self.pairs} positions, got {list(self.attach_x)}")
        for x in self.attach_x:
            _positive("cables.attach_x", x)
        for name in ("anchor_offset", "diameter", "youngs_modulus"):
            _positive(f"cables.{name}", getattr(self, name))
        _non_negative("cables.pretension", self.pretension)
        _non_negative("cables.damping", self.damping)

    @property
    def area(self) -> float:
        """A cable's cross-section area [m^2]."""
        return math.pi * self.diameter**2 / 4.0


@dataclass(frozen=True)
class DampingConfig:
    """The link's internal damping, as joint dampers c_j:

    - ``ratio`` (default): a property of the link, whatever the mesh or the cables: the damping
      ratio of the first mode of the link without cables (hub clamped). The dampers are
      stiffness-proportional, c_j = beta K_j with beta = 2 ratio / omega_1 of that link, so that
      N = 10 or 80 decay alike and the cables (undamped springs) change the modal ratios as
      added stiffness does. The default 9.6e-4 is what the paper's 0.01 N m s/rad per joint
      gives at N = 20 (nominal steel).
    - ``stiffness``: c_j = beta K_j with beta [s] given.
    - ``joint``: a constant coefficient per joint [N m s/rad] (the paper's 0.01): its modal
      damping halves each time N doubles (kept to reproduce the paper's model)."""

    mode: str = "ratio"
    ratio: float = 9.6e-4
    joint_coefficient: float = 0.01
    beta: float = 0.0

    def __post_init__(self) -> None:
        _check(self.mode in DAMPING_MODES,
               f"damping.mode must be one of {DAMPING_MODES}, got {self.mode!r}")
        _check(math.isfinite(self.ratio) and 0.0 <= self.ratio < 1.0,
               f"damping.ratio must be from 0 to 1 (exclusive), got {self.ratio}")
        _non_negative("damping.joint_coefficient", self.joint_coefficient)
        _non_negative("damping.beta", self.beta)


@dataclass(frozen=True)
class HubConfig:
    """The hub: ``prescribed`` follows the 3-4-5 move exactly (the paper's driver constraint);
    ``servo`` adds the motor as a degree of freedom on a PD loop with rigid-body feed-forward."""

    drive: str = "prescribed"
    inertia: float = 1e-4
    servo_inertia: float = 1.0
    servo_bandwidth_hz: float = 40.0
    servo_damping_ratio: float = 1.0

    def __post_init__(self) -> None:
        _check(self.drive in HUB_DRIVES,
               f"hub.drive must be one of {HUB_DRIVES}, got {self.drive!r}")
        _non_negative("hub.inertia", self.inertia)
        _positive("hub.servo_inertia", self.servo_inertia)
        _positive("hub.servo_bandwidth_hz", self.servo_bandwidth_hz)
        _positive("hub.servo_damping_ratio", self.servo_damping_ratio)


@dataclass(frozen=True)
class SolverConfig:
    """Time step [s] and scheme of the integrator (see docs/physics.md for the choice)."""

    dt: float = 1e-3
    integrator: str = "gauss4"
    tolerance: float = 1e-11
    max_iterations: int = 30
    #: each step's end put back on its energy balance (the energy at its start plus the work
    #: done on the link over it): the chain's unresolved highest modes otherwise let a hard
    #: blow's energy walk by 1e-4 over 10 s through the cables' switching (docs/physics.md)
    energy_projection: bool = True

    def __post_init__(self) -> None:
        _check(math.isfinite(self.dt) and 1e-7 <= self.dt <= 1e-2,
               f"solver.dt must be from 1e-7 to 1e-2 s, got {self.dt}")
        _check(self.integrator in INTEGRATORS,
               f"solver.integrator must be one of {INTEGRATORS}, got {self.integrator!r}")
        _positive("solver.tolerance", self.tolerance)
        _check(self.max_iterations >= 2, "solver.max_iterations must be >= 2")


@dataclass(frozen=True)
class TwinConfig:
    """The twin's whole configuration: link, payload, cables, hub, damping, solver, gravity."""

    link: LinkConfig = field(default_factory=LinkConfig)
    payload: PayloadConfig = field(default_factory=PayloadConfig)
    cables: CableConfig = field(default_factory=CableConfig)
    damping: DampingConfig = field(default_factory=DampingConfig)
    hub: HubConfig = field(default_factory=HubConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    #: In-plane gravity [m/s^2] along -y of base_link; 0 when the link bends horizontally.
    gravity: float = 0.0

    def __post_init__(self) -> None:
        _non_negative("gravity", self.gravity)
        for x in self.cables.attach_x[: self.cables.pairs]:
            _check(x <= self.link.length,
                   f"cables.attach_x {x} m lies beyond the link (length {self.link.length} m)")

    def to_dict(self) -> dict[str, Any]:
        """The configuration as nested plain data."""
        data = dataclasses.asdict(self)
        data["cables"]["attach_x"] = list(self.cables.attach_x)
        return data

    def with_overrides(self, overrides: Mapping[str, Any]) -> TwinConfig:
        """A copy with dotted-path values replaced, e.g. ``{"cables.pairs": 2}``."""
        data = self.to_dict()
        for path, value in overrides.items():
            _set_path(data, path, value)
        return from_dict(data)


def _set_path(data: dict[str, Any], path: str, value: Any) -> None:
    keys = path.split(".")
    node = data
    for key in keys[:-1]:
        _check(isinstance(node.get(key), dict), f"unknown twin parameter {path!r}")
        node = node[key]
    _check(keys[-1] in node and not isinstance(node[keys[-1]], dict),
           f"unknown twin parameter {path!r}")
    old = node[keys[-1]]
    node[keys[-1]] = _coerce(path, old, value)


def _coerce(path: str, old: Any, value: Any) -> Any:
    try:
        if isinstance(old, bool):
            return value if isinstance(value, bool) else str(value).lower() in ("1", "true")
        if isinstance(old, int):
            as_float = float(value)
            _check(as_float.is_integer(), f"{path} must be an integer, got {value!r}")
            return int(as_float)
        if isinstance(old, float):
            return float(value)
        if isinstance(old, list):
            items = value.split(",") if isinstance(value, str) else value
            return [float(v) for v in items]
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: cannot use {value!r} ({exc})") from exc
    return str(value)


_SECTIONS: dict[str, type] = {"link": LinkConfig, "payload": PayloadConfig,
                              "cables": CableConfig, "damping": DampingConfig, "hub": HubConfig,
                              "solver": SolverConfig}


def from_dict(data: Mapping[str, Any]) -> TwinConfig:
    """A configuration from nested plain data (ConfigError for an unknown key)."""
    unknown = set(data) - set(_SECTIONS) - {"gravity"}
    _check(not unknown, f"unknown twin parameter section(s): {sorted(unknown)}")
    kwargs: dict[str, Any] = {}
    for name, cls in _SECTIONS.items():
        section = dict(data.get(name, {}))
        names = {f.name for f in dataclasses.fields(cls)}
        extra = set(section) - names
        _check(not extra, f"unknown twin parameter(s) {sorted(f'{name}.{e}' for e in extra)}")
        kwargs[name] = cls(**section)
    if "gravity" in data:
        kwargs["gravity"] = float(data["gravity"])
    return TwinConfig(**kwargs)


def presets_path() -> Path:
    """The installed presets file."""
    return package_share("flm_sim") / "config" / "presets.yaml"


def load_presets(path: Path | None = None) -> dict[str, dict[str, Any]]:
    """The presets, by name."""
    with (path or presets_path()).open() as f:
        # libyaml's loader when present: a bag of a short run must not spend its time here
        presets: dict[str, dict[str, Any]] = yaml.load(
            f, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))["presets"]
        return presets


def preset_names() -> list[str]:
    """The presets' names."""
    return sorted(load_presets())


def preset(name: str = "nominal", overrides: Mapping[str, Any] | None = None) -> TwinConfig:
    """The named preset (``nominal`` or ``paper``) with optional dotted-path overrides."""
    presets = load_presets()
    _check(name in presets, f"unknown preset {name!r}; choose from {sorted(presets)}")
    entry = dict(presets[name])
    entry.pop("calibration", None)
    entry.pop("description", None)
    config = from_dict(entry)
    return config.with_overrides(overrides) if overrides else config
