"""Sample <-> rclpy message converters: round trips, and agreement with the recording codec."""
from __future__ import annotations

import math

import numpy as np
import pytest

import thor_msgs_py.env  # noqa: F401  (before rclpy)
from rclpy.serialization import deserialize_message, serialize_message

from thor_msgs_py import cdr, convert, names, qos, topics_ext
from thor_msgs_py.samples import (
    ActuatorSample, ClockSample, ImuSample, MagSample, ModeSample, OdomSample, PoseSample,
)


def _unit_quat(rng):
    q = rng.normal(size=4)
    return tuple(q / np.linalg.norm(q))


def _samples(rng):
    t = int(rng.integers(0, 10**12))
    q = _unit_quat(rng)
    return [
        ImuSample(t, rng.normal(size=3), rng.normal(size=3), None),
        ImuSample(t + 1, rng.normal(size=3), rng.normal(size=3), _unit_quat(rng)),
        MagSample(t, rng.normal(size=3) * 1e-5),
        PoseSample(t, rng.normal(size=3), q),
        ActuatorSample(t, rng.uniform(-1, 1, size=6)),
        OdomSample(t, rng.normal(size=3), q, rng.normal(size=3), rng.normal(size=3)),
        ClockSample(t),
    ]


FROM = {
    ImuSample: convert.imu_from_msg, MagSample: convert.mag_from_msg, PoseSample: convert.pose_from_msg,
    ActuatorSample: convert.actuators_from_msg, OdomSample: convert.odom_from_msg,
    ClockSample: convert.clock_from_msg,
}


def _close(a, b):
    for fa, fb in zip(a.__slots__, b.__slots__):
        va, vb = getattr(a, fa), getattr(b, fb)
        if isinstance(va, tuple):
            assert vb is not None and np.allclose(va, vb, rtol=0, atol=1e-12), (fa, va, vb)
        else:
            assert va == vb, (fa, va, vb)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_round_trip_sample_message_sample(seed):
    for s in _samples(np.random.default_rng(seed)):
        back = FROM[type(s)](convert.to_msg(s))
        _close(s, back)


@pytest.mark.parametrize("seed", [3, 4])
def test_rclpy_serialisation_agrees_with_the_recording_codec(seed):
    """A message the nodes publish decodes with cdr to the same sample, and a cdr payload
    deserialises with rclpy to a message that converts to the same sample."""
    for s in _samples(np.random.default_rng(seed)):
        msg = convert.to_msg(s)
        type_name = cdr.SAMPLE_TYPE_NAMES[type(s)]
        _close(s, cdr.decode(type_name, serialize_message(msg)))
        _close(s, FROM[type(s)](deserialize_message(cdr.encode(s), type(msg))))


def test_imu_without_orientation_follows_rep145():
    m = convert.imu_to_msg(ImuSample(5, (0, 0, 1), (0, 0, 9.8), None))
    assert m.orientation_covariance[0] == -1.0
    assert m.header.frame_id == names.BODY_FRAME
    assert convert.imu_from_msg(m).orientation_wxyz is None


def test_odometry_twist_is_in_the_child_frame():
    # yaw +90 deg: world +x velocity is body -y
    q = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))
    m = convert.odom_to_msg(OdomSample(0, (0, 0, 1), q, (1.0, 0, 0), (0, 0, 30.0)))
    lin = m.twist.twist.linear
    assert (m.header.frame_id, m.child_frame_id) == (names.WORLD_FRAME, names.BODY_FRAME)
    assert np.allclose([lin.x, lin.y, lin.z], [0.0, -1.0, 0.0], atol=1e-12)


def test_joint_state_is_reordered_by_name_and_missing_is_nan():
    from sensor_msgs.msg import JointState

    m = JointState(name=["wing_starboard", "motor_port"], position=[1.5, 0.4])
    s = convert.actuators_from_msg(m)
    assert s.positions[0] == 0.4 and s.positions[5] == 1.5
    assert all(math.isnan(v) for v in s.positions[1:5])
    with pytest.raises(ValueError, match="positions"):
        convert.actuators_from_msg(JointState(name=["motor_port", "flap_port"], position=[0.1]))


