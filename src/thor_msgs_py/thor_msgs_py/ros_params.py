"""Declaring a node's ROS parameters from one table: description, range, read-only.

Each node lists its parameters as :class:`ParamSpec` rows; :func:`declare_all` declares them
with a ``ParameterDescriptor`` (description, integer/floating-point range, allowed values
in ``additional_constraints``) and returns the values, checked, as a plain dict that the
node converts to its core configuration object once. The values are read-only: a node
is configured at start (``--ros-args -p name:=value`` or ``--params-file F``), so a
running simulation never changes under its recording.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor


class ParameterError(ValueError):
    """A parameter value is outside its range or choices; the message names it."""


@dataclass(frozen=True)
class ParamSpec:
    """One ROS parameter.

    Attributes
    ----------
    name : str
        Parameter name.
    default : bool, int, float, str or tuple of str
        Default value; its type is the parameter's type (a tuple is a string array).
    description : str
        What it is, with units.
    low, high : float, optional
        Inclusive range of a numeric parameter.
    choices : tuple of str, optional
        Allowed values of a string parameter.
    """

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] | None = None

    def descriptor(self) -> ParameterDescriptor:
        d = ParameterDescriptor(name=self.name, description=self.description, read_only=True)
        if self.choices:
            d.additional_constraints = "one of: " + ", ".join(self.choices)
        if self.low is not None and self.high is not None:
            if isinstance(self.default, bool):
                pass
            elif isinstance(self.default, int):
                d.integer_range = [IntegerRange(from_value=int(self.low), to_value=int(self.high), step=0)]
            elif isinstance(self.default, float):
                d.floating_point_range = [FloatingPointRange(from_value=float(self.low),
                                                             to_value=float(self.high), step=0.0)]
        return d

    def check(self, value: Any) -> Any:
        """Return ``value`` converted to the parameter's type, or raise ParameterError."""
        if isinstance(self.default, tuple):
            value = tuple(str(v) for v in (value or ()))
        elif isinstance(self.default, bool):
            if not isinstance(value, bool):
                raise ParameterError(f"parameter {self.name}: expected true/false, got {value!r}")
        elif isinstance(self.default, (int, float)):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f"parameter {self.name}: expected a number, got {value!r}")
            value = type(self.default)(value)
            if (self.low is not None and value < self.low) or (self.high is not None and value > self.high):
                raise ParameterError(f"parameter {self.name}: {value} is outside "
                                     f"[{self.low}, {self.high}]")
        elif isinstance(self.default, str):
            value = str(value)
            if self.choices and value not in self.choices:
                raise ParameterError(f"parameter {self.name}: {value!r} is not one of "
                                     f"{', '.join(self.choices)}")
        return value


def declare_all(node: Any, specs: Sequence[ParamSpec]) -> dict[str, Any]:
    """Declare ``specs`` on ``node`` and return ``{name: checked value}``.

    Raises
    ------
    ParameterError
        If a value (from the command line or a params file) is out of range, not among the
        choices or of the wrong type.
    """
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
    from rclpy.parameter import Parameter

    out: dict[str, Any] = {}
    for spec in specs:
        default = list(spec.default) if isinstance(spec.default, tuple) else spec.default
        try:
            if isinstance(spec.default, tuple) and not spec.default:
                # An empty list has no type of its own: declare the type explicitly.
                param = node.declare_parameter(spec.name, Parameter.Type.STRING_ARRAY, spec.descriptor())
                value = param.value if param.type_ != Parameter.Type.NOT_SET else default
                if value is None:
                    value = default
            else:
                value = node.declare_parameter(spec.name, default, spec.descriptor()).value
        except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
            raise ParameterError(f"parameter {spec.name}: {exc}") from None
        out[spec.name] = spec.check(value)
    return out
