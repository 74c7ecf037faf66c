"""The bringup's plan without processes: which nodes, with which parameter files and command
lines (held against rcl's rules in tests/test_parameter_files_applied.py and run end to end in
tests/test_bringup.py), and the network it is closed to by default."""

from pathlib import Path

import pytest

from flm_bringup.bringup import network_environment, plan


@pytest.mark.parametrize("kind, executables", [("rig", ["hub_driver", "daq", "recorder"]),
                                                ("twin", ["twin", "recorder"])])
def test_the_plan_starts_the_sources_then_the_recorder(kind, executables):
    nodes = plan(kind, bag="bags/run1")
    assert [n.executable for n in nodes] == executables
    assert nodes[-1].parameters == {"bag": "bags/run1"}
    assert all(n.params_file is not None and n.params_file.name == f"{n.executable}.yaml"
               for n in nodes[:-1])


def test_a_config_dir_and_overrides_reach_the_command_line(tmp_path: Path):
    (tmp_path / "twin.yaml").write_text("/**:\n  ros__parameters:\n    cable_pairs: 2\n")
    node = plan("twin", record=False, config_dir=tmp_path,
                overrides={"twin": {"payload_kg": "0.06"}})[0]
    args = node.command("flm", secure=True)
    assert args[1:] == ["--ros-args", "-r", "__ns:=/flm", "--enclave", "/flm/twin",
                        "--params-file", str(tmp_path / "twin.yaml"), "-p", "payload_kg:=0.06"]


def test_closed_to_the_network_unless_opened():
    env, warnings = network_environment(False, {"ROS_STATIC_PEERS": "10.0.0.2",
                                               "ROS_DOMAIN_ID": "7"})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" and "ROS_STATIC_PEERS" not in env
    assert warnings == []
    _, warnings = network_environment(True, {})
    assert len(warnings) == 2 and "the network is open" in warnings[0]


def test_an_unknown_kind_is_refused():
    with pytest.raises(ValueError, match="bringup is one of"):
        plan("lab")


def test_with_the_description_robot_state_publisher_gets_the_urdf_and_the_global_tf():
    import yaml

    from flm_bringup.bringup import ROBOT_STATE_PUBLISHER
    from flm_common.robot_description import urdf

    nodes = plan("twin", bag="b", description=True)
    assert [n.executable for n in nodes] == ["twin", ROBOT_STATE_PUBLISHER, "recorder"]
    args = nodes[1].command("flm")
    assert args[1:7] == ["--ros-args", "-r", "__ns:=/flm", "-r", "tf:=/tf", "-r"]
    # the URDF does not survive -p: it goes in a parameter file rcl reads for any node
    params = Path(args[args.index("--params-file") + 1])
    try:
        loaded = yaml.safe_load(params.read_text())
    finally:
        params.unlink()
    assert loaded == {"/**": {"ros__parameters": {"robot_description": urdf()}}}
    assert "-p" not in args
    assert [n.executable for n in plan("twin")] == ["twin", "recorder"]  # off by default


def test_a_set_up_file_is_checked_and_given_to_the_recorder(tmp_path: Path):
    from flm_common.rig_setup import SetupError

    setup = tmp_path / "setup.yaml"
    setup.write_text("cable_pairs: 1\npayload_kg: 0.18\n")
    recorder = plan("rig", setup=setup)[-1]
    assert recorder.executable == "recorder"
    assert recorder.parameters["setup"] == str(setup.resolve())
    setup.write_text("cable_pairs: 1\n")  # edited by hand, half done: refused before start
    with pytest.raises(SetupError, match="payload_kg"):
        plan("rig", setup=setup)
    with pytest.raises(SetupError, match="the twin's set-up is its own parameters"):
        plan("twin", setup=setup)


@pytest.mark.parametrize("shaped", [False, True])
def test_flm_move_reads_the_commanded_duration_from_the_nodes_own_answer(shaped: bool):
    """The repeats' move back takes the trial's commanded time, read from the answer both hub
    nodes word with move_validation.command_result (the producer, not a copy of its words)."""
    import math

    from flm_bringup.move_client import _commanded_s
    from flm_common.move_validation import (
        MoveLimits,
        command_result,
        shaper_from_parameters,
        validate_move,
    )

    limits = MoveLimits(-math.pi / 2, math.pi / 2, 2.0, 10.0)
    shaper = shaper_from_parameters("zv" if shaped else "none", 2.0, 0.01, lambda: None)
    ok, text = command_result(lambda: validate_move(0.0, math.radians(30), 1.25, limits,
                                                    False, shaper))
    assert ok and _commanded_s(text) == 1.25
    assert _commanded_s("rejected: target 200.000 deg is outside the position limits") is None
