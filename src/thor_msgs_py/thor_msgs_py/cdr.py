"""Hand-written CDR encoder and decoder for the message types a THOR recording holds.

No ROS needed: the headless simulator writes recordings with this module alone.

Wire format: the 4-byte encapsulation header ``00 01 00 00`` (XCDR1, little endian)
followed by plain CDR, every primitive aligned to its size (8 for float64) relative to the
first byte after the header, strings as ``uint32`` length (including the NUL) + bytes +
NUL, sequences as ``uint32`` count + elements. Each fixed layout is a precompiled
:class:`struct.Struct`; zero covariances are written as pad bytes (IEEE 0.0 is all zero).

Types and their samples (:mod:`thor_msgs_py.samples`):

=============================  =================  ==============================
ROS type                       sample             notes
=============================  =================  ==============================
sensor_msgs/msg/Imu            ImuSample          ``orientation_covariance[0] = -1``
                                                  when ``orientation_wxyz`` is None;
                                                  ``angular_velocity_covariance[0]`` /
                                                  ``linear_acceleration_covariance[0]``
                                                  = -1 when that vector is all NaN
sensor_msgs/msg/MagneticField  MagSample
geometry_msgs/msg/PoseStamped  PoseSample         frame ``world``
sensor_msgs/msg/JointState     ActuatorSample     names = ``ACTUATOR_NAMES``
sensor_msgs/msg/JointState     JointStateSample   any names (imported vehicles)
geometry_msgs/msg/PointStamped PointSample        frame ``world`` (position only)
sensor_msgs/msg/BatteryState   BatterySample      float32 on the wire; NaN unknown
nav_msgs/msg/Odometry          OdomSample         twist in child frame ``thor/base_link``
std_msgs/msg/String            ModeSample         no header: stamp is the log time
rosgraph_msgs/msg/Clock        ClockSample
=============================  =================  ==============================

Messages carry quaternions as (x, y, z, w); samples as (w, x, y, z).
"""
from __future__ import annotations

import functools
import math
import struct
from collections.abc import Callable
from typing import Any, NamedTuple

from thor_msgs_py.names import (
    ACTUATOR_NAMES,
    BODY_FRAME,
    IMPORT_TOPIC_TYPES,
    TOPIC_BATTERY,
    TOPIC_MOCAP_POSITION,
    TOPIC_ACTUATORS,
    TOPIC_CLOCK,
    TOPIC_GROUND_TRUTH,
    TOPIC_IMU,
    TOPIC_MAG,
    TOPIC_MOCAP_POSE,
    TOPIC_MODE,
    TOPIC_TYPES,
    WORLD_FRAME,
)
from thor_msgs_py.samples import (
    ActuatorSample,
    BatterySample,
    ClockSample,
    ImuSample,
    JointStateSample,
    MagSample,
    ModeSample,
    OdomSample,
    PointSample,
    PoseSample,
    Quat,
    Sample,
    Vec3,
)

__all__ = [
    "CLOCK", "IMU", "JOINT_STATE", "MAGNETIC_FIELD", "MSGDEFS", "ODOMETRY", "POSE_STAMPED",
    "SAMPLE_TYPE_NAMES", "STRING", "TYPE_HASHES", "JointState", "RecordingError",
    "actuator_sample_from_joint_state", "decode", "decode_actuators", "decode_clock",
    "decode_imu", "decode_joint_state", "decode_mag", "decode_mode", "decode_odom",
    "decode_pose", "encode", "encode_actuators", "encode_clock", "encode_imu", "encode_mag",
    "encode_mode", "encode_odom", "encode_pose",
    "BATTERY_STATE", "POINT_STAMPED", "decode_battery", "decode_joint_state_sample",
    "decode_point", "encode_battery", "encode_joint_state", "encode_point",
]


class RecordingError(ValueError):
    """A recording or a message in it cannot be read; the message names what and where."""


# ROS type names, taken from the one place they are typed.
IMU: str = TOPIC_TYPES[TOPIC_IMU]
MAGNETIC_FIELD: str = TOPIC_TYPES[TOPIC_MAG]
POSE_STAMPED: str = TOPIC_TYPES[TOPIC_MOCAP_POSE]
JOINT_STATE: str = TOPIC_TYPES[TOPIC_ACTUATORS]
ODOMETRY: str = TOPIC_TYPES[TOPIC_GROUND_TRUTH]
STRING: str = TOPIC_TYPES[TOPIC_MODE]
CLOCK: str = TOPIC_TYPES[TOPIC_CLOCK]
POINT_STAMPED: str = IMPORT_TOPIC_TYPES[TOPIC_MOCAP_POSITION]
BATTERY_STATE: str = IMPORT_TOPIC_TYPES[TOPIC_BATTERY]

SAMPLE_TYPE_NAMES: dict[type, str] = {
    ImuSample: IMU,
    MagSample: MAGNETIC_FIELD,
    PoseSample: POSE_STAMPED,
    ActuatorSample: JOINT_STATE,
    OdomSample: ODOMETRY,
    ModeSample: STRING,
    ClockSample: CLOCK,
    JointStateSample: JOINT_STATE,
    PointSample: POINT_STAMPED,
    BatterySample: BATTERY_STATE,
}
"""Sample class -> ROS type name it is encoded as."""

