"""The message pieces of imported recordings: JointState with any names, PointStamped,
BatteryState, an Imu with missing axes, and the import metadata.

Each new type is checked against rclpy's own serialisation in both directions, and the
recording that holds them against rosbags and the mcap reader.
"""
from __future__ import annotations

import json
import math
import os
import struct
from pathlib import Path

import numpy as np
import pytest
import yaml

from thor_msgs_py import cdr, names
from thor_msgs_py.recording import (
    METADATA_FILE,
    RecordingError,
    RecordingWriter,
    read_import_metadata,
    write_import_metadata,
)
from thor_msgs_py.samples import BatterySample, ImuSample, JointStateSample, PointSample

S = 1_000_000_000
NAN = float("nan")

SAMPLES = [
    JointStateSample(3 * S + 7, ("motor",), (0.625,)),
    JointStateSample(4, ("motor_a", "servo_with_a_long_name", "x"), (0.1, -0.3927, NAN)),
    JointStateSample(5, (), ()),
    PointSample(6, (0.25, -1.5, 1.0625)),
    BatterySample(7, 12.5, -3.25, 0.75),  # float32-exact values
    BatterySample(8, 11.0),  # current and percentage not logged
    ImuSample(9, (NAN, NAN, -56.25), (NAN, NAN, NAN), None),  # spin-rate-only log
    ImuSample(10, (NAN, NAN, NAN), (0.5, 0.0, 9.75), (1.0, 0.0, 0.0, 0.0)),
]


def _same(a: object, b: object) -> bool:
    """Equality with NaN equal to NaN."""
    if type(a) is not type(b):
        return False
    for field in a.__slots__:  # type: ignore[attr-defined]
        x, y = getattr(a, field), getattr(b, field)
        if isinstance(x, tuple) and x and isinstance(x[0], float):
            if not np.array_equal(np.array(x), np.array(y), equal_nan=True):
                return False
        elif isinstance(x, float):
            if not (x == y or (math.isnan(x) and math.isnan(y))):
                return False
        elif x != y:
            return False
    return True


def _decode(sample: object, payload: bytes) -> object:
    if isinstance(sample, JointStateSample):
        return cdr.decode_joint_state_sample(payload)
    return cdr.decode(cdr.SAMPLE_TYPE_NAMES[type(sample)], payload)


@pytest.mark.parametrize("sample", SAMPLES, ids=lambda s: type(s).__name__)
def test_round_trip(sample: object) -> None:
    assert _same(_decode(sample, cdr.encode(sample)), sample)  # type: ignore[arg-type]


@pytest.mark.parametrize("sample", SAMPLES, ids=lambda s: type(s).__name__)
def test_every_truncation_is_refused(sample: object) -> None:
    payload = cdr.encode(sample)  # type: ignore[arg-type]
    type_name = cdr.SAMPLE_TYPE_NAMES[type(sample)]
    for cut in range(len(payload)):
        with pytest.raises(RecordingError, match=type_name):
            _decode(sample, payload[:cut])


def test_imu_flags_a_missing_vector_and_decodes_a_flag_as_nan() -> None:
    def flags(sample: ImuSample) -> tuple[float, float]:
        payload = cdr.encode(sample)
        # After the 32-byte header: orientation 4d + cov 9d, angular_velocity 3d + cov 9d, ...
        return (struct.unpack_from("<d", payload, 4 + 32 + 16 * 8)[0],
                struct.unpack_from("<d", payload, 4 + 32 + 28 * 8)[0])

    assert flags(SAMPLES[6]) == (0.0, -1.0)  # one gyro axis present: a rate
    assert flags(SAMPLES[7]) == (-1.0, 0.0)
    full = cdr.encode(ImuSample(0, (1.0, 2.0, 3.0), (0.0, 0.0, 9.8)))
    assert struct.unpack_from("<d", full, 4 + 32 + 16 * 8)[0] == 0.0
    # A foreign message flagging "no rate" with zeros on the wire decodes as NaN.
    flagged = bytearray(full)
    struct.pack_into("<d", flagged, 4 + 32 + 16 * 8, -1.0)
    decoded = cdr.decode_imu(bytes(flagged))
    assert all(math.isnan(v) for v in decoded.gyro_rad_s) and decoded.specific_force_m_s2[2] == 9.8


