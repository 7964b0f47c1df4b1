"""Sample <-> rclpy message converters for every topic of the THOR graph.

The cores speak :mod:`thor_msgs_py.samples`; the nodes speak ROS messages. These functions
are the only place where one becomes the other, field by field, with the conventions of
:mod:`thor_msgs_py.cdr` (the hand-written codec of the recordings), so that a message a
node publishes serialises to the same values the headless recorder writes (tested):

* quaternions are (w, x, y, z) in samples and (x, y, z, w) in messages;
* ``sensor_msgs/Imu`` without an orientation estimate has ``orientation_covariance[0] = -1``
  (REP 145) and identity orientation;
* ``nav_msgs/Odometry`` carries the twist in the child frame ``thor/base_link``: the
  world-frame velocity of :class:`~thor_msgs_py.samples.OdomSample` is rotated on the way;
* ``std_msgs/String`` (mode) has no header: the sample's stamp is given by the caller.

Project types (:mod:`thor_msgs_py.topics_ext`): :class:`SimTick` (lockstep tick,
``std_msgs/Int64MultiArray``), :class:`BodyRateSetpoint` (``geometry_msgs/Vector3Stamped``),
:class:`Diagnostic` (``diagnostic_msgs/DiagnosticArray``) and :class:`PhaseSetpoint` (the
FT sequencer's output, ``sensor_msgs/JointState`` of named values).

The flight id (:mod:`thor_msgs_py.flight`): a token the launcher gives every node of one
flight, so that a node takes commands, ticks and setpoints of its own flight only. It rides
in standard fields: ``header.frame_id`` of the ``/thor/actuators`` and
``/thor/sequencer/setpoint`` JointStates (a command has no frame otherwise), and as
``flight_key`` in a sixth element of the tick (:class:`CommandCodec`, :class:`SimTick`).
"""
from __future__ import annotations

import importlib
import math
import struct
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Final

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState, MagneticField
from std_msgs.msg import Int64MultiArray, String

from thor_msgs_py import cdr, names
from thor_msgs_py.flight import FLIGHT_ID_RE, check_flight_id, flight_key, new_flight_id  # noqa: F401
from thor_msgs_py.names import ACTUATOR_NAMES, BODY_FRAME, FLIGHT_MODES, WORLD_FRAME
from thor_msgs_py.samples import (
    ActuatorSample,
    ClockSample,
    ImuSample,
    MagSample,
    ModeSample,
    OdomSample,
    PoseSample,
    Sample,
)
from thor_msgs_py.topics_ext import ALL_TOPIC_TYPES, TOPIC_SIM_TICK

_NS: Final = 1_000_000_000


# ---------------------------------------------------------------------------------------
# Time

def time_msg(stamp_ns: int) -> Time:
    """builtin_interfaces/Time of ``stamp_ns`` (ns); nanosec stays in [0, 1e9)."""
    sec, nsec = divmod(int(stamp_ns), _NS)
    return Time(sec=sec, nanosec=nsec)


def stamp_ns(t: Time) -> int:
    """Nanoseconds of a builtin_interfaces/Time."""
    return int(t.sec) * _NS + int(t.nanosec)


# ---------------------------------------------------------------------------------------
# Project types

@dataclass(frozen=True, slots=True)
class SimTick:
    """The simulator's lockstep request (``/thor/sim/tick``, ``std_msgs/Int64MultiArray``).

    On the wire ``data = [stamp_ns, imu_ns, mag_ns, pose_ns, lockstep]``, and a sixth value
    ``flight`` when the simulator has a flight id.

    Attributes
    ----------
    stamp_ns : int
        Sim time of the control tick the command is wanted for, ns.
    imu_ns, mag_ns, pose_ns : int
        Stamp of the last sample published on each sensor topic before this tick, ns;
        -1 if none yet. A controller computes the command once it holds these samples.
    lockstep : bool
        Whether the simulator waits for the command (lockstep) or runs on (realtime).
    flight : int
        :func:`flight_key` of the simulator's flight id, 0 without one.
    """

    stamp_ns: int
    imu_ns: int = -1
    mag_ns: int = -1
    pose_ns: int = -1
    lockstep: bool = True
    flight: int = 0