# ---------------------------------------------------------------------------------------
# Schemas (ros2msg), as rosbag2 stores them: the type's definition, then each dependency
# after a line of 80 '=' and a 'MSG: pkg/Name' line. Identical to
# rosbags' ``generate_msgdef(name, ros_version=2)`` for ROS 2 Jazzy (checked by a test).
_SEP = "=" * 80 + "\n"
_DEFS = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    "geometry_msgs/PoseWithCovariance": "geometry_msgs/Pose pose\nfloat64[36] covariance\n",
    "geometry_msgs/Twist": "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
    "geometry_msgs/TwistWithCovariance": "geometry_msgs/Twist twist\nfloat64[36] covariance\n",
}


def _msgdef(body: str, *deps: str) -> str:
    return body + "".join(f"{_SEP}MSG: {dep}\n{_DEFS[dep]}" for dep in deps)


MSGDEFS: dict[str, str] = {
    IMU: _msgdef(
        "std_msgs/Header header\n"
        "geometry_msgs/Quaternion orientation\n"
        "float64[9] orientation_covariance\n"
        "geometry_msgs/Vector3 angular_velocity\n"
        "float64[9] angular_velocity_covariance\n"
        "geometry_msgs/Vector3 linear_acceleration\n"
        "float64[9] linear_acceleration_covariance\n",
        "std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/Quaternion",
        "geometry_msgs/Vector3"),
    MAGNETIC_FIELD: _msgdef(
        "std_msgs/Header header\n"
        "geometry_msgs/Vector3 magnetic_field\n"
        "float64[9] magnetic_field_covariance\n",
        "std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/Vector3"),
    POSE_STAMPED: _msgdef(
        "std_msgs/Header header\n"
        "geometry_msgs/Pose pose\n",
        "std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/Pose",
        "geometry_msgs/Point", "geometry_msgs/Quaternion"),
    JOINT_STATE: _msgdef(
        "std_msgs/Header header\n"
        "string[] name\n"
        "float64[] position\n"
        "float64[] velocity\n"
        "float64[] effort\n",
        "std_msgs/Header", "builtin_interfaces/Time"),
    ODOMETRY: _msgdef(
        "std_msgs/Header header\n"
        "string child_frame_id\n"
        "geometry_msgs/PoseWithCovariance pose\n"
        "geometry_msgs/TwistWithCovariance twist\n",
        "std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/PoseWithCovariance",
        "geometry_msgs/Pose", "geometry_msgs/Point", "geometry_msgs/Quaternion",
        "geometry_msgs/TwistWithCovariance", "geometry_msgs/Twist", "geometry_msgs/Vector3"),
    STRING: "string data\n",
    CLOCK: _msgdef("builtin_interfaces/Time clock\n", "builtin_interfaces/Time"),
    POINT_STAMPED: _msgdef(
        "std_msgs/Header header\n"
        "geometry_msgs/Point point\n",
        "std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/Point"),
    BATTERY_STATE: _msgdef(
        "".join(f"uint8 POWER_SUPPLY_{name}={value}\n" for name, value in (
            ("STATUS_UNKNOWN", 0), ("STATUS_CHARGING", 1), ("STATUS_DISCHARGING", 2),
            ("STATUS_NOT_CHARGING", 3), ("STATUS_FULL", 4),
            ("HEALTH_UNKNOWN", 0), ("HEALTH_GOOD", 1), ("HEALTH_OVERHEAT", 2), ("HEALTH_DEAD", 3),
            ("HEALTH_OVERVOLTAGE", 4), ("HEALTH_UNSPEC_FAILURE", 5), ("HEALTH_COLD", 6),
            ("HEALTH_WATCHDOG_TIMER_EXPIRE", 7), ("HEALTH_SAFETY_TIMER_EXPIRE", 8),
            ("TECHNOLOGY_UNKNOWN", 0), ("TECHNOLOGY_NIMH", 1), ("TECHNOLOGY_LION", 2),
            ("TECHNOLOGY_LIPO", 3), ("TECHNOLOGY_LIFE", 4), ("TECHNOLOGY_NICD", 5),
            ("TECHNOLOGY_LIMN", 6), ("TECHNOLOGY_TERNARY", 7), ("TECHNOLOGY_VRLA", 8)))
        + "std_msgs/Header header\n"
        "float32 voltage\nfloat32 temperature\nfloat32 current\nfloat32 charge\n"
        "float32 capacity\nfloat32 design_capacity\nfloat32 percentage\n"
        "uint8 power_supply_status\nuint8 power_supply_health\nuint8 power_supply_technology\n"
        "bool present\nfloat32[] cell_voltage\nfloat32[] cell_temperature\n"
        "string location\nstring serial_number\n",
        "std_msgs/Header", "builtin_interfaces/Time"),
}
"""ROS type name -> ros2msg schema text (MCAP schema data)."""

