import math

import pytest

from flm_sim.physics.config import ConfigError, TwinConfig, from_dict, preset, preset_names


def test_nominal_preset_is_table_1_with_steel():
    cfg = preset("nominal")
    assert cfg.link.length == 0.5 and cfg.link.width == 0.030 and cfg.link.thickness == 0.0015
    assert cfg.link.youngs_modulus == 200e9 and cfg.cables.youngs_modulus == 200e9
    assert cfg.link.mass == pytest.approx(0.1755)
    assert cfg.link.flexural_rigidity == pytest.approx(1.6875)
    assert cfg.cables.anchor_offset == 0.070 and cfg.cables.diameter == 0.8e-3
    assert cfg.payload.mass == 0.18 and cfg.payload.clamp_mass == 0.150
    # the link's damping: the paper's 0.01 N m s/rad per joint at N = 20, as a ratio
    assert cfg.damping.mode == "ratio" and cfg.damping.ratio == 9.6e-4


def test_both_presets_exist():
    assert {"nominal", "paper"} <= set(preset_names())


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"link.segments": 1}, "link.segments must be an integer from 2 to 200"),
        ({"link.segments": 201}, "link.segments"),
        ({"link.segments": 2.5}, "must be an integer"),
        ({"cables.pairs": 3}, "cables.pairs must be 0, 1 or 2"),
        ({"link.youngs_modulus": -1.0}, "link.youngs_modulus must be finite and > 0"),
        ({"link.thickness": math.nan}, "link.thickness"),
        ({"cables.pretension": -2.0}, "cables.pretension must be finite and >= 0"),
        ({"payload.clamp_at": "elbow"}, "payload.clamp_at must be one of"),
        ({"damping.mode": "magic"}, "damping.mode must be one of"),
        ({"cables.pairs": 2, "cables.attach_x": "0.5,0.7"}, "beyond the link"),
        ({"solver.dt": 1.0}, "solver.dt"),
        ({"link.colour": 3}, "unknown twin parameter 'link.colour'"),
        ({"nothing": 3}, "unknown twin parameter 'nothing'"),
        ({"link.segments": "many"}, "cannot use 'many'"),
    ],
)
def test_bad_values_name_the_parameter(overrides, message):
    with pytest.raises(ConfigError, match=message):
        preset("nominal", overrides)


def test_overrides_are_typed_and_round_trip():
    cfg = preset("nominal", {"link.segments": "40", "cables.attach_x": "0.5, 0.25",
                             "payload.mass": "0.06"})
    assert cfg.link.segments == 40
    assert cfg.cables.attach_x == (0.5, 0.25)
    assert cfg.payload.mass == 0.06
    assert from_dict(cfg.to_dict()) == cfg


def test_unknown_preset_lists_the_choices():
    with pytest.raises(ConfigError, match="choose from"):
        preset("stiffest")


def test_clamp_at_tip_adds_to_the_tip_mass():
    assert TwinConfig().payload.tip_mass == pytest.approx(0.18)
    tip = preset("nominal", {"payload.clamp_at": "tip"})
    assert tip.payload.tip_mass == pytest.approx(0.33)