def test_mode_and_project_types_round_trip():
    assert convert.mode_from_msg(convert.mode_to_msg(ModeSample(7, "FT_A")), 7) == ModeSample(7, "FT_A")
    tick = convert.SimTick(4_000_000, 2_000_000, -1, 0, lockstep=False)
    assert convert.tick_from_msg(convert.tick_to_msg(tick)) == tick
    sp = convert.BodyRateSetpoint(12, (float("nan"), float("nan"), 31.0))
    back = convert.setpoint_from_msg(convert.setpoint_to_msg(sp))
    assert back.stamp_ns == 12 and back.rate_rad_s[2] == 31.0 and math.isnan(back.rate_rad_s[0])
    d = convert.Diagnostic(3 * 10**9 + 5, "thor_sim", "WARN", "late", (("timeouts", "2"),))
    assert convert.diagnostics_from_msg(convert.diagnostic_to_msg(d)) == [d]
    with pytest.raises(ValueError, match="level"):
        convert.diagnostic_to_msg(convert.Diagnostic(0, "x", "BAD"))
    with pytest.raises(ValueError, match="5 or 6 values"):
        from std_msgs.msg import Int64MultiArray
        convert.tick_from_msg(Int64MultiArray(data=[1, 2]))


def test_negative_stamp_keeps_nanosec_in_range():
    t = convert.time_msg(-1)
    assert (t.sec, t.nanosec) == (-1, 999_999_999)
    assert convert.stamp_ns(t) == -1


def test_every_graph_topic_has_an_installed_type_and_a_qos():
    for topic, type_name in topics_ext.ALL_TOPIC_TYPES.items():
        cls = convert.topic_class(topic)
        assert f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}" == type_name
        assert qos.publisher_qos(topic).depth >= 1
    assert qos.publisher_qos(names.TOPIC_MODE).durability.name == "TRANSIENT_LOCAL"
    assert qos.SENSOR_SUB.reliability.name == "BEST_EFFORT"
    assert qos.COMMAND.reliability.name == "RELIABLE"
    with pytest.raises(ValueError, match="not installed"):
        convert.message_class("nosuch_msgs/msg/Thing")
    with pytest.raises(ValueError, match="package/msg/Name"):
        convert.message_class("Imu")
    with pytest.raises(TypeError, match="no message converter"):
        convert.to_msg(object())


def test_status_values_formats_dataclass_fields():
    from thor_control.yaw_rate import YawRateStatus

    vals = dict(convert.status_values(YawRateStatus(output=0.5, saturated=True)))
    assert vals["output"] == "0.5" and vals["saturated"] == "True"


@pytest.mark.parametrize("seed", [5, 6])
def test_what_the_nodes_publish_raw_is_the_message_rclpy_would_send(seed):
    """to_wire's bytes deserialise (rclpy) to the message to_msg builds, field by field, and
    from_wire decodes rclpy's serialisation of it to the same sample: publishing raw changes
    nothing a subscriber sees."""
    rng = np.random.default_rng(seed)
    topic_of = {ImuSample: names.TOPIC_IMU, MagSample: names.TOPIC_MAG, PoseSample: names.TOPIC_MOCAP_POSE,
                ActuatorSample: names.TOPIC_ACTUATORS, OdomSample: names.TOPIC_GROUND_TRUTH,
                ClockSample: names.TOPIC_CLOCK}
    for s in _samples(rng):
        wire, msg = convert.to_wire(s), convert.to_msg(s)
        assert isinstance(wire, bytes)
        assert deserialize_message(wire, type(msg)) == msg
        _close(s, convert.from_wire(topic_of[type(s)], serialize_message(msg)))
    for tick in (convert.SimTick(4_000_000, 2_000_000, -1, 0, lockstep=False),
                 convert.SimTick(-5, int(rng.integers(0, 2**62)), 3, 4, True),
                 convert.SimTick(8_000_000, 6_000_000, 0, 4_000_000, True, convert.flight_key("ab12cd34ef56"))):
        wire = convert.to_wire(tick)
        assert deserialize_message(wire, type(convert.to_msg(tick))) == convert.to_msg(tick)
        assert convert.from_wire(topics_ext.TOPIC_SIM_TICK, serialize_message(convert.to_msg(tick))) == tick
    # the rare types still go as messages
    mode = ModeSample(1, "HOVER")
    assert convert.to_wire(mode) == convert.to_msg(mode)