TYPE_HASHES: dict[str, str] = {
    IMU: "RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b",
    MAGNETIC_FIELD: "RIHS01_e80f32f56a20486c9923008fc1a1db07bbb273cbbf6a5b3bfa00835ee00e4dff",
    POSE_STAMPED: "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
    JOINT_STATE: "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
    ODOMETRY: "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
    STRING: "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
    CLOCK: "RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564",
    POINT_STAMPED: "RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897",
    BATTERY_STATE: "RIHS01_4bee5dfce981c98faa6828b868307a0a73f992ed0789f374ee96c8f840e69741",
}
"""ROS type name -> RIHS01 type description hash (metadata.yaml ``type_description_hash``)."""

# ---------------------------------------------------------------------------------------
# Layout helpers. Offsets are relative to the CDR origin (the byte after the 4-byte
# encapsulation header); buffer indices are origin + 4.
_ENCAP = b"\x00\x01\x00\x00"
_NS = 1_000_000_000
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")


def _pad(offset: int, alignment: int) -> int:
    """Bytes needed after CDR ``offset`` to reach a multiple of ``alignment``."""
    return -offset % alignment


def _cdr_string(text: str, offset: int) -> tuple[bytes, int]:
    """Encode ``text`` as a CDR string starting at CDR ``offset``; return (bytes, new offset)."""
    data = text.encode("utf-8") + b"\x00"
    pad = _pad(offset, 4)
    blob = b"\x00" * pad + _U32.pack(len(data)) + data
    return blob, offset + len(blob)


def _cdr_u32(value: int, offset: int) -> tuple[bytes, int]:
    """Encode a uint32 at CDR ``offset`` (with its alignment); return (bytes, new offset)."""
    pad = _pad(offset, 4)
    return b"\x00" * pad + _U32.pack(value), offset + pad + 4


def _header_prefix(frame_id: str) -> tuple[bytes, int]:
    """Constant bytes of a header after ``stamp`` (the frame id) and the CDR offset after them."""
    return _cdr_string(frame_id, 8)


def _aligned_blob(blob: bytes, offset: int, alignment: int) -> tuple[bytes, int]:
    pad = _pad(offset, alignment)
    return blob + b"\x00" * pad, offset + pad


# Imu: header, orientation 4d, covariance 9d, angular_velocity 3d, covariance 9d,
# linear_acceleration 3d, covariance 9d. Only covariance[0] of each is written (the -1 flag).
_IMU_FRAME, _off = _aligned_blob(*_header_prefix(BODY_FRAME), 8)
_IMU = struct.Struct(f"<4siI{len(_IMU_FRAME)}s4dd64x3dd64x3dd64x")
# MagneticField: header, magnetic_field 3d, covariance 9d.
_MAG_FRAME, _off = _aligned_blob(*_header_prefix(BODY_FRAME), 8)
_MAG = struct.Struct(f"<4siI{len(_MAG_FRAME)}s3d72x")
# PoseStamped: header, position 3d, orientation 4d.
_POSE_FRAME, _off = _aligned_blob(*_header_prefix(WORLD_FRAME), 8)
_POSE = struct.Struct(f"<4siI{len(_POSE_FRAME)}s7d")
# Odometry: header, child_frame_id, pose (3d 4d 36d), twist (3d 3d 36d).
_blob, _off = _header_prefix(WORLD_FRAME)
_child, _off = _cdr_string(BODY_FRAME, _off)
_ODOM_FRAMES, _off = _aligned_blob(_blob + _child, _off, 8)
_ODOM = struct.Struct(f"<4siI{len(_ODOM_FRAMES)}s7d288x6d288x")
# JointState: header (empty frame id: a command has no frame), name[], position[] with one
# value per actuator, empty velocity[] and effort[]. Fast-CDR aligns a float64 sequence's
# elements only when it has some, so the empty ones are two bare zero counts.
_blob, _off = _header_prefix("")
_part, _off = _cdr_u32(len(ACTUATOR_NAMES), _off)
_blob += _part
for _name in ACTUATOR_NAMES:
    _part, _off = _cdr_string(_name, _off)
    _blob += _part
_part, _off = _cdr_u32(len(ACTUATOR_NAMES), _off)
_JOINTS_PREFIX, _off = _aligned_blob(_blob + _part, _off, 8)
_JOINTS = struct.Struct(f"<4siI{len(_JOINTS_PREFIX)}s{len(ACTUATOR_NAMES)}d8x")
_CLOCK = struct.Struct("<4siI")
# PointStamped: header, point 3d.
_POINT_FRAME, _off = _aligned_blob(*_header_prefix(WORLD_FRAME), 8)
_POINT = struct.Struct(f"<4siI{len(_POINT_FRAME)}s3d")
# BatteryState: header (empty frame id), 7 float32, 3 uint8 + bool, two empty float32[]
# (bare zero counts), location "" and serial_number "" (count 1 + NUL each, 4-aligned).
_blob, _off = _aligned_blob(*_header_prefix(""), 4)
_BATTERY_PREFIX = _blob
_BATTERY_TAIL = _U32.pack(0) + _U32.pack(0) + _U32.pack(1) + b"\x00" + b"\x00" * 3 + _U32.pack(1) + b"\x00"
_BATTERY = struct.Struct(f"<4siI{len(_BATTERY_PREFIX)}s7f4B{len(_BATTERY_TAIL)}s")
del _blob, _child, _off, _part, _name


