"""Parameter files by rcl's rules. The outside reference is rcl itself: for every key and
namespace below, what flm_common.parameter_files says applies is compared with what rclpy (rcl's
parameter-file parser and rclpy's node-name matching, in the Jazzy wheels) actually gives a node.
The rules are those of the ROS 2 design article "ROS command line arguments" (wildcards in node
names: ``*`` one token, ``**`` any number)."""

from __future__ import annotations

from pathlib import Path

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node

from flm_common.node_main import StartupError
from flm_common.parameter_files import (
    file_parameters,
    key_applies,
    params_files,
    unknown_parameters,
)
from flm_common.parameter_table import Param
from flm_common.resources import node_config, node_parameters
from flm_common.ros_parameters import declare_parameters

KEYS = ["/**", "twin", "/twin", "/flm/twin", "flm/twin", "/*/twin", "/**/twin", "/flm/*",
        "/flm/**", "/*", "/**/flm/twin", "/a/**/twin", "/flm/twin/**", "/other"]
NAMESPACES = ["", "flm", "a/b", "a/flm"]


def write(tmp_path: Path, text: str, name: str = "p.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def rcl_verdicts(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, str], bool]:
    """(key, namespace) -> whether rcl gave the node ``twin`` the file's value."""
    folder = tmp_path_factory.mktemp("keys")
    verdicts = {}
    for i, key in enumerate(KEYS):
        path = write(folder, f'"{key}":\n  ros__parameters:\n    x: 1\n', f"k{i}.yaml")
        for ns in NAMESPACES:
            context = Context()
            context.init(args=["node", "--ros-args", "--params-file", str(path)])
            try:
                node = Node("twin", namespace=ns, context=context,
                            automatically_declare_parameters_from_overrides=True)
                verdicts[key, ns] = node.has_parameter("x")
                node.destroy_node()
            finally:
                context.try_shutdown()
    return verdicts


@pytest.mark.parametrize("namespace", NAMESPACES)
@pytest.mark.parametrize("key", KEYS)
def test_a_key_applies_exactly_where_rcl_applies_it(rcl_verdicts, key, namespace):
    fqn = "/" + "/".join(p for p in (namespace, "twin") if p)
    assert key_applies(key, fqn) == rcl_verdicts[key, namespace]


def test_a_bare_node_name_key_does_not_reach_the_bringup_namespace(rcl_verdicts):
    # the defect: `twin:` files ran the bringup's /flm/twin on its defaults
    assert rcl_verdicts["twin", ""] and not rcl_verdicts["twin", "flm"]
    assert rcl_verdicts["/**", "flm"]


@pytest.mark.parametrize(("package", "node"), [("flm_driver", "hub_driver"),
                                               ("flm_sensors", "daq"), ("flm_sim", "twin")])
@pytest.mark.parametrize("namespace", ["", "/flm", "/lab/rig2"])
def test_every_shipped_file_applies_in_any_namespace(package, node, namespace):
    values = node_parameters(node_config(package, node), f"{namespace}/{node}")
    assert len(values) > 10


def test_later_entries_override_earlier_ones_and_nesting_is_flattened(tmp_path):
    path = write(tmp_path, "/**:\n  ros__parameters:\n    a: 1\n    limits: {max_deg: 5.0}\n"
                           "/flm/twin:\n  ros__parameters:\n    a: 2\n")
    result = file_parameters(path, "/flm/twin")
    assert result.matched == ["/**", "/flm/twin"]
    assert result.values == {"a": 2, "limits.max_deg": 5.0}
    assert file_parameters(path, "/twin").values == {"a": 1, "limits.max_deg": 5.0}


def test_a_file_with_no_entry_for_the_node_is_an_error_naming_the_fix(tmp_path):
    path = write(tmp_path, "twin:\n  ros__parameters:\n    cable_pairs: 2\n")
    with pytest.raises(ValueError, match=r"no entry for /flm/twin .*'/\*\*:' .*'/flm/twin:'"):
        node_parameters(path, "/flm/twin")


@pytest.mark.parametrize(("argv", "files"), [
    (["twin"], []),
    (["twin", "--ros-args", "--params-file", "a.yaml", "-p", "x:=1", "--params-file", "b.yaml"],
     ["a.yaml", "b.yaml"]),
    (["twin", "--params-file", "user.yaml", "--ros-args", "-r", "__ns:=/flm"], []),
    (["twin", "--ros-args", "--params-file", "a.yaml", "--", "--params-file", "c.yaml"],
     ["a.yaml"]),
])
def test_params_files_are_read_from_the_ros_args_sections_only(argv, files):
    assert params_files(argv) == [Path(f) for f in files]


def test_unknown_names_are_the_ones_no_declaration_has(tmp_path):
    path = write(tmp_path, "/**:\n  ros__parameters:\n    limits.max_dg: 5.0\n    port: x\n")
    assert unknown_parameters([file_parameters(path, "/flm/hub_driver")],
                              {"port", "limits.max_deg"}) == ["limits.max_dg"]


PARAMS = [Param("payload_kg", 0.18, "payload [kg]", 0.0, 5.0), Param("pairs", 1, "pairs", 0, 2)]


@pytest.fixture
def context():
    ctx = Context()
    yield ctx
    ctx.try_shutdown()


def node_with(context: Context, argv: list[str]) -> Node:
    context.init(args=argv)
    return Node("twin", namespace="flm", context=context)


def test_a_node_refuses_a_params_file_that_applies_nothing(tmp_path, context):
    path = write(tmp_path, "twin:\n  ros__parameters:\n    pairs: 2\n")
    argv = ["twin", "--ros-args", "--params-file", str(path)]
    node = node_with(context, argv)
    with pytest.raises(StartupError, match="has no entry for /flm/twin"):
        declare_parameters(node, PARAMS, argv)
    node.destroy_node()


def test_a_node_takes_an_integer_for_a_float_and_warns_of_a_typo(tmp_path, context,
                                                                  monkeypatch):
    path = write(tmp_path, "/**:\n  ros__parameters:\n    payload_kg: 1\n    pairs: 2\n"
                           "    payload_gk: 0.5\n")
    argv = ["twin", "--ros-args", "--params-file", str(path)]
    node = node_with(context, argv)
    warnings = []
    monkeypatch.setattr(node.get_logger(), "warning", warnings.append)
    values = declare_parameters(node, PARAMS, argv)
    assert values == {"payload_kg": 1.0, "pairs": 2}
    assert node.get_parameter("payload_kg").type_ == rclpy.Parameter.Type.DOUBLE
    assert node.describe_parameter("payload_kg").read_only
    assert len(warnings) == 1 and "payload_gk" in warnings[0]
    node.destroy_node()


@pytest.mark.parametrize(("override", "match"), [("payload_kg:=7.0", "out of range"),
                                                 ("payload_kg:=heavy", "must be a number"),
                                                 ("pairs:=1.5", "expecting type 'INTEGER'")])
def test_a_bad_value_is_a_startup_error_naming_the_parameter(context, override, match):
    argv = ["twin", "--ros-args", "-p", override]
    node = node_with(context, argv)
    with pytest.raises(StartupError, match=match):
        declare_parameters(node, PARAMS, argv)
    node.destroy_node()
