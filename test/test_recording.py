"""Tests of the recording layer: CDR codec, MCAP/rosbag2 writer and reader, recovery.

The codec is checked against rclpy's own (Fast-CDR) serialisation in both directions,
the files against three independent readers (rosbags, rosbags AnyReader, mcap_ros2).
"""
from __future__ import annotations

import math
import os
import shutil
import struct
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.writer import Writer as McapWriter

from thor_msgs_py import cdr, names
from thor_msgs_py.recording import (
    METADATA_FILE,
    RecordingError,
    RecordingWarning,
    RecordingWriter,
    iter_raw,
    read_recording,
    recover,
)
from thor_msgs_py.samples import (
    ActuatorSample,
    ClockSample,
    ImuSample,
    MagSample,
    ModeSample,
    OdomSample,
    PoseSample,
)

S = 1_000_000_000  # ns per s
Q_TILTED = (0.8, 0.1, -0.5, 0.3163858403911275)  # not unit: the codec must cope
Q_UNIT = tuple(np.array(Q_TILTED) / np.linalg.norm(Q_TILTED))


def _odom(stamp_ns: int, q: tuple[float, ...] = Q_UNIT) -> OdomSample:
    return OdomSample(stamp_ns, (1.5, -2.0, 3.25), q, (4.0, -5.5, 0.125), (0.1, -0.2, 7.0))


# One or more samples of every type, with edge cases: the extremes of the stamp,
# no orientation, a non-ASCII string, an empty string.
SAMPLES = [
    ImuSample(1_700_000_000 * S + 123_456_789, (0.01, -0.02, 31.4), (0.5, -0.25, 9.81),
              (0.5, 0.5, -0.5, 0.5)),
    ImuSample(5, (1e-300, -0.0, 1e300), (1.0, 2.0, 3.0), None),
    ImuSample(-1, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), None),  # nanosec wraps to 999999999
    MagSample((2**31 - 1) * S + S - 1, (2.1e-5, -3.3e-6, -4.4e-5)),
    PoseSample(42, (0.1, 0.2, 1.3), Q_UNIT),
    ActuatorSample(7 * S, (0.55, 0.45, 0.1, -0.3927, 0.262, math.pi / 2)),
    _odom(11),
    _odom(12, (1.0, 0.0, 0.0, 0.0)),
    ModeSample(13, "FT_A"),
    ModeSample(14, "Ünïcødé ✈"),
    ModeSample(15, ""),
    ClockSample(16 * S + 17),
]


def _same(a: object, b: object) -> bool:
    """Equality, except that an OdomSample's velocity (rotated twice) may differ by rounding."""
    if isinstance(a, OdomSample) and isinstance(b, OdomSample):
        return (a.stamp_ns, a.position_m, a.quaternion_wxyz, a.angular_velocity_body_rad_s) == (
            b.stamp_ns, b.position_m, b.quaternion_wxyz, b.angular_velocity_body_rad_s
        ) and np.allclose(a.velocity_world_m_s, b.velocity_world_m_s, rtol=1e-15, atol=1e-15)
    return a == b


# ---------------------------------------------------------------------------------------
# CDR codec

@pytest.mark.parametrize("sample", SAMPLES, ids=lambda s: type(s).__name__)
def test_cdr_round_trip(sample: object) -> None:
    payload = cdr.encode(sample)  # type: ignore[arg-type]
    assert payload[:4] == b"\x00\x01\x00\x00"
    type_name = cdr.SAMPLE_TYPE_NAMES[type(sample)]
    decoded = cdr.decode(type_name, payload, log_time_ns=sample.stamp_ns)  # type: ignore[attr-defined]
    assert _same(decoded, sample), (decoded, sample)


def test_odom_round_trip_is_exact_for_identity_and_rotates_otherwise() -> None:
    assert cdr.decode_odom(cdr.encode(_odom(1, (1.0, 0.0, 0.0, 0.0)))) == _odom(1, (1.0, 0.0, 0.0, 0.0))
    # 120 deg about (1,1,1): body z -> world x, so world x velocity is body z on the wire.
    q = (0.5, 0.5, 0.5, 0.5)
    s = OdomSample(0, (0, 0, 0), q, (1.0, 2.0, 3.0), (0, 0, 0))
    # Header (stamp, "world") and child "thor/base_link" end at CDR offset 39 -> 40; then
    # pose (7 + 36 doubles) and twist.linear.
    linear_body = struct.unpack_from("<3d", cdr.encode(s), 4 + 40 + 43 * 8)
    assert np.allclose(linear_body, (2.0, 3.0, 1.0), atol=1e-15)


def test_imu_without_orientation_flags_covariance() -> None:
    payload = cdr.encode_imu(ImuSample(0, (1, 2, 3), (4, 5, 6), None))
    # orientation_covariance[0] follows the 4 quaternion doubles after the 32-byte header.
    (c0,) = struct.unpack_from("<d", payload, 4 + 32 + 4 * 8)
    assert c0 == -1.0
    payload = cdr.encode_imu(ImuSample(0, (1, 2, 3), (4, 5, 6), (1, 0, 0, 0)))
    assert struct.unpack_from("<d", payload, 4 + 32 + 4 * 8)[0] == 0.0


def test_samples_validate_and_store_tuples() -> None:
    s = PoseSample(np.int64(3), np.array([1.0, 2.0, 3.0]), [1, 0, 0, 0])
    assert s.position_m == (1.0, 2.0, 3.0) and type(s.stamp_ns) is int
    assert hash(s) == hash(PoseSample(3, (1, 2, 3), (1, 0, 0, 0)))
    with pytest.raises(ValueError, match="position_m"):
        PoseSample(0, (1.0, 2.0), (1, 0, 0, 0))
    with pytest.raises(ValueError, match="positions"):
        ActuatorSample(0, (0.0,) * 5)
    with pytest.raises(ValueError, match="stamp_ns"):
        ClockSample(1.5)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="gyro"):
        ImuSample(0, ("a", 0, 0), (0, 0, 0))  # type: ignore[arg-type]


