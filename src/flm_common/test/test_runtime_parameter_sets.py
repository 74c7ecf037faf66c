"""A parameter set at run time as `ros2 param set` sends it: a SetParameters request to the
node's own parameter service (rclpy's, rcl_interfaces' messages), with the value typed as
ros2param types it (it parses the text as YAML: `30` is an INTEGER). Held to the start-up
rules (flm_common.ros_parameters): an integer for a float is taken as the float, a value
outside its choices or range is refused with the reason, and the value stays."""

from __future__ import annotations

import threading
import time

import pytest
import rclpy
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor

from flm_common.parameter_table import Param
from flm_common.ros_parameters import declare_parameters

PARAMS = (
    Param("move.target_deg", 45.0, "target [deg]", -90.0, 90.0, read_only=False),
    Param("move.shaper", "none", "input shaper", choices=("none", "zv", "zvd"), read_only=False),
    Param("count", 3, "a count", 1, 10, read_only=False),
    Param("move.shaper_more_hz", (), "further modes [Hz]", 0.0, 1000.0, read_only=False),
)


@pytest.fixture
def node_and_set():
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("runtime_params", context=context)
    declare_parameters(node, PARAMS, argv=["x"])
    caller = rclpy.create_node("param_caller", context=context)
    client = caller.create_client(SetParameters, "/runtime_params/set_parameters")
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(caller)
    running = True

    def spin():
        while running:
            executor.spin_once(timeout_sec=0.05)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    assert client.wait_for_service(timeout_sec=30.0)

    def set_one(name, value):
        future = client.call_async(SetParameters.Request(
            parameters=[ParameterMsg(name=name, value=value)]))
        deadline = time.monotonic() + 30.0
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert future.done(), "set_parameters did not answer"
        return future.result().results[0]

    yield node, set_one
    running = False
    thread.join(timeout=5)
    executor.shutdown()
    caller.destroy_node()
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def integer(v):
    return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=v)


def string(v):
    return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=v)


def test_an_integer_for_a_float_is_taken_as_the_float(node_and_set):
    node, set_one = node_and_set
    result = set_one("move.target_deg", integer(30))  # ros2 param set ... move.target_deg 30
    assert result.successful, result.reason
    value = node.get_parameter("move.target_deg")
    assert value.type_ == value.Type.DOUBLE and value.value == 30.0


@pytest.mark.parametrize(("name", "value", "reason"), [
    ("move.shaper", string("bogus"), "move.shaper must be one of ['none', 'zv', 'zvd']"),
    ("move.target_deg", integer(120), "move.target_deg"),  # rclpy's range, or ours
    ("count", integer(11), "count"),
])
def test_a_value_the_start_would_refuse_is_refused_at_set_time(node_and_set, name, value,
                                                               reason):
    node, set_one = node_and_set
    before = node.get_parameter(name).value
    result = set_one(name, value)
    assert not result.successful and reason in result.reason, result.reason
    assert node.get_parameter(name).value == before


def integers(*v):
    return ParameterValue(type=ParameterType.PARAMETER_INTEGER_ARRAY, integer_array_value=v)


def doubles(*v):
    return ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=v)


def test_a_list_parameter_is_a_double_array_that_takes_integers_and_its_range(node_and_set):
    """`ros2 param set ... move.shaper_more_hz "[12, 30]"` sends an INTEGER_ARRAY: taken as
    doubles; `[6.24]` a DOUBLE_ARRAY; an item outside the range is refused, the value kept;
    declared without a value it is the empty double array, not rclpy's untyped NOT_SET."""
    node, set_one = node_and_set
    start = node.get_parameter("move.shaper_more_hz")
    assert start.type_ == rclpy.parameter.Parameter.Type.DOUBLE_ARRAY and list(start.value) == []
    result = set_one("move.shaper_more_hz", integers(12, 30))
    assert result.successful, result.reason
    value = node.get_parameter("move.shaper_more_hz")
    assert value.type_ == rclpy.parameter.Parameter.Type.DOUBLE_ARRAY
    assert list(value.value) == [12.0, 30.0]
    assert set_one("move.shaper_more_hz", doubles(6.24)).successful
    refused = set_one("move.shaper_more_hz", doubles(6.24, 5000.0))
    assert not refused.successful and "items must be from 0 to 1000" in refused.reason
    assert list(node.get_parameter("move.shaper_more_hz").value) == [6.24]


@pytest.mark.parametrize(("text", "expected"), [("[]", []), ("[6.24]", [6.24]),
                                                ("[12, 30]", [12.0, 30.0])])
def test_a_list_parameter_from_a_params_file_as_rcl_parses_it(tmp_path, text, expected):
    """The parameter file read by rcl's own YAML parser (rclpy.init's --params-file): an empty
    list (untyped in rcl), doubles, integers."""
    path = tmp_path / "p.yaml"
    path.write_text(f"/**:\n  ros__parameters:\n    move.shaper_more_hz: {text}\n")
    argv = ["x", "--ros-args", "--params-file", str(path)]
    context = rclpy.Context()
    rclpy.init(args=argv, context=context)
    try:
        node = rclpy.create_node("list_params", context=context)
        values = declare_parameters(node, PARAMS, argv=argv)
        assert values["move.shaper_more_hz"] == tuple(expected)
        assert list(node.get_parameter("move.shaper_more_hz").value) == expected
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