@dataclass(frozen=True, slots=True)
class BodyRateSetpoint:
    """Body-rate setpoint (``/thor/setpoint/body_rate``, ``geometry_msgs/Vector3Stamped``).

    Attributes
    ----------
    stamp_ns : int
        Time of the control tick, ns.
    rate_rad_s : tuple of 3 float
        Setpoint, body frame ``thor/base_link``, rad/s; NaN on an axis not controlled
        (the omega lock of Eq. (22) sets z only).
    """

    stamp_ns: int
    rate_rad_s: tuple[float, float, float]


PHASE_SETPOINT_NAMES: Final = (
    "phase", "attitude_w", "attitude_x", "attitude_y", "attitude_z",
    "body_rate_x", "body_rate_y", "body_rate_z", "yaw_rate", "wing_angle", "altitude",
    "cruise_heading", "cruise_heading_enu",
)
"""``name`` of a ``/thor/sequencer/setpoint`` message, in order (see :class:`PhaseSetpoint`)."""


@dataclass(frozen=True, slots=True)
class PhaseSetpoint:
    """The FT sequencer's phase and setpoint for one tick (``/thor/sequencer/setpoint``).

    The message-level twin of ``thor_transition.sequencer.FtSetpoint``, so that a follower
    (the controller node) needs nothing of thor_transition. On the wire a
    ``sensor_msgs/JointState``: ``header.stamp`` = ``stamp_ns``, ``name`` =
    :data:`PHASE_SETPOINT_NAMES`, ``position`` = the values, NaN where there is no demand;
    ``phase`` is sent as its index in ``thor_msgs_py.names.FLIGHT_MODES``. One message
    carries everything, so that phase and setpoint arrive together (DDS orders nothing
    across topics).

    Attributes
    ----------
    stamp_ns : int
        Time of the tick the setpoint is for (sim time), ns.
    phase : str
        One of ``FLIGHT_MODES``.
    attitude_wxyz : tuple of 4 float or None
        Attitude target (w, x, y, z), body -> world (ENU).
    body_rate_rad_s : tuple of 3 float or None
        Body-rate setpoint (FT-b feed-forward), body frame ``thor/base_link``, rad/s.
    yaw_rate_rad_s : float or None
        Spin (omega_z) target, rad/s.
    wing_angle_rad : float
        Collective (wing-angle) command for both wings, rad.
    altitude_m : float or None
        Altitude to hold (world z), m.
    cruise_heading_rad : float or None
        CRUISE: target heading, paper convention (0 = north, clockwise), rad.
    cruise_heading_enu_rad : float or None
        The same direction as an ENU yaw (from east, counter-clockwise), rad.
    """

    stamp_ns: int
    phase: str
    attitude_wxyz: tuple[float, float, float, float] | None = None
    body_rate_rad_s: tuple[float, float, float] | None = None
    yaw_rate_rad_s: float | None = None
    wing_angle_rad: float = 0.0
    altitude_m: float | None = None
    cruise_heading_rad: float | None = None
    cruise_heading_enu_rad: float | None = None

    def __post_init__(self) -> None:
        if self.phase not in FLIGHT_MODES:
            raise ValueError(f"PhaseSetpoint.phase: {self.phase!r} is not one of {', '.join(FLIGHT_MODES)}")


DIAGNOSTIC_LEVELS: Final = {"OK": DiagnosticStatus.OK, "WARN": DiagnosticStatus.WARN,
                            "ERROR": DiagnosticStatus.ERROR, "STALE": DiagnosticStatus.STALE}


@dataclass(frozen=True, slots=True)
class Diagnostic:
    """One node's health (``/thor/diagnostics``, ``diagnostic_msgs/DiagnosticArray``).

    Attributes
    ----------
    stamp_ns : int
        Time of the report, ns.
    name : str
        Reporting node, e.g. ``"thor_sim"``.
    level : str
        ``"OK"``, ``"WARN"``, ``"ERROR"`` or ``"STALE"``.
    message : str
        One-line summary.
    values : tuple of (str, str)
        Key-value pairs (counters, figures), values as text.
    """

    stamp_ns: int
    name: str
    level: str = "OK"
    message: str = ""
    values: tuple[tuple[str, str], ...] = field(default_factory=tuple)