def test_encode_refuses_values_the_wire_cannot_hold() -> None:
    with pytest.raises(ValueError, match="Clock"):
        cdr.encode(ClockSample(2**31 * S))  # int32 seconds overflow
    with pytest.raises(ValueError, match="Odometry"):
        cdr.encode(OdomSample(0, (0, 0, 0), (0, 0, 0, 0), (1, 0, 0), (0, 0, 0)))
    with pytest.raises(TypeError):
        cdr.encode("not a sample")  # type: ignore[arg-type]


@pytest.mark.parametrize("sample", SAMPLES, ids=lambda s: type(s).__name__)
def test_decoders_reject_every_truncation(sample: object) -> None:
    payload = cdr.encode(sample)  # type: ignore[arg-type]
    type_name = cdr.SAMPLE_TYPE_NAMES[type(sample)]
    for cut in range(len(payload)):
        with pytest.raises(RecordingError, match=type_name):
            cdr.decode(type_name, payload[:cut])


def test_decoders_reject_malformed_payloads() -> None:
    good = cdr.encode(ImuSample(0, (0, 0, 0), (0, 0, 0)))
    with pytest.raises(RecordingError, match="Imu.*encapsulation"):
        cdr.decode_imu(b"\x00\x00" + good[2:])  # big-endian CDR
    bad_nul = bytearray(good)
    bad_nul[16 + len(names.BODY_FRAME)] = ord("x")  # overwrite the frame id's NUL
    with pytest.raises(RecordingError, match="NUL"):
        cdr.decode_imu(bytes(bad_nul))
    with pytest.raises(RecordingError, match="nanosec"):
        cdr.decode_clock(b"\x00\x01\x00\x00" + struct.pack("<iI", 0, S))
    with pytest.raises(RecordingError, match="String"):
        cdr.decode_mode(b"\x00\x01\x00\x00" + struct.pack("<I", 3) + b"\xff\xfe\x00")
    # A mode string is no Imu, and a huge name count is caught before allocating.
    with pytest.raises(RecordingError, match="Imu"):
        cdr.decode_imu(cdr.encode(ModeSample(0, "HOVER")))
    joints = bytearray(cdr.encode(ActuatorSample(0, (0,) * 6)))
    struct.pack_into("<I", joints, 4 + 16, 2**31)
    with pytest.raises(RecordingError, match="JointState.*name"):
        cdr.decode_joint_state(bytes(joints))


def test_joint_state_is_mapped_by_name() -> None:
    js = cdr.JointState(5, "", ("wing_starboard", "extra", "motor_port", "flap_port"),
                        (6.0, 99.0, 1.0, 3.0), (), ())
    sample, missing = cdr.actuator_sample_from_joint_state(js)
    assert sample.positions[0] == 1.0 and sample.positions[2] == 3.0 and sample.positions[5] == 6.0
    assert all(math.isnan(sample.positions[i]) for i in (1, 3, 4))
    assert missing == ("motor_starboard", "flap_starboard", "wing_port")
    with pytest.raises(RecordingError, match="positions"):
        cdr.actuator_sample_from_joint_state(js._replace(position=(1.0,)))


def test_schemas_and_hashes_match_rosbags() -> None:
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    all_types = set(names.TOPIC_TYPES.values()) | set(names.IMPORT_TOPIC_TYPES.values())
    assert set(cdr.MSGDEFS) == all_types == set(cdr.SAMPLE_TYPE_NAMES.values())
    for type_name, text in cdr.MSGDEFS.items():
        assert text == store.generate_msgdef(type_name, ros_version=2)[0], type_name
        assert cdr.TYPE_HASHES[type_name] == store.hash_rihs01(type_name), type_name


# -- against rclpy ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def ros() -> object:
    """rclpy's serialisation and message classes (no node, no init needed)."""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message, serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu, JointState, MagneticField
    from std_msgs.msg import String

    class Ros:
        classes = {cdr.IMU: Imu, cdr.MAGNETIC_FIELD: MagneticField, cdr.POSE_STAMPED: PoseStamped,
                   cdr.JOINT_STATE: JointState, cdr.ODOMETRY: Odometry, cdr.STRING: String,
                   cdr.CLOCK: Clock}
        serialize = staticmethod(serialize_message)
        deserialize = staticmethod(deserialize_message)

    return Ros


def _stamp(msg_stamp: object) -> int:
    return msg_stamp.sec * S + msg_stamp.nanosec  # type: ignore[attr-defined]


def _xyz(v: object) -> tuple[float, float, float]:
    return (v.x, v.y, v.z)  # type: ignore[attr-defined]


def _wxyz(q: object) -> tuple[float, float, float, float]:
    return (q.w, q.x, q.y, q.z)  # type: ignore[attr-defined]


