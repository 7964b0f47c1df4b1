"""Core-side samples: what the cores produce and consume at the recording boundary.

Plain frozen dataclasses, no ROS. SI units; quaternions are ``(w, x, y, z)`` rotating
body-frame vectors into the world frame (see :mod:`thor_msgs_py.names`). Vector fields
accept any sequence (lists, numpy arrays) and are stored as tuples of Python floats, so
that samples compare and hash by value and cannot alias a caller's mutable array.

The ROS message each sample maps to is given in :mod:`thor_msgs_py.cdr`.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Union

from thor_msgs_py.names import ACTUATOR_NAMES

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


def _vector(value: Sequence[float], length: int, field: str, cls: str) -> tuple[float, ...]:
    """Return ``value`` as a tuple of ``length`` floats, or raise ValueError naming the field."""
    try:
        out = tuple(map(float, value))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{cls}.{field}: expected a sequence of {length} floats ({exc})") from None
    if len(out) != length:
        raise ValueError(f"{cls}.{field}: expected {length} values, got {len(out)}")
    return out


def _stamp(value: int, cls: str) -> int:
    """Return ``value`` as a Python int (numpy integers accepted); floats are refused."""
    if type(value) is int:
        return value
    if isinstance(value, bool) or not hasattr(value, "__index__"):
        raise ValueError(f"{cls}.stamp_ns: expected an integer number of nanoseconds, got {value!r}")
    return int(value)


@dataclass(frozen=True, slots=True)
class ImuSample:
    """One IMU reading (``/thor/imu``), body frame ``thor/base_link``.

    An axis the source does not measure is NaN (an imported spin-rate-only log has gyro
    ``(nan, nan, omega_z)``). All three gyro axes NaN is written as
    ``angular_velocity_covariance[0] = -1`` (REP 145: no rate), all three specific-force
    axes NaN as ``linear_acceleration_covariance[0] = -1``; decoding a message with such a
    flag gives NaN for that vector whatever the wire values.

    Attributes
    ----------
    stamp_ns : int
        Time the sample was taken, ns (sim time in simulation).
    gyro_rad_s : tuple of 3 float
        Angular velocity of the body, body frame, rad/s.
    specific_force_m_s2 : tuple of 3 float
        Specific force (acceleration minus gravity), body frame, m/s².
    orientation_wxyz : tuple of 4 float or None
        On-board attitude estimate, unit quaternion (w, x, y, z), body -> world; ``None``
        when the IMU gives none (``orientation_covariance[0] = -1`` on the wire).
    """

    stamp_ns: int
    gyro_rad_s: Vec3
    specific_force_m_s2: Vec3
    orientation_wxyz: Quat | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "stamp_ns", _stamp(self.stamp_ns, "ImuSample"))
        set_(self, "gyro_rad_s", _vector(self.gyro_rad_s, 3, "gyro_rad_s", "ImuSample"))
        set_(self, "specific_force_m_s2",
             _vector(self.specific_force_m_s2, 3, "specific_force_m_s2", "ImuSample"))
        if self.orientation_wxyz is not None:
            set_(self, "orientation_wxyz",
                 _vector(self.orientation_wxyz, 4, "orientation_wxyz", "ImuSample"))


@dataclass(frozen=True, slots=True)
class MagSample:
    """One magnetometer reading (``/thor/mag``).

    Attributes
    ----------
    stamp_ns : int
        Time the sample was taken, ns.
    field_t : tuple of 3 float
        Magnetic field, body frame ``thor/base_link``, T.
    """

    stamp_ns: int
    field_t: Vec3

    def __post_init__(self) -> None:
        object.__setattr__(self, "stamp_ns", _stamp(self.stamp_ns, "MagSample"))
        object.__setattr__(self, "field_t", _vector(self.field_t, 3, "field_t", "MagSample"))


@dataclass(frozen=True, slots=True)
class PoseSample:
    """One motion-capture pose (``/thor/mocap/pose``), frame ``world``.

    Attributes
    ----------
    stamp_ns : int
        Time the sample was taken, ns.
    position_m : tuple of 3 float
        Centre-of-mass position, world frame (ENU), m.
    quaternion_wxyz : tuple of 4 float
        Body orientation, unit quaternion (w, x, y, z), body -> world.
    """

    stamp_ns: int
    position_m: Vec3
    quaternion_wxyz: Quat

    def __post_init__(self) -> None:
        object.__setattr__(self, "stamp_ns", _stamp(self.stamp_ns, "PoseSample"))
        object.__setattr__(self, "position_m",
                           _vector(self.position_m, 3, "position_m", "PoseSample"))
        object.__setattr__(self, "quaternion_wxyz",
                           _vector(self.quaternion_wxyz, 4, "quaternion_wxyz", "PoseSample"))


@dataclass(frozen=True, slots=True)
class ActuatorSample:
    """Commanded actuator values (``/thor/actuators``).

    Attributes
    ----------
    stamp_ns : int
        Time the command was issued, ns.
    positions : tuple of 6 float
        One value per actuator in the order of :data:`thor_msgs_py.names.ACTUATOR_NAMES`:
        motors normalised throttle 0..1, flaps deflection rad, wings collective pitch rad.
        A value is NaN where a foreign recording lacks that actuator.
    """

    stamp_ns: int
    positions: tuple[float, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "stamp_ns", _stamp(self.stamp_ns, "ActuatorSample"))
        object.__setattr__(self, "positions",
                           _vector(self.positions, len(ACTUATOR_NAMES), "positions", "ActuatorSample"))


@dataclass(frozen=True, slots=True)
class OdomSample:
    """Simulator ground truth (``/thor/ground_truth/odom``).

    Attributes
    ----------
    stamp_ns : int
        Sim time of the state, ns.
    position_m : tuple of 3 float
        Centre-of-mass position, world frame, m.
    quaternion_wxyz : tuple of 4 float
        Body orientation, unit quaternion (w, x, y, z), body -> world.
    velocity_world_m_s : tuple of 3 float
        Centre-of-mass velocity, world frame, m/s. (On the wire nav_msgs/Odometry carries
        it in the child frame ``thor/base_link``; :mod:`thor_msgs_py.cdr` rotates it.)
    angular_velocity_body_rad_s : tuple of 3 float
        Angular velocity, body frame, rad/s.
    """

    stamp_ns: int
    position_m: Vec3
    quaternion_wxyz: Quat
    velocity_world_m_s: Vec3
    angular_velocity_body_rad_s: Vec3

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "stamp_ns", _stamp(self.stamp_ns, "OdomSample"))
        set_(self, "position_m", _vector(self.position_m, 3, "position_m", "OdomSample"))
        set_(self, "quaternion_wxyz",
             _vector(self.quaternion_wxyz, 4, "quaternion_wxyz", "OdomSample"))
        set_(self, "velocity_world_m_s",
             _vector(self.velocity_world_m_s, 3, "velocity_world_m_s", "OdomSample"))
        set_(self, "angular_velocity_body_rad_s",
             _vector(self.angular_velocity_body_rad_s, 3, "angular_velocity_body_rad_s", "OdomSample"))


@dataclass(frozen=True, slots=True)
class ModeSample:
    """Flight mode (``/thor/mode``, one of :data:`thor_msgs_py.names.FLIGHT_MODES`).

    std_msgs/String has no header: ``stamp_ns`` exists only as the log time.

    Attributes
    ----------
    stamp_ns : int
        Time the mode was entered, ns.
    mode : str
        Mode name.
    """

    stamp_ns: int
    mode: str

    def __post_init__(self) -> None:
        object.__setattr__(self, "stamp_ns", _stamp(self.stamp_ns, "ModeSample"))
        if not isinstance(self.mode, str):
            raise ValueError(f"ModeSample.mode: expected str, got {type(self.mode).__name__}")


@dataclass(frozen=True, slots=True)
class ClockSample:
    """Simulation clock tick (``/clock``).

    Attributes
    ----------
    stamp_ns : int
        Sim time, ns.
    """

    stamp_ns: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "stamp_ns", _stamp(self.stamp_ns, "ClockSample"))


@dataclass(frozen=True, slots=True)
class JointStateSample:
    """Commanded actuator values with the vehicle's own actuator names (``/thor/actuators``).

    :class:`ActuatorSample` is THOR's six actuators in a fixed order; this is any vehicle's
    (e.g. SAM's single ``motor``), as the vehicle description or an import mapping names them.

    Attributes
    ----------
    stamp_ns : int
        Time the command was issued, ns.
    names : tuple of str
        Actuator names, one per value, no duplicates.
    positions : tuple of float
        Commanded values in the order of ``names``: motors normalised throttle 0..1,
        servos rad. NaN where a value is unknown.
    """

    stamp_ns: int
    names: tuple[str, ...]
    positions: tuple[float, ...]

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "stamp_ns", _stamp(self.stamp_ns, "JointStateSample"))
        if isinstance(self.names, str) or not all(isinstance(n, str) for n in self.names):
            raise ValueError(f"JointStateSample.names: expected a sequence of str, got {self.names!r}")
        names = tuple(self.names)
        if len(set(names)) != len(names):
            raise ValueError(f"JointStateSample.names: duplicate names in {list(names)}")
        set_(self, "names", names)
        set_(self, "positions", _vector(self.positions, len(names), "positions", "JointStateSample"))


@dataclass(frozen=True, slots=True)
class PointSample:
    """A motion-capture position without attitude (``/thor/mocap/position``), frame ``world``.

    Attributes
    ----------
    stamp_ns : int
        Time the sample was taken, ns.
    position_m : tuple of 3 float
        Position of the tracked point, world frame (ENU), m.
    """

    stamp_ns: int
    position_m: Vec3

    def __post_init__(self) -> None:
        object.__setattr__(self, "stamp_ns", _stamp(self.stamp_ns, "PointSample"))
        object.__setattr__(self, "position_m",
                           _vector(self.position_m, 3, "position_m", "PointSample"))


@dataclass(frozen=True, slots=True)
class BatterySample:
    """One battery reading (``/thor/battery``, sensor_msgs/BatteryState).

    Attributes
    ----------
    stamp_ns : int
        Time the sample was taken, ns.
    voltage_v : float
        Pack voltage, V; NaN when not logged.
    current_a : float
        Current, A (ROS convention: negative while discharging); NaN when not logged.
    percentage : float
        Remaining charge as a fraction 0..1; NaN when not logged.
    """

    stamp_ns: int
    voltage_v: float
    current_a: float = float("nan")
    percentage: float = float("nan")

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "stamp_ns", _stamp(self.stamp_ns, "BatterySample"))
        for name in ("voltage_v", "current_a", "percentage"):
            try:
                set_(self, name, float(getattr(self, name)))
            except (TypeError, ValueError):
                raise ValueError(f"BatterySample.{name}: expected a float, "
                                 f"got {getattr(self, name)!r}") from None


Sample = Union[ImuSample, MagSample, PoseSample, ActuatorSample, OdomSample, ModeSample, ClockSample,
               JointStateSample, PointSample, BatterySample]
"""Any sample the recording layer can encode."""