# ---------------------------------------------------------------------------------------
# Sample -> message

def _quat_to_msg(q_wxyz: Sequence[float], out: Any) -> None:
    out.w, out.x, out.y, out.z = (float(v) for v in q_wxyz)


def imu_to_msg(s: ImuSample) -> Imu:
    """``sensor_msgs/Imu`` (frame ``thor/base_link``) of an :class:`ImuSample`."""
    m = Imu()
    m.header.stamp = time_msg(s.stamp_ns)
    m.header.frame_id = BODY_FRAME
    if s.orientation_wxyz is None:
        m.orientation.w = 1.0
        m.orientation_covariance[0] = -1.0  # REP 145: no orientation estimate
    else:
        _quat_to_msg(s.orientation_wxyz, m.orientation)
    g, a = s.gyro_rad_s, s.specific_force_m_s2
    m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = g
    m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z = a
    return m


def mag_to_msg(s: MagSample) -> MagneticField:
    """``sensor_msgs/MagneticField`` (T, frame ``thor/base_link``) of a :class:`MagSample`."""
    m = MagneticField()
    m.header.stamp = time_msg(s.stamp_ns)
    m.header.frame_id = BODY_FRAME
    m.magnetic_field.x, m.magnetic_field.y, m.magnetic_field.z = s.field_t
    return m


def pose_to_msg(s: PoseSample) -> PoseStamped:
    """``geometry_msgs/PoseStamped`` (frame ``world``) of a :class:`PoseSample`."""
    m = PoseStamped()
    m.header.stamp = time_msg(s.stamp_ns)
    m.header.frame_id = WORLD_FRAME
    m.pose.position.x, m.pose.position.y, m.pose.position.z = s.position_m
    _quat_to_msg(s.quaternion_wxyz, m.pose.orientation)
    return m


def actuators_to_msg(s: ActuatorSample) -> JointState:
    """``sensor_msgs/JointState`` of an :class:`ActuatorSample`: names ``ACTUATOR_NAMES``,
    ``position`` the commanded values, no velocity or effort, empty frame."""
    m = JointState()
    m.header.stamp = time_msg(s.stamp_ns)
    m.name = list(ACTUATOR_NAMES)
    m.position = list(s.positions)
    return m


def odom_to_msg(s: OdomSample) -> Odometry:
    """``nav_msgs/Odometry`` (``world`` -> ``thor/base_link``) of an :class:`OdomSample`;
    the velocity is rotated into the child (body) frame."""
    m = Odometry()
    m.header.stamp = time_msg(s.stamp_ns)
    m.header.frame_id = WORLD_FRAME
    m.child_frame_id = BODY_FRAME
    m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z = s.position_m
    _quat_to_msg(s.quaternion_wxyz, m.pose.pose.orientation)
    v = cdr._rotate(s.quaternion_wxyz, s.velocity_world_m_s, inverse=True)  # same as the codec
    m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.linear.z = v
    w = s.angular_velocity_body_rad_s
    m.twist.twist.angular.x, m.twist.twist.angular.y, m.twist.twist.angular.z = w
    return m


def mode_to_msg(s: ModeSample) -> String:
    """``std_msgs/String`` of a :class:`ModeSample` (the stamp is not on the wire)."""
    return String(data=s.mode)


def clock_to_msg(s: ClockSample) -> Clock:
    """``rosgraph_msgs/Clock`` of a :class:`ClockSample`."""
    return Clock(clock=time_msg(s.stamp_ns))


def tick_to_msg(s: SimTick) -> Int64MultiArray:
    """``std_msgs/Int64MultiArray`` of a :class:`SimTick` (see its layout)."""
    data = [s.stamp_ns, s.imu_ns, s.mag_ns, s.pose_ns, int(s.lockstep)]
    return Int64MultiArray(data=data + [s.flight] if s.flight else data)


