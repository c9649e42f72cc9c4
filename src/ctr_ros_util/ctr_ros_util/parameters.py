"""ROS parameters declared from :mod:`ctr_core.settings`: one ``Setting`` a parameter, with its
default, its description (unit and bounds) and its range in the ``ParameterDescriptor``, so
that ``ros2 param describe`` shows what the code checks."""

from __future__ import annotations

import sys
from typing import Any, Iterable

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterValueException
from rclpy.node import Node

from ctr_core.parameters import ParameterError
from ctr_core.settings import Setting

__all__ = ["declare_settings", "descriptor", "from_ros", "ros_default"]


def ros_default(setting: Setting) -> Any:
    """The default as a ROS parameter value: "" for an unset optional number, a list for a
    vector."""
    if setting.kind == "optional_real" and setting.default is None:
        return ""
    if setting.kind == "vector":
        return [float(value) for value in setting.default]
    return setting.default


def from_ros(setting: Setting, value: Any) -> Any:
    """A ROS parameter value, checked by ``setting`` ("" is None for an optional number).

    :raises ParameterError: a value the setting refuses
    """
    return setting.check(None if setting.kind == "optional_real" and value == "" else value)


def descriptor(setting: Setting) -> ParameterDescriptor:
    """The read-only descriptor of ``setting``: its description, and its bounds as a range.

    Dynamic typing: ``rate_hz:=100`` (an integer) must work as well as ``rate_hz:=100.0``;
    :meth:`Setting.check` converts and checks every value, naming the parameter. A strict
    lower bound is a closed range here (ROS ranges include their ends); the check excludes it.
    """
    described = ParameterDescriptor(description=setting.description, read_only=True,
                                    dynamic_typing=True,
                                    additional_constraints=setting.bounds_text)
    if setting.minimum is None and setting.maximum is None:
        return described
    low = -sys.float_info.max if setting.minimum is None else setting.minimum
    high = sys.float_info.max if setting.maximum is None else setting.maximum
    if setting.kind == "integer":
        big = 2 ** 63 - 1
        described.integer_range = [IntegerRange(
            from_value=int(max(low, -big)), to_value=int(min(high, big)), step=0)]
    elif setting.kind in ("real", "optional_real"):
        described.floating_point_range = [FloatingPointRange(
            from_value=float(low), to_value=float(high), step=0.0)]
    return described


def declare_settings(node: Node, settings: Iterable[Setting]) -> dict[str, Any]:
    """Declare one read-only parameter per setting and return the checked values by name
    (an optional number given as "" is None).

    :raises ParameterError: a value the setting refuses, named as the setting's check names
        it (also where rclpy's range check refused it first)
    """
    values = {}
    for setting in settings:
        try:
            value = node.declare_parameter(setting.name, ros_default(setting),
                                           descriptor(setting)).value
        except InvalidParameterValueException as error:
            # rclpy's message states the range, not the setting's rule: take the value without
            # the range and let the setting's check say what is wrong with it.
            unranged = descriptor(setting)
            unranged.floating_point_range, unranged.integer_range = [], []
            given = node.declare_parameter(setting.name, ros_default(setting), unranged).value
            from_ros(setting, given)
            raise ParameterError(f"{setting.name}: {error.args[0]}") from None
        values[setting.name] = from_ros(setting, value)
    return values
