"""Declaring a node's parameter table (flm_common.parameter_table) with descriptors, and holding
the node's parameter files to rcl's rules (flm_common.parameter_files)."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    ParameterValue,
    SetParametersResult,
)
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter

from flm_common.node_main import StartupError
from flm_common.parameter_files import (
    file_parameters,
    params_files,
    unknown_parameters,
    unmatched_file_error,
)
from flm_common.parameter_table import Param, ParameterError, check_values

__all__ = ["IMPLICIT_PARAMETERS", "declare_parameters"]

#: what rclpy declares on every node by itself
IMPLICIT_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})


def _descriptor(p: Param) -> ParameterDescriptor:
    description = p.description
    if p.choices:
        description += f" (one of: {', '.join(p.choices)})"
    descriptor = ParameterDescriptor(description=description, read_only=p.read_only)
    if p.low is not None and p.high is not None and isinstance(p.default, float):
        descriptor.floating_point_range = [FloatingPointRange(from_value=float(p.low),
                                                              to_value=float(p.high))]
    elif p.low is not None and p.high is not None and isinstance(p.default, int) and \
            not isinstance(p.default, bool):
        descriptor.integer_range = [IntegerRange(from_value=int(p.low), to_value=int(p.high),
                                                 step=1)]
    return descriptor


def _declare_float(node: Node, p: Param, descriptor: ParameterDescriptor) -> float:
    """A float parameter that also takes an integer (``-p payload_kg:=1``, ``x: 2`` in YAML),
    as a ROS user writes it: declared open first, then given its final (typed, ranged,
    read-only) descriptor with the value as a float."""
    value = node.declare_parameter(p.name, p.default, ParameterDescriptor(
        description=descriptor.description, dynamic_typing=True)).value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise StartupError(f"parameter {p.name} must be a number, got {value!r}")
    descriptor.type = ParameterType.PARAMETER_DOUBLE
    node.set_descriptor(p.name, descriptor, ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE, double_value=float(value)))
    return float(value)


def _declare_numbers(node: Node, p: Param, descriptor: ParameterDescriptor) -> tuple[float, ...]:
    """A list of numbers, as a double array. rclpy types an empty list as a byte array and
    integers (``[12, 30]`` in YAML) as an integer array, so it is declared open first, then
    given its final descriptor with the value as doubles, as a float parameter is."""
    if p.default:
        raise ValueError(f"{p.name}: a list parameter's default is the empty list")
    value = node.declare_parameter(p.name, [], ParameterDescriptor(
        description=descriptor.description, dynamic_typing=True)).value
    try:
        numbers: tuple[float, ...] = check_values([p], {p.name: value}, node.get_name())[p.name]
    except ParameterError as exc:
        raise StartupError(str(exc)) from exc
    descriptor.type = ParameterType.PARAMETER_DOUBLE_ARRAY
    node.set_descriptor(p.name, descriptor, ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=list(numbers)))
    return numbers


def declare_parameters(node: Node, params: Sequence[Param],
                       argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Declare every parameter once, with its description, range and read-only flag; return
    the values the node was started with. The ``--params-file`` files of ``argv`` (default the
    process's) are held to rcl's rules: a file with no entry for this node is an error (nothing
    in it applied, so every value would silently be a default), and a name a matching entry sets
    that the node does not declare is a warning naming it."""
    fqn = node.get_fully_qualified_name()
    files = [file_parameters(path, fqn) for path in
             params_files(sys.argv if argv is None else argv)]
    for result in files:
        if not result.matched:
            raise StartupError(unmatched_file_error(result, fqn))
    values: dict[str, Any] = {}
    for p in params:
        descriptor = _descriptor(p)
        try:
            if isinstance(p.default, float):
                values[p.name] = _declare_float(node, p, descriptor)
            elif isinstance(p.default, tuple):
                values[p.name] = _declare_numbers(node, p, descriptor)
            else:
                values[p.name] = node.declare_parameter(p.name, p.default, descriptor).value
        except ParameterException as exc:
            raise StartupError(f"parameter {p.name}: {exc}") from exc
    _hold_sets_to_the_start_rules(node, params)
    unknown = unknown_parameters(files, {p.name for p in params} | IMPLICIT_PARAMETERS)
    if unknown:
        node.get_logger().warning(
            f"{fqn}: the parameter file(s) set {', '.join(unknown)}, which this node does not "
            "have (a typo?); ignored. Its parameters: `--help`")
    return values


def _hold_sets_to_the_start_rules(node: Node, params: Sequence[Param]) -> None:
    """A set at run time (`ros2 param set`, the SetParameters service) as the start-up takes
    it: an integer for a declared float is taken as the float (rclpy's pre-set callback, which
    runs before rclpy's own type check: `ros2 param set /flm/twin move.target_deg 30` was
    refused, "expected Type.DOUBLE got Type.INTEGER"), and a value outside its choices or range
    is refused then, with the reason (a bad move.shaper was accepted and only the next hub/move
    refused)."""
    floats = {p.name for p in params if isinstance(p.default, float)}
    lists = {p.name for p in params if isinstance(p.default, tuple)}
    by_name = {p.name: p for p in params}
    what = node.get_name()

    def integer_for_float(parameters: list[Parameter]) -> list[Parameter]:
        def as_declared(given: Parameter) -> Parameter:
            if given.name in floats and given.type_ == Parameter.Type.INTEGER:
                return Parameter(given.name, Parameter.Type.DOUBLE, float(given.value))
            if given.name in lists and given.type_ == Parameter.Type.INTEGER_ARRAY:
                return Parameter(given.name, Parameter.Type.DOUBLE_ARRAY,
                                 [float(v) for v in given.value])
            return given

        return [as_declared(given) for given in parameters]

    def as_at_start(parameters: list[Parameter]) -> SetParametersResult:
        for parameter in parameters:
            spec = by_name.get(parameter.name)
            if spec is None:
                continue
            try:
                check_values([spec], {spec.name: parameter.value}, what)
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    node.add_pre_set_parameters_callback(integer_for_float)
    node.add_on_set_parameters_callback(as_at_start)