def setpoint_to_msg(s: BodyRateSetpoint) -> Vector3Stamped:
    """``geometry_msgs/Vector3Stamped`` (frame ``thor/base_link``) of a setpoint."""
    m = Vector3Stamped()
    m.header.stamp = time_msg(s.stamp_ns)
    m.header.frame_id = BODY_FRAME
    m.vector.x, m.vector.y, m.vector.z = (float(v) for v in s.rate_rad_s)
    return m


def _nan_if_none(values: Sequence[float] | None, n: int) -> list[float]:
    return [math.nan] * n if values is None else [float(v) for v in values]


def phase_setpoint_to_msg(s: PhaseSetpoint) -> JointState:
    """``sensor_msgs/JointState`` of a :class:`PhaseSetpoint` (layout in its docstring)."""
    m = JointState()
    m.header.stamp = time_msg(s.stamp_ns)
    m.name = list(PHASE_SETPOINT_NAMES)
    m.position = [float(FLIGHT_MODES.index(s.phase)), *_nan_if_none(s.attitude_wxyz, 4),
                  *_nan_if_none(s.body_rate_rad_s, 3),
                  *_nan_if_none(None if s.yaw_rate_rad_s is None else (s.yaw_rate_rad_s,), 1),
                  float(s.wing_angle_rad),
                  *_nan_if_none(None if s.altitude_m is None else (s.altitude_m,), 1),
                  *_nan_if_none(None if s.cruise_heading_rad is None else (s.cruise_heading_rad,), 1),
                  *_nan_if_none(None if s.cruise_heading_enu_rad is None else (s.cruise_heading_enu_rad,), 1)]
    return m


def diagnostic_to_msg(d: Diagnostic) -> DiagnosticArray:
    """``diagnostic_msgs/DiagnosticArray`` holding one status for ``d``."""
    if d.level not in DIAGNOSTIC_LEVELS:
        raise ValueError(f"Diagnostic.level: {d.level!r} is not one of {sorted(DIAGNOSTIC_LEVELS)}")
    status = DiagnosticStatus(level=DIAGNOSTIC_LEVELS[d.level], name=d.name, message=d.message,
                              hardware_id="thor",
                              values=[KeyValue(key=k, value=v) for k, v in d.values])
    m = DiagnosticArray(status=[status])
    m.header.stamp = time_msg(d.stamp_ns)
    return m


# ---------------------------------------------------------------------------------------
# Message -> sample

def _quat_from_msg(q: Any) -> tuple[float, float, float, float]:
    return (q.w, q.x, q.y, q.z)


def _xyz(v: Any) -> tuple[float, float, float]:
    return (v.x, v.y, v.z)


def imu_from_msg(m: Imu) -> ImuSample:
    """:class:`ImuSample` of a ``sensor_msgs/Imu``; ``orientation_covariance[0] == -1``
    gives ``orientation_wxyz=None``."""
    q = None if m.orientation_covariance[0] == -1.0 else _quat_from_msg(m.orientation)
    return ImuSample(stamp_ns(m.header.stamp), _xyz(m.angular_velocity),
                     _xyz(m.linear_acceleration), q)


def mag_from_msg(m: MagneticField) -> MagSample:
    """:class:`MagSample` of a ``sensor_msgs/MagneticField``."""
    return MagSample(stamp_ns(m.header.stamp), _xyz(m.magnetic_field))


def pose_from_msg(m: PoseStamped) -> PoseSample:
    """:class:`PoseSample` of a ``geometry_msgs/PoseStamped``."""
    return PoseSample(stamp_ns(m.header.stamp), _xyz(m.pose.position),
                      _quat_from_msg(m.pose.orientation))


def actuators_from_msg(m: JointState) -> ActuatorSample:
    """:class:`ActuatorSample` of a ``sensor_msgs/JointState``, reordered by name; an
    actuator the message lacks is NaN (as :func:`thor_msgs_py.cdr.actuator_sample_from_joint_state`).

    Raises
    ------
    ValueError
        If ``position`` is neither empty nor as long as ``name``.
    """
    js = cdr.JointState(stamp_ns(m.header.stamp), m.header.frame_id, tuple(m.name),
                        tuple(m.position), tuple(m.velocity), tuple(m.effort))
    return cdr.actuator_sample_from_joint_state(js)[0]