@functools.lru_cache(maxsize=64)
def _joint_layout(names: tuple[str, ...]) -> tuple[bytes, struct.Struct]:
    """(constant bytes after the stamp, whole-message struct) of a JointState with ``names``.

    Same layout as the THOR actuators' (empty frame id, empty velocity and effort); the
    position elements are 8-aligned only when there are some (Fast-CDR).
    """
    blob, off = _header_prefix("")
    part, off = _cdr_u32(len(names), off)
    blob += part
    for name in names:
        part, off = _cdr_string(name, off)
        blob += part
    part, off = _cdr_u32(len(names), off)
    blob += part
    if names:
        blob, off = _aligned_blob(blob, off, 8)
    return blob, struct.Struct(f"<4siI{len(blob)}s{len(names)}d8x")


def _stamp_parts(stamp_ns: int) -> tuple[int, int]:
    # Floor division keeps nanosec in [0, 1e9) for negative stamps too, as
    # builtin_interfaces/Time requires.
    return divmod(stamp_ns, _NS)


def _rotate(q_wxyz: tuple[float, ...], v: tuple[float, ...], inverse: bool) -> tuple[float, float, float]:
    """Rotate ``v`` by the unit quaternion ``q`` (body -> world), or by its inverse.

    ``q`` is normalised first so that encode followed by decode returns ``v`` to
    rounding (about 1e-16 relative) whatever the quaternion's norm drift.
    """
    w, x, y, z = q_wxyz
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not n > 0.0:
        raise ValueError(f"quaternion {q_wxyz!r} has no direction (norm {n})")
    w, x, y, z = w / n, x / n, y / n, z / n
    if inverse:
        x, y, z = -x, -y, -z
    vx, vy, vz = v
    # v' = v + w t + q_vec x t, with t = 2 q_vec x v.
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty),
            vy + w * ty + (z * tx - x * tz),
            vz + w * tz + (x * ty - y * tx))


# ---------------------------------------------------------------------------------------
# Encoders. Each returns the full payload (encapsulation header included).

def _encode_error(type_name: str, exc: Exception) -> ValueError:
    return ValueError(f"cannot encode {type_name}: {exc}")


def encode_imu(sample: ImuSample) -> bytes:
    """Encode an :class:`ImuSample` as sensor_msgs/msg/Imu (frame ``thor/base_link``)."""
    sec, nsec = _stamp_parts(sample.stamp_ns)
    g = sample.gyro_rad_s
    a = sample.specific_force_m_s2
    q = sample.orientation_wxyz
    # REP 145: covariance[0] = -1 marks "no such estimate" (all axes NaN for the vectors).
    cg = -1.0 if all(v != v for v in g) else 0.0
    ca = -1.0 if all(v != v for v in a) else 0.0
    try:
        if q is None:
            return _IMU.pack(_ENCAP, sec, nsec, _IMU_FRAME, 0.0, 0.0, 0.0, 1.0, -1.0,
                             g[0], g[1], g[2], cg, a[0], a[1], a[2], ca)
        return _IMU.pack(_ENCAP, sec, nsec, _IMU_FRAME, q[1], q[2], q[3], q[0], 0.0,
                         g[0], g[1], g[2], cg, a[0], a[1], a[2], ca)
    except struct.error as exc:
        raise _encode_error(IMU, exc) from None


def encode_mag(sample: MagSample) -> bytes:
    """Encode a :class:`MagSample` as sensor_msgs/msg/MagneticField (frame ``thor/base_link``)."""
    sec, nsec = _stamp_parts(sample.stamp_ns)
    f = sample.field_t
    try:
        return _MAG.pack(_ENCAP, sec, nsec, _MAG_FRAME, f[0], f[1], f[2])
    except struct.error as exc:
        raise _encode_error(MAGNETIC_FIELD, exc) from None


def encode_pose(sample: PoseSample) -> bytes:
    """Encode a :class:`PoseSample` as geometry_msgs/msg/PoseStamped (frame ``world``)."""
    sec, nsec = _stamp_parts(sample.stamp_ns)
    p = sample.position_m
    q = sample.quaternion_wxyz
    try:
        return _POSE.pack(_ENCAP, sec, nsec, _POSE_FRAME, p[0], p[1], p[2], q[1], q[2], q[3], q[0])
    except struct.error as exc:
        raise _encode_error(POSE_STAMPED, exc) from None


def encode_actuators(sample: ActuatorSample) -> bytes:
    """Encode an :class:`ActuatorSample` as sensor_msgs/msg/JointState.

    ``name`` is :data:`~thor_msgs_py.names.ACTUATOR_NAMES`, ``position`` the commanded
    values, ``velocity`` and ``effort`` empty, ``header.frame_id`` empty.
    """
    sec, nsec = _stamp_parts(sample.stamp_ns)
    try:
        return _JOINTS.pack(_ENCAP, sec, nsec, _JOINTS_PREFIX, *sample.positions)
    except struct.error as exc:
        raise _encode_error(JOINT_STATE, exc) from None


