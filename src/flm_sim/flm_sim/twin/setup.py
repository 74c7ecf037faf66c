"""The twin of a rig set-up (flm_common.rig_setup), and the set-up of a twin: the twin node's
parameters (preset, cable_pairs, payload_kg, overrides) for what the bench says is mounted,
and the set-up a twin or an emulated rig runs, written into its bags and files. No rclpy."""

from __future__ import annotations

from typing import Any

from flm_common.rig_setup import RigSetup
from flm_sim.physics.config import TwinConfig, preset

__all__ = ["setup_of_config", "twin_values"]


def twin_values(setup: RigSetup) -> dict[str, Any]:
    """The twin node's parameters for ``setup`` (its preset for what the set-up leaves out)."""
    base = preset(setup.preset)
    overrides = []
    if setup.second_pair_x_m is not None and setup.cable_pairs == 2:
        overrides.append(f"cables.attach_x={base.cables.attach_x[0]},{setup.second_pair_x_m}")
    for key, value in (("cables.anchor_offset", setup.anchor_offset_m),
                       ("cables.pretension", setup.pretension_n),
                       ("link.youngs_modulus", setup.link_youngs_modulus_pa),
                       ("link.density", setup.link_density_kg_m3),
                       ("cables.youngs_modulus", setup.cable_youngs_modulus_pa),
                       ("damping.ratio", setup.link_damping_ratio)):
        if value is not None:
            overrides.append(f"{key}={value!r}")
    return {"preset": setup.preset, "cable_pairs": setup.cable_pairs,
            "payload_kg": setup.payload_kg, "overrides": overrides or [""]}


def setup_of_config(config: TwinConfig, preset_name: str, note: str = "") -> RigSetup:
    """What ``config`` (the twin's, or an emulated rig's) has mounted; the materials only where
    they are not ``preset_name``'s."""
    base = preset(preset_name)
    cables, link = config.cables, config.link

    def differs(value: float, of: float) -> float | None:
        return None if value == of else value

    return RigSetup(
        cable_pairs=cables.pairs, payload_kg=config.payload.mass,
        second_pair_x_m=cables.attach_x[1] if cables.pairs == 2 else None,
        anchor_offset_m=cables.anchor_offset, pretension_n=cables.pretension,
        preset=preset_name,
        link_youngs_modulus_pa=differs(link.youngs_modulus, base.link.youngs_modulus),
        link_density_kg_m3=differs(link.density, base.link.density),
        cable_youngs_modulus_pa=differs(cables.youngs_modulus, base.cables.youngs_modulus),
        link_damping_ratio=differs(config.damping.ratio, base.damping.ratio),
        note=note)