def odom_from_msg(m: Odometry) -> OdomSample:
    """:class:`OdomSample` of a ``nav_msgs/Odometry``; the child-frame twist is rotated
    back into the world frame."""
    q = _quat_from_msg(m.pose.pose.orientation)
    v = cdr._rotate(q, _xyz(m.twist.twist.linear), inverse=False)
    return OdomSample(stamp_ns(m.header.stamp), _xyz(m.pose.pose.position), q, v,
                      _xyz(m.twist.twist.angular))


def mode_from_msg(m: String, stamp_ns_: int = 0) -> ModeSample:
    """:class:`ModeSample` of a ``std_msgs/String``, stamped ``stamp_ns_`` (ns)."""
    return ModeSample(stamp_ns_, m.data)


def clock_from_msg(m: Clock) -> ClockSample:
    """:class:`ClockSample` of a ``rosgraph_msgs/Clock``."""
    return ClockSample(stamp_ns(m.clock))


def tick_from_msg(m: Int64MultiArray) -> SimTick:
    """:class:`SimTick` of a ``std_msgs/Int64MultiArray``.

    Raises
    ------
    ValueError
        If ``data`` does not hold 5 or 6 values.
    """
    d = list(m.data)
    if len(d) not in (5, 6):
        raise ValueError(f"SimTick: expected 5 or 6 values [stamp, imu, mag, pose, lockstep(, flight)], "
                         f"got {len(d)}")
    return SimTick(int(d[0]), int(d[1]), int(d[2]), int(d[3]), bool(d[4]), int(d[5]) if len(d) == 6 else 0)


def setpoint_from_msg(m: Vector3Stamped) -> BodyRateSetpoint:
    """:class:`BodyRateSetpoint` of a ``geometry_msgs/Vector3Stamped``."""
    return BodyRateSetpoint(stamp_ns(m.header.stamp), _xyz(m.vector))


def phase_setpoint_from_msg(m: JointState) -> PhaseSetpoint:
    """:class:`PhaseSetpoint` of a ``sensor_msgs/JointState`` (values looked up by name).

    Raises
    ------
    ValueError
        If a name of :data:`PHASE_SETPOINT_NAMES` is missing, the phase index is not one
        of ``FLIGHT_MODES`` or the wing angle is not finite.
    """
    values = dict(zip(m.name, m.position))
    missing = [n for n in PHASE_SETPOINT_NAMES if n not in values]
    if missing:
        raise ValueError(f"PhaseSetpoint: the message lacks {', '.join(missing)}")
    phase = values["phase"]
    if not (math.isfinite(phase) and float(phase).is_integer() and 0 <= int(phase) < len(FLIGHT_MODES)):
        raise ValueError(f"PhaseSetpoint: phase index {phase!r} is not one of 0..{len(FLIGHT_MODES) - 1}")
    if not math.isfinite(values["wing_angle"]):
        raise ValueError(f"PhaseSetpoint: wing_angle {values['wing_angle']!r} is not finite")

    def vec(*keys: str) -> Any:
        v = tuple(float(values[k]) for k in keys)
        return None if all(math.isnan(x) for x in v) else v

    def one(key: str) -> float | None:
        v = float(values[key])
        return None if math.isnan(v) else v

    return PhaseSetpoint(stamp_ns(m.header.stamp), FLIGHT_MODES[int(phase)],
                         vec("attitude_w", "attitude_x", "attitude_y", "attitude_z"),
                         vec("body_rate_x", "body_rate_y", "body_rate_z"), one("yaw_rate"),
                         float(values["wing_angle"]), one("altitude"), one("cruise_heading"),
                         one("cruise_heading_enu"))


def diagnostics_from_msg(m: DiagnosticArray) -> list[Diagnostic]:
    """One :class:`Diagnostic` per status of a ``diagnostic_msgs/DiagnosticArray``."""
    level_names = {int.from_bytes(v, "little") if isinstance(v, bytes) else int(v): k
                   for k, v in DIAGNOSTIC_LEVELS.items()}
    t = stamp_ns(m.header.stamp)
    out = []
    for s in m.status:
        level = s.level
        level = int.from_bytes(level, "little") if isinstance(level, bytes) else int(level)
        out.append(Diagnostic(t, s.name, level_names.get(level, "STALE"), s.message,
                              tuple((kv.key, kv.value) for kv in s.values)))
    return out