def test_joint_state_sample_validates() -> None:
    with pytest.raises(ValueError, match="duplicate"):
        JointStateSample(0, ("motor", "motor"), (0.0, 0.0))
    with pytest.raises(ValueError, match="positions"):
        JointStateSample(0, ("motor",), (0.0, 1.0))
    with pytest.raises(ValueError, match="names"):
        JointStateSample(0, "motor", (0.0,) * 5)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="voltage"):
        BatterySample(0, "high")  # type: ignore[arg-type]
    # THOR's six decode through the general path too, and the THOR decoder maps by name.
    six = JointStateSample(1, names.ACTUATOR_NAMES, (0.5, 0.5, 0.1, -0.1, 0.26, 0.26))
    assert cdr.decode_actuators(cdr.encode(six)).positions == six.positions


# -- against rclpy ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def ros() -> object:
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    from geometry_msgs.msg import PointStamped
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import BatteryState, Imu, JointState

    class Ros:
        classes = {cdr.JOINT_STATE: JointState, cdr.POINT_STAMPED: PointStamped,
                   cdr.BATTERY_STATE: BatteryState, cdr.IMU: Imu}
        serialize = staticmethod(serialize_message)
        deserialize = staticmethod(deserialize_message)

    return Ros


def _check_ros(msg: object, sample: object) -> None:
    m: object = msg
    assert m.header.stamp.sec * S + m.header.stamp.nanosec == sample.stamp_ns  # type: ignore[attr-defined]
    if isinstance(sample, JointStateSample):
        assert tuple(m.name) == sample.names
        assert np.array_equal(np.array(m.position, dtype=float), sample.positions, equal_nan=True)
        assert len(m.velocity) == 0 and len(m.effort) == 0
    elif isinstance(sample, PointSample):
        assert m.header.frame_id == names.WORLD_FRAME
        assert (m.point.x, m.point.y, m.point.z) == sample.position_m
    elif isinstance(sample, BatterySample):
        assert m.voltage == sample.voltage_v and m.present
        assert (m.current == sample.current_a) or (math.isnan(m.current) and math.isnan(sample.current_a))
        assert math.isnan(m.temperature) and math.isnan(m.capacity)
    elif isinstance(sample, ImuSample):
        got = (m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z)
        assert np.array_equal(got, sample.gyro_rad_s, equal_nan=True)
        no_gyro = all(math.isnan(v) for v in sample.gyro_rad_s)
        no_accel = all(math.isnan(v) for v in sample.specific_force_m_s2)
        assert (m.angular_velocity_covariance[0] == -1.0) == no_gyro
        assert (m.linear_acceleration_covariance[0] == -1.0) == no_accel
        assert (m.orientation_covariance[0] == -1.0) == (sample.orientation_wxyz is None)


@pytest.mark.parametrize("sample", SAMPLES, ids=lambda s: type(s).__name__)
def test_rclpy_reads_our_bytes_and_we_read_rclpy_bytes(ros: object, sample: object) -> None:
    cls = ros.classes[cdr.SAMPLE_TYPE_NAMES[type(sample)]]  # type: ignore[attr-defined]
    msg = ros.deserialize(cdr.encode(sample), cls)  # type: ignore[attr-defined,arg-type]
    _check_ros(msg, sample)
    again = ros.serialize(msg)  # type: ignore[attr-defined]
    assert _same(_decode(sample, again), sample)