def encode_joint_state(sample: JointStateSample) -> bytes:
    """Encode a :class:`JointStateSample` as sensor_msgs/msg/JointState (its own names).

    ``velocity`` and ``effort`` empty, ``header.frame_id`` empty, as
    :func:`encode_actuators`.
    """
    sec, nsec = _stamp_parts(sample.stamp_ns)
    prefix, layout = _joint_layout(sample.names)
    try:
        return layout.pack(_ENCAP, sec, nsec, prefix, *sample.positions)
    except struct.error as exc:
        raise _encode_error(JOINT_STATE, exc) from None


def encode_point(sample: PointSample) -> bytes:
    """Encode a :class:`PointSample` as geometry_msgs/msg/PointStamped (frame ``world``)."""
    sec, nsec = _stamp_parts(sample.stamp_ns)
    p = sample.position_m
    try:
        return _POINT.pack(_ENCAP, sec, nsec, _POINT_FRAME, p[0], p[1], p[2])
    except struct.error as exc:
        raise _encode_error(POINT_STAMPED, exc) from None


def encode_battery(sample: BatterySample) -> bytes:
    """Encode a :class:`BatterySample` as sensor_msgs/msg/BatteryState.

    Voltage, current and percentage as float32 (NaN where unknown); temperature, charge,
    capacity and design capacity NaN (not measured, the message's convention); status,
    health and technology UNKNOWN (0); ``present`` true; no cells; empty frame id,
    location and serial number.
    """
    sec, nsec = _stamp_parts(sample.stamp_ns)
    nan = math.nan
    try:
        return _BATTERY.pack(_ENCAP, sec, nsec, _BATTERY_PREFIX, sample.voltage_v, nan,
                             sample.current_a, nan, nan, nan, sample.percentage, 0, 0, 0, 1,
                             _BATTERY_TAIL)
    except (struct.error, OverflowError) as exc:
        raise _encode_error(BATTERY_STATE, exc) from None


def encode_odom(sample: OdomSample) -> bytes:
    """Encode an :class:`OdomSample` as nav_msgs/msg/Odometry.

    ``header.frame_id`` is ``world``, ``child_frame_id`` ``thor/base_link``. The twist is
    expressed in the child frame (nav_msgs convention), so the world-frame velocity is
    rotated into the body frame here. Covariances are zero (unknown).
    """
    sec, nsec = _stamp_parts(sample.stamp_ns)
    p = sample.position_m
    q = sample.quaternion_wxyz
    w = sample.angular_velocity_body_rad_s
    try:
        v = _rotate(q, sample.velocity_world_m_s, inverse=True)
        return _ODOM.pack(_ENCAP, sec, nsec, _ODOM_FRAMES, p[0], p[1], p[2], q[1], q[2], q[3], q[0],
                          v[0], v[1], v[2], w[0], w[1], w[2])
    except (struct.error, ValueError) as exc:
        raise _encode_error(ODOMETRY, exc) from None


def encode_mode(sample: ModeSample) -> bytes:
    """Encode a :class:`ModeSample` as std_msgs/msg/String (the stamp is not on the wire)."""
    data = sample.mode.encode("utf-8") + b"\x00"
    return _ENCAP + _U32.pack(len(data)) + data


def encode_clock(sample: ClockSample) -> bytes:
    """Encode a :class:`ClockSample` as rosgraph_msgs/msg/Clock."""
    sec, nsec = _stamp_parts(sample.stamp_ns)
    try:
        return _CLOCK.pack(_ENCAP, sec, nsec)
    except struct.error as exc:
        raise _encode_error(CLOCK, exc) from None


_ENCODERS: dict[type, Callable[[Any], bytes]] = {
    ImuSample: encode_imu,
    MagSample: encode_mag,
    PoseSample: encode_pose,
    ActuatorSample: encode_actuators,
    OdomSample: encode_odom,
    ModeSample: encode_mode,
    ClockSample: encode_clock,
    JointStateSample: encode_joint_state,
    PointSample: encode_point,
    BatterySample: encode_battery,
}


def encode(sample: Sample) -> bytes:
    """Encode any sample as the CDR payload of its ROS type (see :data:`SAMPLE_TYPE_NAMES`).

    Raises
    ------
    TypeError
        If ``sample`` is not one of the sample classes.
    ValueError
        If a value does not fit its wire type (e.g. a stamp beyond int32 seconds).
    """
    try:
        encoder = _ENCODERS[type(sample)]
    except KeyError:
        raise TypeError(f"no CDR encoder for {type(sample).__name__}") from None
    return encoder(sample)


# ---------------------------------------------------------------------------------------
# Decoders. Every decoder checks the encapsulation, bounds and string terminators and
# raises RecordingError naming the type. Bytes after the last field are ignored:
# rmw_fastrtps pads JointState payloads (it sizes them as if empty sequences were aligned).

class JointState(NamedTuple):
    """A decoded sensor_msgs/msg/JointState, fields as on the wire."""

    stamp_ns: int
    frame_id: str
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


def _malformed(type_name: str, what: str) -> RecordingError:
    return RecordingError(f"{type_name}: malformed CDR payload: {what}")


def _check_encapsulation(buf: bytes, type_name: str) -> None:
    if len(buf) < 4:
        raise _malformed(type_name, f"{len(buf)} bytes, shorter than the encapsulation header")
    if buf[0] != 0 or buf[1] != 1:
        raise _malformed(type_name, f"encapsulation 0x{bytes(buf[:2]).hex()} is not XCDR1 "
                                    "little endian (0x0001)")