# ---------------------------------------------------------------------------------------
# Dispatch by sample class / by type name

_TO_MSG: Final = {
    ImuSample: imu_to_msg, MagSample: mag_to_msg, PoseSample: pose_to_msg,
    ActuatorSample: actuators_to_msg, OdomSample: odom_to_msg, ModeSample: mode_to_msg,
    ClockSample: clock_to_msg, SimTick: tick_to_msg, BodyRateSetpoint: setpoint_to_msg,
    Diagnostic: diagnostic_to_msg, PhaseSetpoint: phase_setpoint_to_msg,
}


def to_msg(sample: Sample | SimTick | BodyRateSetpoint | Diagnostic | PhaseSetpoint) -> Any:
    """The rclpy message of any sample or project type.

    Raises
    ------
    TypeError
        If there is no converter for ``sample``'s class.
    """
    try:
        return _TO_MSG[type(sample)](sample)  # type: ignore[operator]
    except KeyError:
        raise TypeError(f"no message converter for {type(sample).__name__}") from None


def message_class(type_name: str) -> Any:
    """The rclpy message class of a ROS type name such as ``"sensor_msgs/msg/Imu"``.

    Raises
    ------
    ValueError
        If the name is not ``pkg/msg/Name`` or the type is not installed.
    """
    parts = type_name.split("/")
    if len(parts) != 3 or parts[1] != "msg" or not all(parts):
        raise ValueError(f"message type {type_name!r}: expected 'package/msg/Name'")
    try:
        return getattr(importlib.import_module(f"{parts[0]}.msg"), parts[2])
    except (ImportError, AttributeError):
        raise ValueError(f"message type {type_name!r} is not installed in this environment") from None


def topic_class(topic: str) -> Any:
    """The rclpy message class of a THOR topic (:data:`topics_ext.ALL_TOPIC_TYPES`).

    Raises
    ------
    KeyError
        If ``topic`` is not a THOR topic.
    """
    return message_class(ALL_TOPIC_TYPES[topic])


def status_values(status: Any) -> tuple[tuple[str, str], ...]:
    """Key-value pairs of a status object (dataclass or mapping) for a :class:`Diagnostic`.

    Floats are printed with 6 significant digits; non-scalar fields are skipped.
    """
    if isinstance(status, Mapping):
        items = list(status.items())
    elif hasattr(status, "__dataclass_fields__"):
        items = [(k, getattr(status, k)) for k in status.__dataclass_fields__]
    else:
        return ()
    out = []
    for k, v in items:
        if isinstance(v, bool) or isinstance(v, (int, str)):
            out.append((str(k), str(v)))
        elif isinstance(v, float):
            out.append((str(k), f"{v:.6g}" if math.isfinite(v) else str(v)))
    return tuple(out)


# ---------------------------------------------------------------------------------------
# The wire: CDR bytes published and subscribed raw (the lockstep hot path)
#
# rclpy's message path costs ~50 us to build and serialise an Imu message and ~65 us to
# deserialise and convert one; the codec of :mod:`thor_msgs_py.cdr` packs one in ~1 us and
# unpacks it in ~6 us (``python -m thor_msgs_py.graph_bench``, "one IMU sample"). The nodes publish
# these bytes (``Publisher.publish`` takes serialised bytes) and subscribe raw; what goes
# on the wire deserialises to the same message (tested against rclpy's serialiser).

# Int64MultiArray with an empty layout: dim[] count 0, data_offset 0, data[] count 5 (6 with a
# flight), four bytes of padding to align the int64 elements, then the values.
_TICK = struct.Struct("<4sIII4x5q")
_TICK6 = struct.Struct("<4sIII4x6q")
_TICK_ENCAP = b"\x00\x01\x00\x00"