def test_a_tick_with_a_layout_or_the_wrong_length_is_decoded_or_refused():
    from std_msgs.msg import Int64MultiArray, MultiArrayDimension
    m = Int64MultiArray(data=[1, 2, 3, 4, 1])
    m.layout.dim = [MultiArrayDimension(label="x", size=5, stride=5)]
    assert convert.decode_tick(serialize_message(m)) == convert.SimTick(1, 2, 3, 4, True)
    with pytest.raises(ValueError, match="5 or 6 values"):
        convert.decode_tick(serialize_message(Int64MultiArray(data=[1, 2])))
    with pytest.raises(ValueError, match="Int64MultiArray"):
        convert.decode_tick(b"\x00\x01\x00\x00\x01")
    with pytest.raises(ValueError):
        convert.from_wire(names.TOPIC_IMU, b"\x00\x01\x00\x00" + b"\x00" * 7)


def test_commands_carry_the_flight_id_in_the_frame_id_and_decode_with_it():
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    sample = ActuatorSample(123_456_789_012, (0.1, 0.2, 0.3, 0.4, 0.5, 0.6))
    ours, none = convert.CommandCodec("ab12cd34ef56"), convert.CommandCodec("")
    wire = ours.encode(sample)
    msg = deserialize_message(wire, JointState)  # a standard JointState for every other reader
    assert msg.header.frame_id == "ab12cd34ef56" and list(msg.position) == list(sample.positions)
    assert list(msg.name) == list(names.ACTUATOR_NAMES)
    assert ours.decode(wire) == (sample, "ab12cd34ef56")
    assert none.decode(wire) == (sample, "ab12cd34ef56")  # another codec still reads the sender's id
    assert none.encode(sample) == cdr.encode_actuators(sample)  # no id: the recordings' bytes
    assert ours.decode(serialize_message(msg)) == (sample, "ab12cd34ef56")
    assert convert.flight_key("") == 0 and convert.flight_key("a") != convert.flight_key("b")
    assert 0 < convert.flight_key("ab12cd34ef56") < 2**63
    for bad in ("has space", "x" * 65, "semi;colon"):
        with pytest.raises(ValueError, match="flight id"):
            convert.CommandCodec(bad)


class _FakePub:
    """A publisher whose readers acknowledge (or, stopped, never do)."""

    def __init__(self, acks: bool = True) -> None:
        self.acks, self.calls = acks, []

    def wait_for_all_acked(self, timeout):
        self.calls.append(timeout.nanoseconds)
        return self.acks


def test_ack_gate_waits_per_topic_every_half_depth_and_counts_a_reader_that_never_catches_up():
    imu, clock = _FakePub(), _FakePub(acks=False)
    gate = qos.AckGate({names.TOPIC_IMU: imu, names.TOPIC_CLOCK: clock}, timeout_s=2.0)
    half = qos.PUB_DEPTH // 2
    published = {names.TOPIC_IMU: half - 1, names.TOPIC_CLOCK: half // 2}
    assert not gate.due(published)
    published[names.TOPIC_IMU] = half
    assert gate.due(published)
    gate.wait(published)
    # only the topic that reached half its depth waited, for the whole timeout
    assert len(imu.calls) == 1 and 1.9e9 < imu.calls[0] <= 2e9 and clock.calls == [] and gate.timeouts == {}
    assert not gate.due(published)
    published = {names.TOPIC_IMU: 2 * half, names.TOPIC_CLOCK: half}
    gate.wait(published)
    assert len(imu.calls) == 2 and len(clock.calls) == 1
    assert gate.timeouts == {names.TOPIC_CLOCK: 1} and gate.figures()["waits"] == 2