def _align(pos: int, alignment: int) -> int:
    """Buffer index ``pos`` moved up to the next multiple of ``alignment`` from the origin (4)."""
    return pos + (-(pos - 4) % alignment)


def _read_string(buf: bytes, pos: int, type_name: str, field: str) -> tuple[str, int]:
    pos = _align(pos, 4)
    (n,) = _U32.unpack_from(buf, pos)
    pos += 4
    if n == 0:  # Not what Fast-CDR writes for "", but harmless to accept.
        return "", pos
    end = pos + n
    if end > len(buf):
        raise _malformed(type_name, f"{field}: string of {n} bytes at offset {pos} runs past "
                                    f"the end of the {len(buf)}-byte payload (truncated?)")
    if buf[end - 1] != 0:
        raise _malformed(type_name, f"{field}: string at offset {pos} is not NUL-terminated")
    try:
        return bytes(buf[pos:end - 1]).decode("utf-8"), end
    except UnicodeDecodeError as exc:
        raise _malformed(type_name, f"{field}: {exc}") from None


def _read_header(buf: bytes, type_name: str) -> tuple[int, str, int]:
    """Return (stamp_ns, frame_id, buffer index after the header)."""
    _check_encapsulation(buf, type_name)
    sec, nsec = _STAMP.unpack_from(buf, 4)
    if nsec >= _NS:
        raise _malformed(type_name, f"header.stamp.nanosec = {nsec} is not below 1e9")
    frame_id, pos = _read_string(buf, 12, type_name, "header.frame_id")
    return sec * _NS + nsec, frame_id, pos


def _truncated(type_name: str, buf: bytes, exc: struct.error) -> RecordingError:
    return _malformed(type_name, f"{len(buf)}-byte payload is too short ({exc}; truncated?)")


_IMU_BODY = struct.Struct("<4dd64x3dd64x3dd64x")
_POINT_BODY = struct.Struct("<3d")
_BATTERY_BODY = struct.Struct("<7f4B")
_MAG_BODY = struct.Struct("<3d72x")
_POSE_BODY = struct.Struct("<7d")
_ODOM_BODY = struct.Struct("<7d288x6d288x")


def _fixed_fields(payload: bytes, type_name: str, whole: struct.Struct, frames: bytes,
                  body: struct.Struct, child_frame: bool) -> tuple[int, tuple[Any, ...]]:
    """Return (stamp_ns, body values) of a message made of a header and a fixed body.

    A payload laid out exactly as this module writes it (same frame ids, same length)
    is unpacked in one call; any other goes through the general path.
    """
    if len(payload) == whole.size:
        values = whole.unpack(payload)
        if values[0] == _ENCAP and values[3] == frames and values[2] < _NS:
            return values[1] * _NS + values[2], values[4:]
    try:
        stamp_ns, _frame, pos = _read_header(payload, type_name)
        if child_frame:
            _child, pos = _read_string(payload, pos, type_name, "child_frame_id")
        return stamp_ns, body.unpack_from(payload, _align(pos, 8))
    except struct.error as exc:
        raise _truncated(type_name, payload, exc) from None


_NAN3 = (math.nan, math.nan, math.nan)


def _imu_fields(payload: bytes) -> tuple[int, Vec3, Vec3, Quat | None]:
    stamp_ns, (qx, qy, qz, qw, c0, gx, gy, gz, cg, ax, ay, az, ca) = _fixed_fields(
        payload, IMU, _IMU, _IMU_FRAME, _IMU_BODY, False)
    return (stamp_ns, _NAN3 if cg == -1.0 else (gx, gy, gz), _NAN3 if ca == -1.0 else (ax, ay, az),
            None if c0 == -1.0 else (qw, qx, qy, qz))


def _point_fields(payload: bytes) -> tuple[int, Vec3]:
    stamp_ns, point = _fixed_fields(payload, POINT_STAMPED, _POINT, _POINT_FRAME, _POINT_BODY, False)
    return stamp_ns, point  # type: ignore[return-value]


def _battery_fields(payload: bytes) -> tuple[int, float, float, float]:
    """(stamp_ns, voltage V, current A, percentage 0..1) of a BatteryState."""
    t = BATTERY_STATE
    if len(payload) == _BATTERY.size:
        v = _BATTERY.unpack(payload)
        if v[0] == _ENCAP and v[3] == _BATTERY_PREFIX and v[2] < _NS:
            return v[1] * _NS + v[2], v[4], v[6], v[10]
    try:
        stamp_ns, _frame, pos = _read_header(payload, t)
        pos = _align(pos, 4)
        voltage, _temp, current, _charge, _cap, _design, percentage, *_flags = \
            _BATTERY_BODY.unpack_from(payload, pos)
        pos += _BATTERY_BODY.size
        for field in ("cell_voltage", "cell_temperature"):
            pos = _align(pos, 4)
            (n,) = _U32.unpack_from(payload, pos)
            pos += 4 + 4 * n
            if pos > len(payload):
                raise _malformed(t, f"{field}: {n} float32 run past the end of the "
                                    f"{len(payload)}-byte payload (truncated?)")
        _location, pos = _read_string(payload, pos, t, "location")
        _serial, pos = _read_string(payload, pos, t, "serial_number")
    except struct.error as exc:
        raise _truncated(t, payload, exc) from None
    return stamp_ns, voltage, current, percentage