def encode_tick(s: SimTick) -> bytes:
    """CDR payload (``std_msgs/Int64MultiArray``) of a :class:`SimTick`."""
    if s.flight:
        return _TICK6.pack(_TICK_ENCAP, 0, 0, 6, s.stamp_ns, s.imu_ns, s.mag_ns, s.pose_ns, int(s.lockstep),
                           s.flight)
    return _TICK.pack(_TICK_ENCAP, 0, 0, 5, s.stamp_ns, s.imu_ns, s.mag_ns, s.pose_ns, int(s.lockstep))


def decode_tick(payload: bytes) -> SimTick:
    """:class:`SimTick` of a CDR ``std_msgs/Int64MultiArray`` payload.

    The fixed layout :func:`encode_tick` writes is unpacked directly; anything else (a
    layout with dimensions, another publisher's padding) goes through rclpy's deserialiser.

    Raises
    ------
    ValueError
        If the payload is not an Int64MultiArray or ``data`` does not hold 5 or 6 values.
    """
    if len(payload) == _TICK6.size:
        encap, n_dim, _offset, n, *d = _TICK6.unpack(payload)
        if encap == _TICK_ENCAP and n_dim == 0 and n == 6:
            return SimTick(d[0], d[1], d[2], d[3], bool(d[4]), d[5])
    elif len(payload) == _TICK.size:
        encap, n_dim, _offset, n, *d = _TICK.unpack(payload)
        if encap == _TICK_ENCAP and n_dim == 0 and n == 5:
            return SimTick(d[0], d[1], d[2], d[3], bool(d[4]))
    from rclpy.serialization import deserialize_message

    try:
        msg = deserialize_message(payload, Int64MultiArray)
    except Exception as exc:  # rclpy raises its own RCLError types
        raise ValueError(f"SimTick: not a std_msgs/Int64MultiArray payload ({exc})") from None
    return tick_from_msg(msg)


def to_wire(obj: Sample | SimTick | BodyRateSetpoint | Diagnostic | PhaseSetpoint) -> Any:
    """What a node publishes for ``obj``: CDR bytes where the codec has the type, else the
    rclpy message (:func:`to_msg`: mode, setpoints, diagnostics, the rare topics).

    Raises
    ------
    TypeError
        If there is no converter for ``obj``'s class.
    ValueError
        If a value does not fit its wire type.
    """
    if type(obj) is SimTick:
        return encode_tick(obj)
    if type(obj) in _WIRE_ENCODED:
        return cdr.encode(obj)  # type: ignore[arg-type]
    return to_msg(obj)


_WIRE_ENCODED: Final = frozenset({ImuSample, MagSample, PoseSample, ActuatorSample, OdomSample, ClockSample})


def raw_publish(publisher: Any) -> Callable[[bytes], None]:
    """What ``publisher.publish(payload)`` does for CDR bytes (only bytes), as one bound call.

    For an rclpy ``Publisher``: its handle's ``publish_raw``, the call ``Publisher.publish``
    makes for bytes after its ``isinstance`` checks and inside its handle's use guard (the
    guard keeps the handle from being destroyed while another thread publishes; a node's
    main thread publishes and destroys its publishers itself). Anything else (a test's
    stand-in): its ``publish``. The nodes publish ~7 messages a lockstep tick this way.
    """
    handle = getattr(publisher, "handle", None)
    publish_raw = getattr(handle, "publish_raw", None)
    return publish_raw if callable(publish_raw) else publisher.publish  # type: ignore[no-any-return]

#: Decoders of the raw subscriptions, by topic: payload bytes -> sample.
WIRE_DECODERS: Final[dict[str, Any]] = {
    names.TOPIC_IMU: cdr.decode_imu,
    names.TOPIC_MAG: cdr.decode_mag,
    names.TOPIC_MOCAP_POSE: cdr.decode_pose,
    names.TOPIC_ACTUATORS: cdr.decode_actuators,
    names.TOPIC_GROUND_TRUTH: cdr.decode_odom,
    names.TOPIC_CLOCK: cdr.decode_clock,
    TOPIC_SIM_TICK: decode_tick,
}