def _check_ros_message(msg: object, sample: object) -> None:  # noqa: C901 - one branch per type
    """Assert that the rclpy message ``msg`` carries ``sample``."""
    m: object = msg
    if isinstance(sample, ImuSample):
        assert _stamp(m.header.stamp) == sample.stamp_ns and m.header.frame_id == names.BODY_FRAME
        assert _xyz(m.angular_velocity) == sample.gyro_rad_s
        assert _xyz(m.linear_acceleration) == sample.specific_force_m_s2
        if sample.orientation_wxyz is None:
            assert m.orientation_covariance[0] == -1.0
        else:
            assert _wxyz(m.orientation) == sample.orientation_wxyz and m.orientation_covariance[0] == 0.0
        assert not np.any(m.angular_velocity_covariance) and not np.any(m.linear_acceleration_covariance)
    elif isinstance(sample, MagSample):
        assert _stamp(m.header.stamp) == sample.stamp_ns and m.header.frame_id == names.BODY_FRAME
        assert _xyz(m.magnetic_field) == sample.field_t
    elif isinstance(sample, PoseSample):
        assert _stamp(m.header.stamp) == sample.stamp_ns and m.header.frame_id == names.WORLD_FRAME
        assert _xyz(m.pose.position) == sample.position_m
        assert _wxyz(m.pose.orientation) == sample.quaternion_wxyz
    elif isinstance(sample, ActuatorSample):
        assert _stamp(m.header.stamp) == sample.stamp_ns
        assert tuple(m.name) == names.ACTUATOR_NAMES
        assert tuple(m.position) == sample.positions
        assert len(m.velocity) == 0 and len(m.effort) == 0
    elif isinstance(sample, OdomSample):
        assert _stamp(m.header.stamp) == sample.stamp_ns
        assert (m.header.frame_id, m.child_frame_id) == (names.WORLD_FRAME, names.BODY_FRAME)
        assert _xyz(m.pose.pose.position) == sample.position_m
        assert _wxyz(m.pose.pose.orientation) == sample.quaternion_wxyz
        assert _xyz(m.twist.twist.angular) == sample.angular_velocity_body_rad_s
        # The wire twist is in the body frame: rotate it back with the pose's quaternion.
        w, x, y, z = np.array(sample.quaternion_wxyz) / np.linalg.norm(sample.quaternion_wxyz)
        r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                      [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                      [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
        assert np.allclose(r @ np.array(_xyz(m.twist.twist.linear)), sample.velocity_world_m_s,
                           rtol=1e-14, atol=1e-14)
        assert not np.any(m.pose.covariance) and not np.any(m.twist.covariance)
    elif isinstance(sample, ModeSample):
        assert m.data == sample.mode
    elif isinstance(sample, ClockSample):
        assert _stamp(m.clock) == sample.stamp_ns
    else:  # pragma: no cover
        raise AssertionError(sample)


@pytest.mark.parametrize("sample", SAMPLES, ids=lambda s: type(s).__name__)
def test_rclpy_decodes_our_bytes(ros: object, sample: object) -> None:
    type_name = cdr.SAMPLE_TYPE_NAMES[type(sample)]
    msg = ros.deserialize(cdr.encode(sample), ros.classes[type_name])  # type: ignore[attr-defined]
    _check_ros_message(msg, sample)


@pytest.mark.parametrize("sample", SAMPLES, ids=lambda s: type(s).__name__)
def test_we_decode_rclpy_bytes(ros: object, sample: object) -> None:
    type_name = cdr.SAMPLE_TYPE_NAMES[type(sample)]
    cls = ros.classes[type_name]  # type: ignore[attr-defined]
    # Build the message from our bytes, re-serialise it with Fast-CDR, and decode that:
    # padding and size are then rmw's, not ours.
    rclpy_bytes = ros.serialize(ros.deserialize(cdr.encode(sample), cls))  # type: ignore[attr-defined]
    decoded = cdr.decode(type_name, rclpy_bytes, log_time_ns=sample.stamp_ns)  # type: ignore[attr-defined]
    assert _same(decoded, sample), (decoded, sample)


def test_we_decode_rclpy_messages_built_by_hand(ros: object) -> None:
    from builtin_interfaces.msg import Time
    from sensor_msgs.msg import Imu, JointState

    imu = Imu()
    imu.header.stamp = Time(sec=3, nanosec=4)
    imu.header.frame_id = "some_other_imu_frame"  # other frame length: other padding
    imu.angular_velocity.x, imu.angular_velocity.y, imu.angular_velocity.z = 1.0, 2.0, 3.0
    imu.linear_acceleration.z = 9.8
    imu.orientation.w, imu.orientation.x = 0.6, 0.8
    imu.orientation_covariance[4] = 7.0
    s = cdr.decode_imu(ros.serialize(imu))  # type: ignore[attr-defined]
    assert s == ImuSample(3 * S + 4, (1, 2, 3), (0, 0, 9.8), (0.6, 0.8, 0.0, 0.0))

    js = JointState()
    js.header.stamp = Time(sec=1, nanosec=2)
    js.name = ["wing_port", "motor_port", "x", "flap_starboard", "motor_starboard",
               "wing_starboard", "flap_port"]
    js.position = [5.0, 1.0, 9.0, 4.0, 2.0, 6.0, 3.0]
    js.velocity = [0.5] * 7
    js.effort = []
    raw = cdr.decode_joint_state(ros.serialize(js))  # type: ignore[attr-defined]
    assert raw.name == tuple(js.name) and raw.velocity == (0.5,) * 7 and raw.effort == ()
    assert cdr.decode_actuators(ros.serialize(js)).positions == (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)  # type: ignore[attr-defined]


# ---------------------------------------------------------------------------------------
# Recordings

def _flight(n: int = 400) -> list[tuple[str, object]]:
    """A small flight: (topic, sample) in write order, every topic present."""
    out: list[tuple[str, object]] = [(names.TOPIC_MODE, ModeSample(0, "HOVER"))]
    for i in range(n):
        t = i * 2_000_000  # 500 Hz
        out.append((names.TOPIC_CLOCK, ClockSample(t)))
        out.append((names.TOPIC_IMU, ImuSample(t, (0.01 * i, -0.02, 31.4), (0.1, 0.2, 9.81),
                                                None if i % 3 else (1.0, 0.0, 0.0, 0.0))))
        if i % 5 == 0:
            out.append((names.TOPIC_MAG, MagSample(t + 100, (2e-5, 1e-6 * i, -4e-5))))
        if i % 4 == 1:
            out.append((names.TOPIC_MOCAP_POSE, PoseSample(t, (0.0, 0.0, 0.001 * i), Q_UNIT)))
        if i % 2 == 0:
            out.append((names.TOPIC_ACTUATORS,
                        ActuatorSample(t, (0.5, 0.5 + 1e-3 * i, 0.1, -0.1, 0.262, 0.262))))
        out.append((names.TOPIC_GROUND_TRUTH, _odom(t)))
        if i == n // 2:
            out.append((names.TOPIC_MODE, ModeSample(t, "FT_A")))
    return out


def _write(path: Path, samples: list[tuple[str, object]], **kwargs: object) -> Path:
    with RecordingWriter(path, **kwargs) as writer:  # type: ignore[arg-type]
        for topic, sample in samples:
            writer.write(topic, sample)  # type: ignore[arg-type]
        assert writer.message_count == len(samples)
    assert writer.closed
    return path


def _by_topic(samples: list[tuple[str, object]], topic: str) -> list:
    return [s for t, s in samples if t == topic]


@pytest.fixture(scope="module")
def flight() -> list[tuple[str, object]]:
    return _flight()


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory, flight: list) -> Path:
    return _write(tmp_path_factory.mktemp("rec") / "hover", flight, chunk_size=8192)


@pytest.fixture(scope="module")
def bare(tmp_path_factory: pytest.TempPathFactory, flight: list) -> Path:
    return _write(tmp_path_factory.mktemp("rec") / "hover.mcap", flight)


def _check_recording(rec: object, flight: list) -> None:
    imu = _by_topic(flight, names.TOPIC_IMU)
    assert rec.imu.stamp_ns.tolist() == [s.stamp_ns for s in imu]  # type: ignore[attr-defined]
    assert np.array_equal(rec.imu.t, np.array([s.stamp_ns for s in imu]) * 1e-9)  # type: ignore[attr-defined]
    assert np.array_equal(rec.imu.gyro, [s.gyro_rad_s for s in imu])  # type: ignore[attr-defined]
    assert np.array_equal(rec.imu.specific_force, [s.specific_force_m_s2 for s in imu])  # type: ignore[attr-defined]
    expected_q = [s.orientation_wxyz or (np.nan,) * 4 for s in imu]
    assert np.array_equal(rec.imu.orientation, expected_q, equal_nan=True)  # type: ignore[attr-defined]
    mag = _by_topic(flight, names.TOPIC_MAG)
    assert np.array_equal(rec.mag.field, [s.field_t for s in mag])  # type: ignore[attr-defined]
    assert rec.mag.stamp_ns.tolist() == [s.stamp_ns for s in mag]  # type: ignore[attr-defined]
    pose = _by_topic(flight, names.TOPIC_MOCAP_POSE)
    assert np.array_equal(rec.pose.position, [s.position_m for s in pose])  # type: ignore[attr-defined]
    assert np.array_equal(rec.pose.quaternion, [s.quaternion_wxyz for s in pose])  # type: ignore[attr-defined]
    act = _by_topic(flight, names.TOPIC_ACTUATORS)
    assert rec.actuators.positions.shape == (len(act), 6)  # type: ignore[attr-defined]
    assert np.array_equal(rec.actuators.positions, [s.positions for s in act])  # type: ignore[attr-defined]
    assert rec.mode.mode == ["HOVER", "FT_A"]  # type: ignore[attr-defined]
    assert rec.mode.stamp_ns.tolist() == [0, 200 * 2_000_000]  # type: ignore[attr-defined]
    gt = _by_topic(flight, names.TOPIC_GROUND_TRUTH)
    assert np.array_equal(rec.ground_truth.position, [s.position_m for s in gt])  # type: ignore[attr-defined]
    assert np.allclose(rec.ground_truth.velocity_world, [s.velocity_world_m_s for s in gt],  # type: ignore[attr-defined]
                       rtol=1e-15, atol=1e-15)
    assert np.array_equal(rec.ground_truth.angular_velocity_body,  # type: ignore[attr-defined]
                          [s.angular_velocity_body_rad_s for s in gt])
    counts = {t: len(_by_topic(flight, t)) for t, _ in flight}
    assert rec.topics == {t: (names.TOPIC_TYPES[t], n) for t, n in counts.items()}  # type: ignore[attr-defined]
    assert rec.missing_required == () and not rec.truncated and rec.problems == ()  # type: ignore[attr-defined]


def test_read_folder_and_bare(folder: Path, bare: Path, flight: list) -> None:
    assert sorted(p.name for p in folder.iterdir()) == ["hover_0.mcap", METADATA_FILE]
    assert bare.is_file()
    for path in (folder, bare, folder / "hover_0.mcap", str(folder)):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            rec = read_recording(path)
        _check_recording(rec, flight)
        assert rec.path == Path(path)


def test_metadata_yaml_is_rosbag2_v9(folder: Path, flight: list) -> None:
    info = yaml.safe_load((folder / METADATA_FILE).read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["ros_distro"] == "jazzy"
    assert info["relative_file_paths"] == ["hover_0.mcap"]
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert info["message_count"] == len(flight)
    stamps = [s.stamp_ns for _, s in flight]
    assert info["starting_time"]["nanoseconds_since_epoch"] == min(stamps)
    assert info["duration"]["nanoseconds"] == max(stamps) - min(stamps)
    assert info["files"] == [{"path": "hover_0.mcap",
                              "starting_time": {"nanoseconds_since_epoch": min(stamps)},
                              "duration": {"nanoseconds": max(stamps) - min(stamps)},
                              "message_count": len(flight)}]
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert set(topics) == set(names.TOPIC_TYPES)
    for topic, entry in topics.items():
        meta = entry["topic_metadata"]
        assert meta["type"] == names.TOPIC_TYPES[topic]
        assert meta["serialization_format"] == "cdr"
        assert meta["type_description_hash"] == cdr.TYPE_HASHES[meta["type"]]
        assert entry["message_count"] == len(_by_topic(flight, topic))


def test_rosbags_reads_the_folder(folder: Path, flight: list) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(folder) as reader:
        assert reader.message_count == len(flight)
        assert {c.topic: (c.msgtype, c.msgcount) for c in reader.connections} == {
            t: (names.TOPIC_TYPES[t], len(_by_topic(flight, t))) for t in names.TOPIC_TYPES}
        decoded: dict[str, list] = {}
        for connection, timestamp, raw in reader.messages():
            msg = store.deserialize_cdr(raw, connection.msgtype)
            decoded.setdefault(connection.topic, []).append((timestamp, msg))
    imu = _by_topic(flight, names.TOPIC_IMU)
    assert [t for t, _ in decoded[names.TOPIC_IMU]] == [s.stamp_ns for s in imu]
    assert [_xyz(m.angular_velocity) for _, m in decoded[names.TOPIC_IMU]] == [s.gyro_rad_s for s in imu]
    act = decoded[names.TOPIC_ACTUATORS][3][1]
    assert tuple(act.name) == names.ACTUATOR_NAMES
    assert tuple(act.position) == _by_topic(flight, names.TOPIC_ACTUATORS)[3].positions
    assert [m.data for _, m in decoded[names.TOPIC_MODE]] == ["HOVER", "FT_A"]
    odom = decoded[names.TOPIC_GROUND_TRUTH][0][1]
    assert odom.child_frame_id == names.BODY_FRAME and odom.header.frame_id == names.WORLD_FRAME

    for path in (folder, folder / "hover_0.mcap"):
        with AnyReader([path], default_typestore=store) as reader:
            assert {c.topic: c.msgtype for c in reader.connections} == names.TOPIC_TYPES
            poses = [reader.deserialize(raw, c.msgtype)
                     for c, _t, raw in reader.messages()
                     if c.topic == names.TOPIC_MOCAP_POSE]
        expected = _by_topic(flight, names.TOPIC_MOCAP_POSE)
        assert [_xyz(p.pose.position) for p in poses] == [s.position_m for s in expected]
        assert [_wxyz(p.pose.orientation) for p in poses] == [s.quaternion_wxyz for s in expected]


def test_mcap_ros2_reads_the_files(folder: Path, bare: Path, flight: list) -> None:
    from mcap_ros2.reader import read_ros2_messages

    for path in (folder / "hover_0.mcap", bare):
        seen: dict[str, list] = {}
        for m in read_ros2_messages(str(path)):
            assert m.schema.encoding == "ros2msg" and m.channel.message_encoding == "cdr"
            assert m.schema.name == names.TOPIC_TYPES[m.channel.topic]
            seen.setdefault(m.channel.topic, []).append(m.ros_msg)
        assert {t: len(v) for t, v in seen.items()} == {
            t: len(_by_topic(flight, t)) for t in names.TOPIC_TYPES}
        mags = _by_topic(flight, names.TOPIC_MAG)
        assert [_xyz(m.magnetic_field) for m in seen[names.TOPIC_MAG]] == [s.field_t for s in mags]
        clock = seen[names.TOPIC_CLOCK][-1].clock
        assert _stamp(clock) == _by_topic(flight, names.TOPIC_CLOCK)[-1].stamp_ns


def test_mcap_header_and_channels(bare: Path) -> None:
    from mcap.reader import make_reader

    with open(bare, "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.chunk_count >= 1 and len(summary.chunk_indexes) >= 1
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        for schema in summary.schemas.values():
            assert schema.data.decode() == cdr.MSGDEFS[schema.name]


def test_iter_raw_is_in_log_time_order(tmp_path: Path) -> None:
    # Stamps out of order across topics and across chunks (tiny chunks).
    samples = []
    for i in range(300):
        samples.append((names.TOPIC_IMU, ImuSample(i * 1000 + 500, (i, 0, 0), (0, 0, 0))))
        samples.append((names.TOPIC_MAG, MagSample(i * 1000 - (7000 if i > 10 else 0), (i, 0, 0))))
    path = _write(tmp_path / "r.mcap", samples, chunk_size=512)
    raw = list(iter_raw(path))
    times = [t for _topic, _type, t, _p in raw]
    assert len(raw) == len(samples) and times == sorted(times)
    assert sorted(times) == sorted(s.stamp_ns for _, s in samples)
    only_mag = list(iter_raw(path, topics=[names.TOPIC_MAG]))
    assert {r[0] for r in only_mag} == {names.TOPIC_MAG} and len(only_mag) == 300
    assert all(r[1] == cdr.MAGNETIC_FIELD for r in only_mag)
    assert [cdr.decode_mag(r[3]).stamp_ns for r in only_mag] == [r[2] for r in only_mag]


def test_write_raw_and_unknown_types(tmp_path: Path, ros: object) -> None:
    from sensor_msgs.msg import BatteryState, JointState

    battery = BatteryState()
    battery.voltage = 15.2
    js = JointState()  # a foreign actuator message: other order, one joint missing
    js.name = ["wing_starboard", "motor_port", "motor_starboard", "flap_port", "flap_starboard"]
    js.position = [0.2, 0.6, 0.7, 0.1, -0.1]
    path = tmp_path / "raw"
    with RecordingWriter(path) as writer:
        writer.write_raw(names.TOPIC_BATTERY, "sensor_msgs/msg/BatteryState", 10,
                         ros.serialize(battery))  # type: ignore[attr-defined]
        writer.write_raw(names.TOPIC_ACTUATORS, cdr.JOINT_STATE, 20, ros.serialize(js))  # type: ignore[attr-defined]
        writer.write(names.TOPIC_ACTUATORS, ActuatorSample(30, (1, 2, 3, 4, 5, 6)))
        with pytest.raises(ValueError, match="unknown message type"):
            writer.write_raw("/x", "no_pkg/msg/Nothing", 0, b"\x00\x01\x00\x00")
        with pytest.raises(ValueError, match="Imu"):
            writer.write_raw(names.TOPIC_IMU, cdr.STRING, 0, cdr.encode(ModeSample(0, "x")))
    with pytest.warns(RecordingWarning) as caught:
        rec = read_recording(path)
    text = " ".join(str(w.message) for w in caught)
    # BatteryState has a codec now (imported recordings), so it is no "no decoder" warning.
    assert "wing_port" in text and "/thor/battery" not in text
    assert rec.topics[names.TOPIC_BATTERY] == ("sensor_msgs/msg/BatteryState", 1)
    assert np.array_equal(rec.actuators.positions,
                          [[0.6, 0.7, 0.1, -0.1, np.nan, 0.2], [1, 2, 3, 4, 5, 6]], equal_nan=True)
    assert rec.missing_required == (names.TOPIC_IMU, names.TOPIC_MAG, names.TOPIC_MOCAP_POSE)
    assert rec.imu.gyro.shape == (0, 3) and rec.mode is None and rec.ground_truth is None
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    with Reader(path) as reader:
        (conn,) = [c for c in reader.connections if c.topic == names.TOPIC_BATTERY]
        (_c, _t, raw), = list(reader.messages([conn]))
        assert get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(raw, conn.msgtype).voltage == pytest.approx(15.2)


def test_writer_refuses_misuse(tmp_path: Path) -> None:
    path = tmp_path / "w"
    writer = RecordingWriter(path)
    with pytest.raises(ValueError, match="/thor/imu"):
        writer.write(names.TOPIC_IMU, MagSample(0, (0, 0, 0)))
    writer.write("/thor/setpoint/pose", PoseSample(0, (0, 0, 0), (1, 0, 0, 0)))
    with pytest.raises(ValueError, match="PoseStamped"):
        writer.write("/thor/setpoint/pose", MagSample(0, (0, 0, 0)))
    with pytest.raises(TypeError):
        writer.write(names.TOPIC_IMU, object())  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="negative"):
        writer.write(names.TOPIC_CLOCK, ClockSample(-1))
    writer.close()
    writer.close()  # idempotent
    with pytest.raises(ValueError, match="closed"):
        writer.write(names.TOPIC_CLOCK, ClockSample(1))
    with pytest.raises(FileExistsError):
        RecordingWriter(path)
    with pytest.raises(FileExistsError):
        RecordingWriter(path / "w_0.mcap")
    assert read_recording(path).topics == {"/thor/setpoint/pose": (cdr.POSE_STAMPED, 1)}


def test_writer_closes_on_exception(tmp_path: Path) -> None:
    with pytest.raises(RuntimeError, match="boom"):
        with RecordingWriter(tmp_path / "e") as writer:
            writer.write(names.TOPIC_CLOCK, ClockSample(5))
            raise RuntimeError("boom")
    assert (tmp_path / "e" / METADATA_FILE).is_file()
    assert read_recording(tmp_path / "e").topics == {names.TOPIC_CLOCK: (cdr.CLOCK, 1)}


# -- bad inputs -------------------------------------------------------------------------

def _foreign_mcap(path: Path, topic: str, type_name: str, payloads: list[bytes],
                  log_times: list[int] | None = None, **writer_options: object) -> Path:
    """An MCAP written by the mcap library directly, as another tool would."""
    with open(path, "wb") as f:
        writer = McapWriter(f, **writer_options)  # type: ignore[arg-type]
        writer.start(profile="ros2", library="test")
        schema = writer.register_schema(type_name, "ros2msg", cdr.MSGDEFS[type_name].encode())
        channel = writer.register_channel(topic, "cdr", schema)
        for i, payload in enumerate(payloads):
            t = i if log_times is None else log_times[i]
            writer.add_message(channel, t, payload, t)
        writer.finish()
    return path


def test_unchunked_foreign_file_is_read_in_log_time_order(tmp_path: Path) -> None:
    from mcap.writer import CompressionType

    stamps = [5, 3, 9, 1, 7]
    path = _foreign_mcap(tmp_path / "flat.mcap", names.TOPIC_MAG, cdr.MAGNETIC_FIELD,
                         [cdr.encode(MagSample(t, (t, 0, 0))) for t in stamps], stamps,
                         use_chunking=False, compression=CompressionType.NONE)
    assert [t for _topic, _type, t, _p in iter_raw(path)] == sorted(stamps)
    rec = read_recording(path)
    assert rec.mag.stamp_ns.tolist() == sorted(stamps) and rec.mag.field[:, 0].tolist() == sorted(stamps)


def test_corrupt_chunk_is_skipped_with_a_warning(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    samples = [(names.TOPIC_IMU, ImuSample(i, (i, 0, 0), (0, 0, 0))) for i in range(1000)]
    path = _write(tmp_path / "ok.mcap", samples, chunk_size=4096)
    with open(path, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes  # type: ignore[union-attr]
    assert len(chunks) > 3
    data = bytearray(path.read_bytes())
    # Chunk record: opcode, length, 3 x u64, u32 crc, "zstd" string, u64 length, data.
    data[chunks[1].chunk_start_offset + 9 + 28 + 8 + 8 + 20] ^= 0xFF
    (bad := tmp_path / "bad.mcap").write_bytes(bytes(data))
    with pytest.warns(RecordingWarning, match="chunk at byte"):
        rec = read_recording(bad)
    read = rec.imu.stamp_ns.tolist()
    missing = sorted(set(range(1000)) - set(read))
    assert read == sorted(read) and 0 < len(missing) < 200
    assert missing == list(range(missing[0], missing[-1] + 1))  # exactly one chunk's worth
    assert len(rec.problems) == 1 and not rec.truncated


def test_bad_inputs_raise_recording_error_naming_the_file(tmp_path: Path) -> None:
    cases: dict[str, Path] = {}
    cases["no such file"] = tmp_path / "missing.mcap"
    (text := tmp_path / "notes.mcap").write_text("hello, this is not MCAP at all")
    cases["not an MCAP"] = text
    (empty := tmp_path / "empty.mcap").write_bytes(b"")
    cases["empty"] = empty
    (folder := tmp_path / "nothing_here").mkdir()
    (folder / "readme.txt").write_text("x")
    cases["no .mcap"] = folder
    cases["/thor/imu has type std_msgs/msg/String"] = _foreign_mcap(
        tmp_path / "foreign.mcap", names.TOPIC_IMU, cdr.STRING, [cdr.encode(ModeSample(0, "x"))])
    cases["Imu.*malformed"] = _foreign_mcap(
        tmp_path / "garbage.mcap", names.TOPIC_IMU, cdr.IMU, [b"\x00\x01\x00\x00" + b"\x01" * 20])
    good = _write(tmp_path / "good", [(names.TOPIC_CLOCK, ClockSample(1))])
    (good / "good_0.mcap").rename(good / "moved.mcap")
    cases["good_0.mcap"] = good
    (sqlite := tmp_path / "sqlite").mkdir()
    (sqlite / METADATA_FILE).write_text(yaml.safe_dump({"rosbag2_bagfile_information": {
        "storage_identifier": "sqlite3", "relative_file_paths": ["x.db3"]}}))
    cases["sqlite3"] = sqlite
    (broken := tmp_path / "broken").mkdir()
    (broken / METADATA_FILE).write_text("just: [unbalanced")
    cases["not rosbag2 metadata"] = broken
    for what, path in cases.items():
        # iter_raw passes payloads through undecoded: a garbage payload is the player's.
        for read in (read_recording,) if "malformed" in what else (read_recording, iter_raw):
            with pytest.raises(RecordingError, match=what) as info:
                list(read(path)) if read is iter_raw else read(path)
            assert str(path) in str(info.value) or path.name in str(info.value), (what, info.value)
    # iter_raw checks at once, before iterating.
    with pytest.raises(RecordingError):
        iter_raw(tmp_path / "missing.mcap")


def test_truncated_file_is_read_up_to_its_last_complete_chunk(tmp_path: Path) -> None:
    samples = [(names.TOPIC_IMU, ImuSample(i, (i, 0, 0), (0, 0, 0))) for i in range(2000)]
    path = _write(tmp_path / "full.mcap", samples, chunk_size=4096)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:len(data) // 2])
    with pytest.warns(RecordingWarning, match="truncated"):
        rec = read_recording(cut)
    n = len(rec.imu.t)
    assert rec.truncated and 0 < n < 2000
    assert rec.imu.stamp_ns.tolist() == list(range(n))  # a prefix, nothing lost inside it
    assert rec.imu.gyro[:, 0].tolist() == list(range(n))
    with pytest.warns(RecordingWarning, match="cut.mcap"):
        assert len(list(iter_raw(cut))) == n
    # Cut inside the summary: all data is there.
    (summary_cut := tmp_path / "summary_cut.mcap").write_bytes(data[:-40])
    with pytest.warns(RecordingWarning, match="summary"):
        assert len(read_recording(summary_cut).imu.t) == 2000


def _messages_by_rosbags(folder: Path) -> dict[str, int]:
    from rosbags.rosbag2 import Reader

    with Reader(folder) as reader:
        return {c.topic: sum(1 for _ in reader.messages([c])) for c in reader.connections}


def test_copy_of_a_flushed_open_writer_holds_everything_flushed(tmp_path: Path) -> None:
    writer = RecordingWriter(tmp_path / "live", chunk_size=2048)
    for i in range(500):
        writer.write(names.TOPIC_IMU, ImuSample(i * 1000, (i, 0, 0), (0, 0, 0)))
    writer.flush()
    snapshot = tmp_path / "snapshot"
    snapshot.mkdir()
    shutil.copy(writer.mcap_path, snapshot / "snapshot_0.mcap")
    writer.write(names.TOPIC_IMU, ImuSample(10**9, (0, 0, 0), (0, 0, 0)))
    writer.close()
    with pytest.warns(RecordingWarning):
        rec = read_recording(snapshot)
    assert rec.truncated and rec.imu.stamp_ns.tolist() == [i * 1000 for i in range(500)]
    report = recover(snapshot)
    assert report.message_count == 500 and report.repaired == (snapshot / "snapshot_0.mcap",)
    assert _messages_by_rosbags(snapshot) == {names.TOPIC_IMU: 500}


def _indexed_mcap_messages(path: Path) -> list[int]:
    """Log times read through the mcap library's seeking reader (it uses the summary's chunk
    indexes when there are some)."""
    from mcap.reader import SeekingReader

    with open(path, "rb") as f:
        reader = SeekingReader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes, "no chunk index in the summary"
        return [m.log_time for _s, _c, m in reader.iter_messages(log_time_order=False)]


def test_killed_writer_is_readable_by_foreign_readers_and_recoverable(tmp_path: Path) -> None:
    folder = tmp_path / "killed"
    script = textwrap.dedent(f"""
        import os
        from thor_msgs_py import names
        from thor_msgs_py.recording import RecordingWriter
        from thor_msgs_py.samples import ImuSample, ModeSample
        writer = RecordingWriter({str(folder)!r}, chunk_size=4096)
        writer.write(names.TOPIC_MODE, ModeSample(0, "HOVER"))
        for i in range(3000):
            writer.write(names.TOPIC_IMU, ImuSample(i * 2_000_000, (i, 0.0, 0.0), (0.0, 0.0, 9.81)))
        os._exit(0)  # no close: as if killed
    """)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    subprocess.run([sys.executable, "-c", script], check=True, env=env, timeout=60)
    mcap_file = folder / "killed_0.mcap"
    # written at the start and kept up to date: the folder is a rosbag2 bag as it is
    assert mcap_file.is_file() and (folder / METADATA_FILE).is_file()

    with pytest.warns(RecordingWarning) as caught:
        rec = read_recording(folder)
    assert "did not close it" in " ".join(str(w.message) for w in caught)
    n = len(rec.imu.t)
    assert rec.truncated and 2800 < n < 3000  # every 4 KiB chunk but the open one
    assert rec.imu.stamp_ns.tolist() == [i * 2_000_000 for i in range(n)]
    assert rec.mode is not None and rec.mode.mode == ["HOVER"]
    # foreign readers open it unrepaired and read the same messages
    assert _messages_by_rosbags(folder) == {names.TOPIC_MODE: 1, names.TOPIC_IMU: n}
    assert sorted(_indexed_mcap_messages(mcap_file)) == [0] + [i * 2_000_000 for i in range(n)]
    from mcap_ros2.reader import read_ros2_messages

    assert sum(1 for _ in read_ros2_messages(str(mcap_file))) == n + 1

    report = recover(folder)
    assert report.repaired == (mcap_file,) and report.message_count == n + 1
    assert report.kept == (folder / "killed_0.mcap.damaged",) and report.kept[0].is_file()
    assert _messages_by_rosbags(folder) == {names.TOPIC_MODE: 1, names.TOPIC_IMU: n}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        again = read_recording(folder)
    assert np.array_equal(again.imu.gyro, rec.imu.gyro) and not again.truncated
    # Recovering a complete recording changes nothing.
    before = mcap_file.read_bytes()
    assert recover(folder).repaired == () and mcap_file.read_bytes() == before


def test_every_state_of_an_open_writer_is_a_readable_recording(tmp_path: Path) -> None:
    """Copies of the file taken after every chunk (and before the first): each opens in the
    foreign readers with the messages of the chunks finished so far."""
    writer = RecordingWriter(tmp_path / "live.mcap", chunk_size=1024)
    snapshots = [writer.mcap_path.read_bytes()]
    written = 0
    for i in range(400):
        writer.write(names.TOPIC_MAG, MagSample(i, (float(i), 0.0, 0.0)))
        written += 1
        data = writer.mcap_path.read_bytes()
        if data != snapshots[-1]:
            snapshots.append(data)
    writer.close()
    assert len(snapshots) > 10
    previous = -1
    for k, data in enumerate(snapshots):
        (copy := tmp_path / f"copy{k}.mcap").write_bytes(data)
        from mcap.reader import make_reader

        with open(copy, "rb") as f:
            stamps = [m.log_time for _s, _c, m in make_reader(f).iter_messages()]
        assert stamps == list(range(len(stamps))) and len(stamps) > previous
        previous = len(stamps)
        with pytest.warns(RecordingWarning, match="did not close it"):
            assert read_recording(copy).mag.stamp_ns.tolist() == stamps
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(read_recording(writer.mcap_path).mag.t) == written


def test_recover_refuses_a_file_with_nothing_to_recover(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    (junk := tmp_path / "junk.mcap").write_bytes(b"\x89MCAP0\r\n" + rng.bytes(100_000))
    with pytest.raises(RecordingError, match="not an MCAP file"):
        recover(junk)
    # a whole header record, then a record cut short: truncated, with no message in it
    data = _write(tmp_path / "h.mcap", [(names.TOPIC_CLOCK, ClockSample(1))]).read_bytes()
    (header_length,) = struct.unpack_from("<Q", data, 9)
    end_of_header = 8 + 9 + header_length
    (cut := tmp_path / "cut.mcap").write_bytes(data[:end_of_header] + b"\x06" + b"\xff" * 8)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    with pytest.raises(RecordingError, match="recovered nothing") as info:
        recover(cut)
    assert "cut.mcap" in str(info.value)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
    # the command line says so in one line and exits non-zero
    proc = subprocess.run([sys.executable, "-c", "import sys; from thor_msgs_py.record import recover_main; "
                           "sys.exit(recover_main(sys.argv[1:]))", str(junk)],
                          capture_output=True, text=True, timeout=60,
                          env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"))
    assert proc.returncode == 1 and proc.stdout == ""
    assert len(proc.stderr.strip().splitlines()) == 1 and "junk.mcap" in proc.stderr


def test_recover_a_bare_file(tmp_path: Path) -> None:
    samples = [(names.TOPIC_MAG, MagSample(i, (i, 0, 0))) for i in range(1000)]
    data = _write(tmp_path / "a.mcap", samples, chunk_size=1024).read_bytes()
    (cut := tmp_path / "b.mcap").write_bytes(data[:len(data) * 2 // 3])
    with pytest.warns(RecordingWarning):
        n = len(read_recording(cut).mag.t)
    report = recover(cut, keep_damaged=False)
    assert report.message_count == n and report.kept == ()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.mcap", "b.mcap"]
    from mcap_ros2.reader import read_ros2_messages

    assert [m.ros_msg.magnetic_field.x for m in read_ros2_messages(str(cut))] == list(range(n))


def test_core_modules_import_without_rclpy() -> None:
    code = ("import sys; sys.modules['rclpy'] = None\n"
            "import thor_msgs_py.samples, thor_msgs_py.cdr, thor_msgs_py.recording\n"
            "assert 'rclpy' not in [m for m in sys.modules if sys.modules[m] is not None]\n")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_recorder_logs_unstamped_messages_at_the_newest_of_clock_and_tick(tmp_path):
    """/clock and the lockstep tick are both clocks for the recorder: when one stream is held
    back (a missed sample waiting for its repair) the other keeps the mode on time."""
    from thor_msgs_py import topics_ext
    from thor_msgs_py.convert import SimTick, encode_tick
    from thor_msgs_py.record import RecorderConfig, RecordingSink

    out = tmp_path / "rec"
    sink = RecordingSink(RecorderConfig(out=str(out)))
    mode_t, tick_t, clock_t = "std_msgs/msg/String", "std_msgs/msg/Int64MultiArray", "rosgraph_msgs/msg/Clock"

    def tick(ns: int) -> bytes:
        return encode_tick(SimTick(ns, ns - 2_000_000, -1, -1, True))

    sink.write(names.TOPIC_MODE, mode_t, "none", cdr.encode(ModeSample(0, "HOVER")))  # before any clock: waits
    sink.write(names.TOPIC_CLOCK, clock_t, "clock", cdr.encode(ClockSample(4_000_000)))
    sink.write(topics_ext.TOPIC_SIM_TICK, tick_t, "none", tick(4_000_000))
    sink.write(topics_ext.TOPIC_SIM_TICK, tick_t, "none", tick(8_000_000))  # /clock 8 ms held back
    sink.write(names.TOPIC_MODE, mode_t, "none", cdr.encode(ModeSample(0, "FT_A")))
    sink.write(names.TOPIC_CLOCK, clock_t, "clock", cdr.encode(ClockSample(8_000_000)))
    sink.write(names.TOPIC_CLOCK, clock_t, "clock", cdr.encode(ClockSample(12_000_000)))  # tick 12 ms held back
    sink.write(names.TOPIC_MODE, mode_t, "none", cdr.encode(ModeSample(0, "FT_B")))
    sink.write(topics_ext.TOPIC_SIM_TICK, tick_t, "none", b"\x00\x01\x00\x00garbage")  # not a tick: not a clock
    sink.write(names.TOPIC_MODE, mode_t, "none", cdr.encode(ModeSample(0, "CRUISE")))
    sink.close()
    got = [(topic, t) for topic, _type, t, _p in iter_raw(out)]
    modes = [t for topic, t in got if topic == names.TOPIC_MODE]
    ticks = [t for topic, t in got if topic == topics_ext.TOPIC_SIM_TICK]
    assert modes == [4_000_000, 8_000_000, 12_000_000, 12_000_000]
    assert ticks == [4_000_000, 8_000_000, 12_000_000]  # each at its own time; the bad one at the newest clock
