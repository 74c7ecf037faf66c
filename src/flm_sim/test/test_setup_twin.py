"""The twin of a rig set-up and the set-up of a twin (flm_sim.twin.setup): going one way and
back gives the set-up again, and the twin's configuration is what the set-up says."""

from __future__ import annotations

import pytest

from flm_common.rig_setup import RigSetup
from flm_sim.twin.parameters import BY_NAME, twin_config
from flm_sim.twin.setup import setup_of_config, twin_values


def _values(setup: RigSetup) -> dict:
    return {**{p.name: p.default for p in BY_NAME.values()}, **twin_values(setup)}


@pytest.mark.parametrize("setup", [
    RigSetup(0, 0.12, anchor_offset_m=0.07, pretension_n=0.0),
    RigSetup(1, 0.18, anchor_offset_m=0.06, pretension_n=15.3, link_damping_ratio=0.01),
    RigSetup(2, 0.06, second_pair_x_m=0.1, anchor_offset_m=0.07, pretension_n=2.0,
             preset="paper", link_youngs_modulus_pa=61.4e9, cable_youngs_modulus_pa=33.4e9),
])
def test_a_set_up_and_its_twin_go_both_ways(setup):
    config = twin_config(_values(setup))
    assert config.cables.pairs == setup.cable_pairs
    assert config.payload.mass == setup.payload_kg
    assert config.cables.anchor_offset == setup.anchor_offset_m
    assert config.cables.pretension == setup.pretension_n
    if setup.cable_pairs == 2:
        assert config.cables.attach_x[:2] == (0.5, setup.second_pair_x_m)
    assert setup_of_config(config, setup.preset) == setup


def test_what_a_set_up_leaves_out_is_the_presets():
    config = twin_config(_values(RigSetup(1, 0.18)))
    nominal = twin_config({p.name: p.default for p in BY_NAME.values()})
    assert config.link == nominal.link and config.cables == nominal.cables