def test_we_read_a_battery_state_built_by_rclpy(ros: object) -> None:
    from sensor_msgs.msg import BatteryState

    b = BatteryState()
    b.header.stamp.sec, b.header.frame_id = 2, "battery_frame"
    b.voltage, b.current, b.percentage = 15.5, -7.0, 0.5
    b.cell_voltage = [3.875] * 4
    b.location, b.serial_number = "slot 1", "SN42"
    assert cdr.decode_battery(ros.serialize(b)) == BatterySample(2 * S, 15.5, -7.0, 0.5)  # type: ignore[attr-defined]


# -- recordings holding them, and the import metadata -------------------------------------

META = {"source_file": "flight.mat", "source_format": "mat", "vehicle": "SAM-short",
        "mapping": {"actuators": ["motor"], "scale": 5e-7}, "gaps": [[1.0, 1.5]],
        "channels": {"position": True, "gyro": ["z"]}, "digits": "12345"}


def _write(path: Path, with_meta: bool = True) -> Path:
    with RecordingWriter(path) as rec:
        for i in range(5):
            t = S + i * 4_000_000
            rec.write(names.TOPIC_ACTUATORS, JointStateSample(t, ("motor",), (0.5 + 0.01 * i,)))
            rec.write(names.TOPIC_MOCAP_POSITION, PointSample(t, (0.0, 0.1 * i, 1.0)))
            rec.write(names.TOPIC_IMU, ImuSample(t, (NAN, NAN, -56.0), (NAN,) * 3))
            rec.write(names.TOPIC_BATTERY, BatterySample(t, 3.75))
        if with_meta:
            write_import_metadata(rec, META)
            with pytest.raises(ValueError, match="once"):
                write_import_metadata(rec, META)
    return path


def test_import_metadata_in_folder_and_bare_file(tmp_path: Path) -> None:
    folder = _write(tmp_path / "rec")
    assert read_import_metadata(folder) == META
    custom = yaml.safe_load((folder / METADATA_FILE).read_text())[
        "rosbag2_bagfile_information"]["custom_data"]
    assert json.loads(custom["thor_import"]) == META
    bare = _write(tmp_path / "bare.mcap")
    assert read_import_metadata(bare) == META  # the MCAP record, "12345" stays a string
    assert read_import_metadata(_write(tmp_path / "plain", with_meta=False)) is None
    with pytest.raises(RecordingError, match="no such"):
        read_import_metadata(tmp_path / "nothing")
    with RecordingWriter(tmp_path / "bad") as rec, pytest.raises(ValueError, match="JSON"):
        write_import_metadata(rec, {"x": float("nan")})


def test_rosbags_and_mcap_open_the_new_types(tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    folder = _write(tmp_path / "rec")
    with AnyReader([folder]) as reader:
        got: dict[str, list[object]] = {}
        for conn, _t, raw in reader.messages():
            got.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    assert [m.name for m in got[names.TOPIC_ACTUATORS]][0] == ["motor"]
    assert got[names.TOPIC_ACTUATORS][4].position[0] == pytest.approx(0.54)
    assert got[names.TOPIC_MOCAP_POSITION][3].point.y == pytest.approx(0.3)
    assert got[names.TOPIC_BATTERY][0].voltage == 3.75
    imu = got[names.TOPIC_IMU][0]
    assert imu.angular_velocity.z == -56.0 and math.isnan(imu.angular_velocity.x)
    assert imu.linear_acceleration_covariance[0] == -1.0
    with open(folder / "rec_0.mcap", "rb") as f:
        reader2 = make_reader(f, decoder_factories=[DecoderFactory()])
        decoded = {ch.topic: msg for _s, ch, _m, msg in reader2.iter_decoded_messages()}
        f.seek(0)
        records = list(make_reader(f).iter_metadata())
    assert decoded[names.TOPIC_BATTERY].voltage == 3.75
    assert decoded[names.TOPIC_MOCAP_POSITION].header.frame_id == names.WORLD_FRAME
    assert list(decoded[names.TOPIC_ACTUATORS].name) == ["motor"]
    assert "thor_import" in [r.name for r in records]
    assert json.loads(records[0].metadata["mapping"]) == META["mapping"]