def from_wire(topic: str, payload: bytes) -> Any:
    """The sample of a raw payload received on ``topic`` (a key of :data:`WIRE_DECODERS`).

    Raises
    ------
    KeyError
        If ``topic`` is not subscribed raw.
    ValueError
        If the payload is malformed (:class:`~thor_msgs_py.cdr.RecordingError` or the
        tick's ValueError), naming the type and what is wrong.
    """
    return WIRE_DECODERS[topic](payload)


# ---------------------------------------------------------------------------------------
# Flight id (thor_msgs_py.flight) on the wire

class CommandCodec:
    """``/thor/actuators`` commands of one flight: the JointState of
    :func:`thor_msgs_py.cdr.encode_actuators` with ``header.frame_id`` = the flight id.

    :meth:`decode` returns the sample and the frame id it came with, so that a receiver
    judges the sender (the simulator rejects a command of another flight). Payloads laid
    out as this codec writes them are unpacked by one struct; any other (another flight's id,
    another writer's padding, joints by name in another order) go through the general
    JointState decoder.

    Parameters
    ----------
    flight_id : str
        '' for none (the bytes of ``cdr.encode_actuators``).
    """

    def __init__(self, flight_id: str = "") -> None:
        self.flight_id = check_flight_id(flight_id)
        blob, off = cdr._header_prefix(flight_id)
        part, off = cdr._cdr_u32(len(ACTUATOR_NAMES), off)
        blob += part
        for name in ACTUATOR_NAMES:
            part, off = cdr._cdr_string(name, off)
            blob += part
        part, off = cdr._cdr_u32(len(ACTUATOR_NAMES), off)
        self._prefix, off = cdr._aligned_blob(blob + part, off, 8)
        self._struct = struct.Struct(f"<4siI{len(self._prefix)}s{len(ACTUATOR_NAMES)}d8x")
        self._encap = cdr.encode_actuators(ActuatorSample(0, (0.0,) * len(ACTUATOR_NAMES)))[:4]

    def encode(self, sample: ActuatorSample) -> bytes:
        """CDR payload of ``sample`` stamped with this flight's id."""
        sec, nsec = divmod(sample.stamp_ns, _NS)
        try:
            return self._struct.pack(self._encap, sec, nsec, self._prefix, *sample.positions)
        except struct.error as exc:
            raise ValueError(f"sensor_msgs/msg/JointState: {exc}") from None

    def decode(self, payload: bytes) -> tuple[ActuatorSample, str]:
        """(sample, frame id) of a JointState payload.

        Raises
        ------
        ValueError
            (:class:`~thor_msgs_py.cdr.RecordingError`) if the payload is malformed.
        """
        if len(payload) == self._struct.size:
            encap, sec, nsec, prefix, *values = self._struct.unpack(payload)
            if encap == self._encap and prefix == self._prefix and nsec < _NS:
                return ActuatorSample(sec * _NS + nsec, tuple(values)), self.flight_id
        joint_state = cdr.decode_joint_state(payload)
        return cdr.actuator_sample_from_joint_state(joint_state)[0], joint_state.frame_id


def raw_handler(topic: str, store: Callable[[Any], None], bad: dict[str, int],
                log_error: Callable[[str], None], decode: Callable[[bytes], Any] | None = None
                ) -> Callable[[bytes], None]:
    """A raw-subscription callback for ``topic``: decode (:func:`from_wire`) and ``store`` the
    sample; a payload that does not decode is dropped, counted in ``bad[topic]`` and reported
    through ``log_error(text)`` the first time.

    Parameters
    ----------
    topic : str
        A key of :data:`WIRE_DECODERS`.
    store : callable
        Called with each decoded sample.
    bad : dict
        The node's counters of dropped payloads, by topic (updated in place).
    log_error : callable
        Called with one line, e.g. a node logger's ``error``.
    decode : callable, optional
        Instead of the topic's :data:`WIRE_DECODERS` entry (e.g. :meth:`CommandCodec.decode`).
    """
    decode = WIRE_DECODERS[topic] if decode is None else decode

    def handle(payload: bytes) -> None:
        try:
            sample = decode(payload)
        except ValueError as exc:
            n = bad[topic] = bad.get(topic, 0) + 1
            if n == 1:
                log_error(f"{topic}: dropped a malformed message ({exc})")
            return
        store(sample)
    return handle