def _mag_fields(payload: bytes) -> tuple[int, Vec3]:
    stamp_ns, field = _fixed_fields(payload, MAGNETIC_FIELD, _MAG, _MAG_FRAME, _MAG_BODY, False)
    return stamp_ns, field  # type: ignore[return-value]


def _pose_fields(payload: bytes) -> tuple[int, Vec3, Quat]:
    stamp_ns, (px, py, pz, qx, qy, qz, qw) = _fixed_fields(
        payload, POSE_STAMPED, _POSE, _POSE_FRAME, _POSE_BODY, False)
    return stamp_ns, (px, py, pz), (qw, qx, qy, qz)


def _odom_fields(payload: bytes) -> tuple[int, Vec3, Quat, Vec3, Vec3]:
    stamp_ns, (px, py, pz, qx, qy, qz, qw, vx, vy, vz, wx, wy, wz) = _fixed_fields(
        payload, ODOMETRY, _ODOM, _ODOM_FRAMES, _ODOM_BODY, True)
    q = (qw, qx, qy, qz)
    try:
        v_world = _rotate(q, (vx, vy, vz), inverse=False)
    except ValueError as exc:
        raise _malformed(ODOMETRY, str(exc)) from None
    return stamp_ns, (px, py, pz), q, v_world, (wx, wy, wz)


def decode_imu(payload: bytes) -> ImuSample:
    """Decode sensor_msgs/msg/Imu into an :class:`ImuSample` (covariances are dropped).

    Raises
    ------
    RecordingError
        If the payload is truncated or malformed.
    """
    return ImuSample(*_imu_fields(payload))


def decode_mag(payload: bytes) -> MagSample:
    """Decode sensor_msgs/msg/MagneticField into a :class:`MagSample`.

    Raises
    ------
    RecordingError
        If the payload is truncated or malformed.
    """
    return MagSample(*_mag_fields(payload))


def decode_pose(payload: bytes) -> PoseSample:
    """Decode geometry_msgs/msg/PoseStamped into a :class:`PoseSample`.

    Raises
    ------
    RecordingError
        If the payload is truncated or malformed.
    """
    return PoseSample(*_pose_fields(payload))


def decode_point(payload: bytes) -> PointSample:
    """Decode geometry_msgs/msg/PointStamped into a :class:`PointSample`.

    Raises
    ------
    RecordingError
        If the payload is truncated or malformed.
    """
    return PointSample(*_point_fields(payload))


def decode_battery(payload: bytes) -> BatterySample:
    """Decode sensor_msgs/msg/BatteryState into a :class:`BatterySample` (voltage, current,
    percentage; the rest is dropped).

    Raises
    ------
    RecordingError
        If the payload is truncated or malformed.
    """
    return BatterySample(*_battery_fields(payload))


def decode_odom(payload: bytes) -> OdomSample:
    """Decode nav_msgs/msg/Odometry into an :class:`OdomSample`.

    The twist's linear part is rotated from the child frame (taken to be the body) into
    the world frame with the message's own orientation.

    Raises
    ------
    RecordingError
        If the payload is truncated or malformed, or the orientation is all zero.
    """
    return OdomSample(*_odom_fields(payload))


def _read_float64_seq(buf: bytes, pos: int, type_name: str, field: str) -> tuple[tuple[float, ...], int]:
    pos = _align(pos, 4)
    (n,) = _U32.unpack_from(buf, pos)
    pos += 4
    if n == 0:
        return (), pos
    pos = _align(pos, 8)
    if pos + 8 * n > len(buf):
        raise _malformed(type_name, f"{field}: {n} float64 at offset {pos} run past the end of "
                                    f"the {len(buf)}-byte payload (truncated?)")
    return struct.unpack_from(f"<{n}d", buf, pos), pos + 8 * n


def decode_joint_state(payload: bytes) -> JointState:
    """Decode sensor_msgs/msg/JointState as it is on the wire (any names, any lengths).

    Raises
    ------
    RecordingError
        If the payload is truncated or malformed.
    """
    t = JOINT_STATE
    if len(payload) == _JOINTS.size:
        encap, sec, nsec, prefix, *values = _JOINTS.unpack(payload)
        if encap == _ENCAP and prefix == _JOINTS_PREFIX and nsec < _NS:
            return JointState(sec * _NS + nsec, "", ACTUATOR_NAMES, tuple(values), (), ())
    try:
        stamp_ns, frame_id, pos = _read_header(payload, t)
        pos = _align(pos, 4)
        (count,) = _U32.unpack_from(payload, pos)
        pos += 4
        if 5 * count > len(payload) - pos:  # each name needs at least a count and a NUL
            raise _malformed(t, f"name: {count} strings cannot fit in the {len(payload)}-byte payload")
        names = []
        for i in range(count):
            name, pos = _read_string(payload, pos, t, f"name[{i}]")
            names.append(name)
        position, pos = _read_float64_seq(payload, pos, t, "position")
        velocity, pos = _read_float64_seq(payload, pos, t, "velocity")
        effort, pos = _read_float64_seq(payload, pos, t, "effort")
    except struct.error as exc:
        raise _truncated(t, payload, exc) from None
    return JointState(stamp_ns, frame_id, tuple(names), position, velocity, effort)


