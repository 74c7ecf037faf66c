"""Edited parameter files reach the running nodes in /flm, as rcl applies them.

A user copies the shipped files into a --config-dir folder, edits values (on the rig: the port,
the limits, the shunts), and starts the bringup; the values are read back from the running nodes
over their GetParameters services (the other side: rcl's parameter-file handling in the node
processes, not flm's reader). Also with ``ros2 launch``'s way of passing the same plan:
launch_ros's Node action runs ``EXE --ros-args -r __node:=NAME --params-file FILE... -r
__ns:=/NS`` (launch_ros/actions/node.py), a dict of parameters written to a temp file keyed
``/**``. And a file keyed for another node makes the node refuse to start."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml
from rcl_interfaces.srv import GetParameters
from rclpy.parameter import parameter_value_to_python

from flm_bringup.bringup import NodeSpec, plan
from flm_common.resources import node_config

sys.path.insert(0, str(Path(__file__).parent))
from process_output import WatchedProcess
from ros_listener import Listener

FLM = shutil.which("flm") or "flm"
#: how long a node of a bringup may take to answer on a loaded machine [s]
DEADLINE_S = 60.0
SHIPPED = {"hub_driver": "flm_driver", "daq": "flm_sensors", "twin": "flm_sim"}


def edited_copy(folder: Path, node: str, changes: dict[str, Any]) -> Path:
    """The shipped file of ``node`` copied into ``folder`` with ``changes`` made, as a user
    edits it (its '/**' key kept)."""
    folder.mkdir(exist_ok=True)
    source = node_config(SHIPPED[node], node)
    data = yaml.safe_load(source.read_text())
    (key,) = data
    data[key]["ros__parameters"].update(changes)
    path = folder / f"{node}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def read_parameters(listener: Listener, node: str, names: list[str]) -> dict[str, Any]:
    response = listener.call(GetParameters, f"{node}/get_parameters",
                             GetParameters.Request(names=names), timeout=DEADLINE_S)
    return dict(zip(names, (parameter_value_to_python(v) for v in response.values),
                    strict=True))


def stop(proc: subprocess.Popen) -> str:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    return err


@pytest.fixture
def listener():
    node = Listener([], name="parameter_reader")
    yield node
    node.close()


@pytest.mark.slow
def test_an_edited_twin_yaml_applies_to_the_bringups_twin(ros_env, tmp_path, listener):
    config = tmp_path / "config"
    edited_copy(config, "twin", {"cable_pairs": 2, "payload_kg": 0.06})
    # and an integer given for a float parameter, as a user types it
    proc = subprocess.Popen([FLM, "bringup", "twin", "--config-dir", str(config),
                             "--no-record", "--set", "twin.autostart_move_at_s=2"],
                            env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        values = read_parameters(listener, "/flm/twin", ["cable_pairs", "payload_kg",
                                                         "autostart_move_at_s"])
    finally:
        err = stop(proc)
    assert values == {"cable_pairs": 2, "payload_kg": 0.06, "autostart_move_at_s": 2.0}, err
    assert isinstance(values["autostart_move_at_s"], float)
    assert "Traceback" not in err


@pytest.mark.slow
def test_edited_rig_files_apply_to_hub_driver_and_daq(ros_env, tmp_path, listener):
    emulator = WatchedProcess([FLM, "emulate", "--pairs", "0", "--links", str(tmp_path / "dev"),
                               "--json"], env=ros_env)
    proc = None
    try:
        paths = json.loads(emulator.out.wait_for("{", DEADLINE_S))
        config = tmp_path / "config"
        # what the rig checklist has the operator edit: the port, the limits, the shunts
        edited_copy(config, "hub_driver", {"port": paths["servo"], "limits.max_deg": 80.0,
                                           "limits.max_velocity_rad_s": 1.5,
                                           "latency_timer_ms": 4})
        edited_copy(config, "daq", {"serial.port": paths["daq"], "tip.shunt_ohm": 150.0})
        proc = subprocess.Popen([FLM, "bringup", "rig", "--config-dir", str(config),
                                 "--no-record"], env=ros_env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        try:
            hub = read_parameters(listener, "/flm/hub_driver",
                                  ["port", "limits.max_deg", "limits.max_velocity_rad_s"])
            daq = read_parameters(listener, "/flm/daq", ["serial.port", "tip.shunt_ohm"])
        except AssertionError as exc:
            raise AssertionError(f"{exc}\n{stop(proc)}") from exc
    finally:
        err = stop(proc) if proc is not None else ""
        emulator.stop()
    assert hub == {"port": paths["servo"], "limits.max_deg": 80.0,
                   "limits.max_velocity_rad_s": 1.5}, err
    assert daq == {"serial.port": paths["daq"], "tip.shunt_ohm": 150.0}, err


def launch_ros_command(spec: NodeSpec, namespace: str, scratch: Path) -> list[str]:
    """What launch_ros's Node action (as rig.launch.py / twin.launch.py build it from the plan)
    runs: the package's executable, then --ros-args with the node's name, each parameter
    source as a --params-file (a dict written to a temp file keyed '/**'), and the namespace."""
    exe = shutil.which(spec.executable) or spec.executable
    args = [exe, "--ros-args", "-r", f"__node:={spec.executable}"]
    sources: list[Path] = [spec.params_file] if spec.params_file else []
    if spec.parameters:
        temp = scratch / f"launch_params_{spec.executable}"
        temp.write_text(yaml.dump({"/**": {"ros__parameters": spec.parameters}}))
        sources.append(temp)
    for source in sources:
        args += ["--params-file", str(source)]
    return [*args, "-r", f"__ns:=/{namespace}"]


@pytest.mark.slow
def test_the_launch_files_way_applies_an_edited_file_and_launch_arguments(ros_env, tmp_path,
                                                                          listener):
    config = tmp_path / "config"
    edited_copy(config, "twin", {"cable_pairs": 0, "segments": 12})
    (twin,) = plan("twin", record=False, config_dir=config)
    # a launch argument (payload_kg:=0.3) reaches the node as a dict parameter, which launch
    # types by YAML
    twin = NodeSpec(twin.package, twin.executable, twin.params_file, {"payload_kg": 0.3})
    proc = subprocess.Popen(launch_ros_command(twin, "flm", tmp_path), env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        values = read_parameters(listener, "/flm/twin", ["cable_pairs", "segments",
                                                         "payload_kg"])
    finally:
        err = stop(proc)
    assert values == {"cable_pairs": 0, "segments": 12, "payload_kg": 0.3}, err


@pytest.mark.parametrize("node", sorted(SHIPPED))
def test_a_file_that_applies_to_nothing_stops_the_node_with_one_line(ros_env, tmp_path, node):
    source = yaml.safe_load(node_config(SHIPPED[node], node).read_text())
    bad = tmp_path / f"{node}.yaml"
    # the old keying: a bare node name, which rcl applies only in the root namespace
    bad.write_text(yaml.safe_dump({node: source["/**"]}))
    done = subprocess.run([shutil.which(node), "--ros-args", "-r", "__ns:=/flm",
                           "--params-file", str(bad)], env=ros_env, capture_output=True,
                          text=True, timeout=DEADLINE_S)
    assert done.returncode != 0
    assert "Traceback" not in done.stderr
    errors = [line for line in done.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and f"has no entry for /flm/{node}" in errors[0], done.stderr


def test_a_typo_in_a_file_is_named_at_start(ros_env, tmp_path):
    path = edited_copy(tmp_path, "twin", {"payload_gk": 0.5})
    proc = WatchedProcess([shutil.which("twin"), "--ros-args", "-r", "__ns:=/flm",
                           "--params-file", str(path), "-p", "startup_delay_s:=0.0"],
                          env=ros_env)
    try:
        line = proc.err.wait_for("payload_gk", DEADLINE_S)
    finally:
        err = proc.stop(60.0)
    assert "does not have" in line, err