def actuator_sample_from_joint_state(
    joint_state: JointState,
) -> tuple[ActuatorSample, tuple[str, ...]]:
    """Map a JointState onto :data:`~thor_msgs_py.names.ACTUATOR_NAMES` by name.

    Parameters
    ----------
    joint_state : JointState
        A decoded message; its joints may be in any order, with extra or missing ones.

    Returns
    -------
    sample : ActuatorSample
        Positions in ``ACTUATOR_NAMES`` order; NaN for an actuator the message lacks.
    missing : tuple of str
        The actuators the message lacks (empty for a THOR recording).

    Raises
    ------
    RecordingError
        If ``position`` is neither empty nor as long as ``name``.
    """
    names, position = joint_state.name, joint_state.position
    if names == ACTUATOR_NAMES and len(position) == len(names):
        return ActuatorSample(joint_state.stamp_ns, position), ()
    if position and len(position) != len(names):
        raise _malformed(JOINT_STATE, f"{len(names)} names but {len(position)} positions")
    index = {name: i for i, name in enumerate(names)}
    nan = float("nan")
    values = tuple(position[index[a]] if a in index and position else nan for a in ACTUATOR_NAMES)
    missing = tuple(a for a in ACTUATOR_NAMES if a not in index or not position)
    return ActuatorSample(joint_state.stamp_ns, values), missing


def decode_joint_state_sample(payload: bytes) -> JointStateSample:
    """Decode sensor_msgs/msg/JointState into a :class:`JointStateSample` (names as sent).

    Raises
    ------
    RecordingError
        If the payload is truncated or malformed, or ``position`` is neither empty nor as
        long as ``name`` (an empty one gives NaN values).
    """
    js = decode_joint_state(payload)
    if js.position and len(js.position) != len(js.name):
        raise _malformed(JOINT_STATE, f"{len(js.name)} names but {len(js.position)} positions")
    try:
        return JointStateSample(js.stamp_ns, js.name, js.position or (math.nan,) * len(js.name))
    except ValueError as exc:
        raise _malformed(JOINT_STATE, str(exc)) from None


def decode_actuators(payload: bytes) -> ActuatorSample:
    """Decode sensor_msgs/msg/JointState into an :class:`ActuatorSample`, reordered by name.

    Raises
    ------
    RecordingError
        If the payload is truncated or malformed.
    """
    return actuator_sample_from_joint_state(decode_joint_state(payload))[0]


def decode_mode(payload: bytes, stamp_ns: int = 0) -> ModeSample:
    """Decode std_msgs/msg/String into a :class:`ModeSample`.

    Parameters
    ----------
    payload : bytes
        CDR payload.
    stamp_ns : int
        Time to give the sample, ns (String has no header: pass the log time).

    Raises
    ------
    RecordingError
        If the payload is truncated or malformed.
    """
    _check_encapsulation(payload, STRING)
    try:
        mode, _pos = _read_string(payload, 4, STRING, "data")
    except struct.error as exc:
        raise _truncated(STRING, payload, exc) from None
    return ModeSample(stamp_ns, mode)


def decode_clock(payload: bytes) -> ClockSample:
    """Decode rosgraph_msgs/msg/Clock into a :class:`ClockSample`.

    Raises
    ------
    RecordingError
        If the payload is truncated or malformed.
    """
    _check_encapsulation(payload, CLOCK)
    try:
        sec, nsec = _STAMP.unpack_from(payload, 4)
    except struct.error as exc:
        raise _truncated(CLOCK, payload, exc) from None
    if nsec >= _NS:
        raise _malformed(CLOCK, f"clock.nanosec = {nsec} is not below 1e9")
    return ClockSample(sec * _NS + nsec)


_DECODERS: dict[str, Callable[[bytes], Sample]] = {
    IMU: decode_imu,
    MAGNETIC_FIELD: decode_mag,
    POSE_STAMPED: decode_pose,
    JOINT_STATE: decode_actuators,
    ODOMETRY: decode_odom,
    STRING: decode_mode,
    CLOCK: decode_clock,
    POINT_STAMPED: decode_point,
    BATTERY_STATE: decode_battery,
}


def decode(type_name: str, payload: bytes, log_time_ns: int = 0) -> Sample:
    """Decode a CDR payload of ``type_name`` into its sample.

    Parameters
    ----------
    type_name : str
        ROS type name, e.g. ``"sensor_msgs/msg/Imu"``.
    payload : bytes
        CDR payload including the encapsulation header.
    log_time_ns : int
        Used as the stamp of types without a header (std_msgs/String), ns.

    Raises
    ------
    KeyError
        If there is no decoder for ``type_name``.
    RecordingError
        If the payload is truncated or malformed.
    """
    if type_name == STRING:
        return decode_mode(payload, log_time_ns)
    return _DECODERS[type_name](payload)
