"""thor-import: each format on a fixture the test makes itself, the mapping loader, the
CLI's answers to bad inputs, and (when ../shared is there) the SAM development logs.

Fixtures: a PX4 ULog written to the ULog format spec (:mod:`ulog_writer`), a rosbag2
folder and a bare MCAP with foreign topic names and foreign (px4_msgs) schemas, a .mat in
the SAM G4 layout, and a CSV with units to convert.
"""
from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from thor_msgs_py import names
from thor_msgs_py.importers import ImportFailure, import_log, load_mapping
from thor_msgs_py.importers.cli import main as cli_main
from thor_msgs_py.importers.mapping import parse_mapping
from thor_msgs_py.recording import iter_raw, read_import_metadata
from thor_msgs_py import cdr

sys.path.insert(0, str(Path(__file__).parent))
from ulog_writer import ULogWriter  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data" / "monocopter-ocp"


def _topics(path: Path) -> dict[str, list[object]]:
    """Every message of a recording, decoded with the project's codec, by topic."""
    out: dict[str, list[object]] = {}
    for topic, type_name, log_ns, payload in iter_raw(path):
        if type_name == cdr.JOINT_STATE:
            msg: object = cdr.decode_joint_state_sample(payload)
        else:
            msg = cdr.decode(type_name, payload, log_ns)
        assert getattr(msg, "stamp_ns", log_ns) == log_ns or topic == names.TOPIC_MODE
        out.setdefault(topic, []).append(msg)
    return out


def _rotate(q: tuple[float, ...], v: tuple[float, float, float]) -> np.ndarray:
    w, x, y, z = q
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    return r @ np.array(v)


# =======================================================================================
# PX4 ULog

PSI = math.radians(30.0)  # NED yaw: 30 deg clockwise from north seen from above


def _q_ned_yaw(psi: float) -> list[float]:
    return [math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)]


def _make_ulog(path: Path) -> tuple[Path, list[int]]:
    """10 s of THOR on PX4: 2 s on the ground with the motors off, then flying.

    sensor_combined at 200 Hz with a 0.5 s gap at 6.0 s and every 50th interval three
    times as long (jitter); vehicle_attitude and vehicle_mocap_odometry at 100 Hz;
    actuator_outputs at 100 Hz; battery_status at 10 Hz; vehicle_status on change.
    """
    w = ULogWriter(start_us=1_000_000)
    w.add_info("char[10]", "sys_name", b"PX4 THOR!")
    w.add_format("vehicle_attitude", [("uint64_t", "timestamp"), ("uint64_t", "timestamp_sample"),
                                      ("float[4]", "q"), ("float[4]", "delta_q_reset"),
                                      ("uint8_t", "quat_reset_counter"), ("uint8_t[7]", "_padding0")])
    w.add_format("vehicle_odometry", [("uint64_t", "timestamp"), ("uint64_t", "timestamp_sample"),
                                      ("float[3]", "position"), ("float[4]", "q"),
                                      ("float[3]", "velocity"), ("float[3]", "angular_velocity"),
                                      ("uint8_t", "pose_frame"), ("uint8_t[3]", "_padding0")])
    w.add_format("sensor_combined", [("uint64_t", "timestamp"), ("float[3]", "gyro_rad"),
                                     ("uint32_t", "gyro_integral_dt"),
                                     ("int32_t", "accelerometer_timestamp_relative"),
                                     ("float[3]", "accelerometer_m_s2"),
                                     ("uint32_t", "accelerometer_integral_dt"),
                                     ("uint8_t", "accelerometer_clipping"), ("uint8_t[3]", "_padding0")])
    w.add_format("actuator_outputs", [("uint64_t", "timestamp"), ("uint32_t", "noutputs"),
                                      ("float[16]", "output")])
    w.add_format("battery_status", [("uint64_t", "timestamp"), ("float", "voltage_v"),
                                    ("float", "current_a"), ("float", "remaining")])
    w.add_format("vehicle_status", [("uint64_t", "timestamp"), ("uint8_t", "nav_state"),
                                    ("uint8_t", "arming_state"), ("uint8_t[6]", "_padding0")])
    # A format with a nested type, as PX4 logs have; not mapped.
    w.add_format("esc_report", [("int32_t", "esc_rpm"), ("float", "esc_voltage")])
    w.add_format("esc_status", [("uint64_t", "timestamp"), ("uint8_t", "esc_count"),
                                ("uint8_t[7]", "_padding0"), ("esc_report[2]", "esc")])
    att = w.subscribe("vehicle_attitude")
    mocap = w.subscribe("vehicle_mocap_odometry")
    w.formats["vehicle_mocap_odometry"] = w.formats["vehicle_odometry"]
    imu = w.subscribe("sensor_combined")
    out = w.subscribe("actuator_outputs")
    bat = w.subscribe("battery_status")
    status = w.subscribe("vehicle_status")
    esc = w.subscribe("esc_status")
    t0 = 1_000_000
    for k in range(1001):  # 100 Hz, 10 s
        t = t0 + 10_000 * k
        flying = k >= 200
        z_ned = -min(1.0, 0.5 * (k - 200) / 100) if flying else 0.0
        w.sample(att, {"timestamp": t + 300, "timestamp_sample": t, "q": _q_ned_yaw(PSI)})
        w.sample(mocap, {"timestamp": t + 500, "timestamp_sample": t,
                         "position": [1.0, 2.0, z_ned], "q": _q_ned_yaw(PSI)})
        pwm_motor = 1500.0 if flying else 1000.0
        w.sample(out, {"timestamp": t, "noutputs": 6,
                       "output": [pwm_motor, pwm_motor, 1500.0, 1750.0, 1000.0 + 0.262 / (math.pi / 2) * 1000,
                                  2000.0] + [0.0] * 10})
        if k % 10 == 0:
            w.sample(bat, {"timestamp": t, "voltage_v": 15.5, "current_a": 3.0, "remaining": 0.75})
            w.sample(esc, {"timestamp": t, "esc_count": 2})
    t = t0
    k = 0
    imu_t: list[int] = []
    while t <= t0 + 10_000_000:
        if not (6_000_000 < t - t0 < 6_500_000):  # the gap
            imu_t.append(t)
            w.sample(imu, {"timestamp": t, "gyro_rad": [0.1, 0.2, -5.0],
                           "accelerometer_m_s2": [0.0, 0.0, -9.81]})
        k += 1
        t += 15_000 if k % 50 == 0 else 5_000
    w.sample(status, {"timestamp": t0, "nav_state": 2})
    w.sample(status, {"timestamp": t0 + 4_000_000, "nav_state": 14})
    w.log_message(t0 + 100, "[logger] started")
    return w.write(path), imu_t


def test_ulog_frames_units_gaps_trimming_metadata(tmp_path: Path) -> None:
    src, imu_t = _make_ulog(tmp_path / "thor.ulg")
    out = tmp_path / "rec"
    result = import_log(str(src), load_mapping("thor_px4_ulog"), str(out))
    got = _topics(out)
    # Pose from the mocap odometry: NED (1, 2, -z) -> ENU (2, 1, z); FRD->NED yaw 30 deg
    # -> our body x (= board x) points 30 deg east of north: ENU (sin 30, cos 30, 0); our
    # body z (= -board z) points up.
    pose = got[names.TOPIC_MOCAP_POSE]
    last = pose[-1]
    assert np.allclose(last.position_m, (2.0, 1.0, 1.0), atol=1e-6)
    assert np.allclose(_rotate(last.quaternion_wxyz, (1, 0, 0)), (math.sin(PSI), math.cos(PSI), 0), atol=1e-6)
    assert np.allclose(_rotate(last.quaternion_wxyz, (0, 0, 1)), (0, 0, 1), atol=1e-6)
    # IMU: gyro FRD (0.1, 0.2, -5) -> ours (0.1, -0.2, 5); specific force level (0, 0, -9.81)
    # FRD -> (0, 0, +9.81); on-board attitude = vehicle_attitude, the same rotation.
    imu = got[names.TOPIC_IMU]
    assert np.allclose(imu[0].gyro_rad_s, (0.1, -0.2, 5.0), atol=1e-6)
    assert np.allclose(imu[0].specific_force_m_s2, (0.0, 0.0, 9.81), atol=1e-5)
    assert np.allclose(_rotate(imu[0].orientation_wxyz, (1, 0, 0)), (math.sin(PSI), math.cos(PSI), 0), atol=1e-6)
    # Actuators: PWM 1500 -> throttle 0.5; flap 1500 -> 0, 1750 -> pi/16; wing 1000 + ... -> 0.262.
    act = got[names.TOPIC_ACTUATORS]
    assert act[0].names == names.ACTUATOR_NAMES
    assert np.allclose(act[-1].positions, (0.5, 0.5, 0.0, math.pi / 16, 0.262, math.pi / 2), atol=1e-6)
    bat = got[names.TOPIC_BATTERY][0]
    assert (bat.voltage_v, bat.current_a, bat.percentage) == (15.5, -3.0, 0.75)
    # Each kept span starts with the mode then in force: POSCTL, OFFBOARD at 5 s, again after the gap.
    assert [m.mode for m in got[names.TOPIC_MODE]] == ["POSCTL", "OFFBOARD", "OFFBOARD"]
    # Stamps are timestamp_sample in ns (µs x 1000), log time = stamp.
    assert min(s.stamp_ns for s in pose) >= 3_000_000_000 and pose[-1].stamp_ns == 11_000_000_000
    meta = read_import_metadata(out)
    assert meta is not None and meta["source_format"] == "ulog" and meta["vehicle"] == "THOR-Spartan"
    assert meta["mapping_file"] == "built-in thor_px4_ulog"
    assert meta["fields_used"]["position"]["x"] == "vehicle_mocap_odometry.position[0]"
    assert meta["fields_used"]["gyro"]["x"] == "sensor_combined.gyro_rad[0]"  # the alternative
    # One gap (sensor_combined, 6.0..6.5 s), jitter counted apart: 3x intervals, not gaps.
    sc = meta["jitter"]["sensor_combined"]
    assert sc["gaps"] == 1 and meta["gaps"]["per_stream"]["sensor_combined"][0][0] == pytest.approx(7.0, abs=0.006)
    d_imu = np.diff(imu_t)
    assert sc["jitter_intervals"] == int(np.sum(d_imu == 15_000)) > 30 and int(np.sum(d_imu > 100_000)) == 1
    assert meta["jitter"]["vehicle_attitude"]["jitter_intervals"] == 0
    # Trimming: motors off on the ground for the first 2 s (t = 1..3 s), and the gap.
    assert meta["trimmed"][0][0] == pytest.approx(1.0) and meta["trimmed"][0][1] >= 3.0
    assert meta["trimmed"][0][2] == "motor off, on the ground"
    assert any(r == "gap (no samples)" for _a, _b, r in meta["trimmed"])
    assert len(meta["kept"]) == 2 and meta["kept"][1][1] == pytest.approx(11.0)
    assert not any(7.0 < s.stamp_ns * 1e-9 < 7.5 for s in imu + act + pose)
    assert meta["channels"] == {"position": True, "attitude": True, "onboard_attitude": True,
                                "gyro": ["x", "y", "z"], "accel": ["x", "y", "z"],
                                "command": list(names.ACTUATOR_NAMES),
                                "battery": ["voltage", "current", "percentage"], "mode": True}
    assert meta["missing"] == [] and result.counts[names.TOPIC_IMU] == len(imu)


def test_ulog_falls_back_to_local_position_and_attitude(tmp_path: Path) -> None:
    """Without mocap odometry the pose is the EKF's local position + vehicle_attitude."""
    w = ULogWriter()
    w.add_format("vehicle_local_position", [("uint64_t", "timestamp"), ("uint64_t", "timestamp_sample"),
                                            ("float", "x"), ("float", "y"), ("float", "z")])
    w.add_format("vehicle_attitude", [("uint64_t", "timestamp"), ("float[4]", "q")])
    w.add_format("actuator_outputs", [("uint64_t", "timestamp"), ("uint32_t", "noutputs"),
                                      ("float[16]", "output")])
    lp, att, out = (w.subscribe(n) for n in ("vehicle_local_position", "vehicle_attitude", "actuator_outputs"))
    for k in range(300):
        t = 1_000_000 + 10_000 * k
        w.sample(lp, {"timestamp": t, "timestamp_sample": t - 2000, "x": 3.0, "y": -1.0, "z": -0.5})
        w.sample(att, {"timestamp": t + 5000, "q": _q_ned_yaw(0.1 * k)})  # other stamps: slerp
        w.sample(out, {"timestamp": t, "noutputs": 6, "output": [1600.0] * 6 + [0.0] * 10})
    src = w.write(tmp_path / "lp.ulg")
    result = import_log(str(src), load_mapping("thor_px4_ulog"), str(tmp_path / "rec"))
    got = _topics(tmp_path / "rec")
    assert result.metadata["fields_used"]["attitude"]["w"] == "vehicle_attitude.q[0]"
    assert np.allclose(got[names.TOPIC_MOCAP_POSE][0].position_m, (-1.0, 3.0, 0.5), atol=1e-6)
    # The pose at t (stamp of local position) between attitude samples at t-7 ms and t+3 ms.
    p = got[names.TOPIC_MOCAP_POSE][10]
    t_ms = p.stamp_ns / 1e6
    psi = 0.1 * ((t_ms - 1000.0 - 5.0) / 10.0)
    assert np.allclose(_rotate(p.quaternion_wxyz, (1, 0, 0)), (math.sin(psi), math.cos(psi), 0), atol=1e-5)
    assert result.metadata["missing"] == ["mode", "gyro x", "gyro y", "gyro z", "accel", "battery"]
    assert any("vehicle_angular_velocity" in p for p in result.metadata["problems"])
    assert names.TOPIC_IMU in got  # the on-board attitude alone


# =======================================================================================
# .mat (SAM G4 layout)

def _make_sam_mat(path: Path, n: int = 3000, seed: int = 3) -> dict[str, np.ndarray]:
    """12 s of a SAM-like G4 log at ~250 Hz: 1 s idle on the floor, flight, 1 s idle descent.

    Data_time jitters (every 40th interval 3x the median) and has one 0.4 s gap; the
    velocity columns of Monocopter_XYZ are 99 (must not be imported); yawrate has the
    once-per-revolution spikes.
    """
    import scipy.io

    rng = np.random.default_rng(seed)
    dt = np.full(n - 1, 0.004)
    dt[::40] = 0.012
    dt[n // 2] = 0.4
    t = 30.0 + np.concatenate(([0.0], np.cumsum(dt)))
    z = np.where(t < 31.0, 0.02, 1.0)
    z[t > t[-1] - 1.0] = 0.02
    cmd = np.where(z > 0.5, 40000 + rng.integers(-5000, 5000, n), 10).astype(np.int64)
    cmd[(z > 0.5) & (np.arange(n) % 25 == 0)] = 10  # cyclic dips in flight, one sample each
    yaw = 56.0 + rng.normal(0, 0.5, n)
    yaw[::30] = 1550.0
    xyz = np.column_stack([0.5 * np.cos(t), 0.5 * np.sin(t), z, np.full((n, 3), 99.0)])
    data = {"Data_time": t[None, :], "Monocopter_XYZ": xyz, "motor_actual_cmd": cmd[None, :],
            "motor_cmd": cmd[None, :].astype(float), "yawrate": yaw[None, :],
            "rotational_state_vector": np.zeros((n, 3, 3)), "ref_position": xyz[:, :3],
            "cmd_bod_acc": np.zeros((n, 2)), "exptime": np.array(["20250906_212033"])}
    scipy.io.savemat(path, data)
    return {"t": t, "xyz": xyz, "cmd": cmd, "yaw": yaw}


def test_mat_sam_g4(tmp_path: Path) -> None:
    src = tmp_path / "sam.mat"
    truth = _make_sam_mat(src)
    out = tmp_path / "rec"
    import_log(str(src), load_mapping("sam_g4_short"), str(out))
    got = _topics(out)
    assert set(got) == {names.TOPIC_MOCAP_POSITION, names.TOPIC_IMU, names.TOPIC_ACTUATORS}
    pos = got[names.TOPIC_MOCAP_POSITION]
    stamps = np.array([p.stamp_ns for p in pos])
    idx = np.searchsorted(np.round(truth["t"] * 1e9).astype(np.int64), stamps)
    assert np.array_equal(np.array([p.position_m for p in pos]), truth["xyz"][idx, :3])
    assert not any(99.0 in p.position_m for p in pos)
    imu = got[names.TOPIC_IMU]
    gz = np.array([m.gyro_rad_s[2] for m in imu])
    assert np.all((gz > 50) & (gz < 60))  # spikes rejected, sign +1 (counter-clockwise spin)
    assert all(math.isnan(m.gyro_rad_s[0]) and math.isnan(m.specific_force_m_s2[0])
               and m.orientation_wxyz is None for m in imu)
    act = got[names.TOPIC_ACTUATORS]
    assert act[0].names == ("motor",)
    k = np.searchsorted(np.round(truth["t"] * 1e9).astype(np.int64), act[5].stamp_ns)
    assert act[5].positions[0] == pytest.approx(truth["cmd"][k] / 65535)
    meta = read_import_metadata(out)
    assert meta is not None
    table = meta["jitter"]["table"]
    assert table["gaps"] == 1 and table["jitter_intervals"] == len(range(0, 2999, 40))
    # Kept: from the first flying sample (31 s) to the descent, cut at the gap; the idle
    # start and end are trimmed with their reasons; the one-sample dips are bridged.
    assert len(meta["kept"]) == 2
    assert meta["kept"][0][0] == pytest.approx(31.0, abs=0.013)
    assert meta["kept"][1][1] == pytest.approx(truth["t"][-1] - 1.0, abs=0.013)
    reasons = [r for _a, _b, r in meta["trimmed"]]
    assert reasons[0] == "motor off, on the ground" and reasons[-1] == "motor off, on the ground"
    assert "gap (no samples)" in reasons
    assert meta["channels"]["gyro"] == ["z"] and meta["channels"]["position"]
    assert "attitude" in meta["missing"] and "gyro x" in meta["missing"] and "accel" in meta["missing"]
    assert meta["source_sha256"] and meta["mapping"]["vehicle"] == "SAM-short"


# =======================================================================================
# CSV, units, uniform resampling

CSV_MAP = """
format: csv
vehicle: test-copter
actuators: [esc, servo]
frames: {world: NED, body: FRD}
time: {field: t_ms, unit: ms}
channels:
  position:
    x: {field: n_mm, unit: mm}
    y: {field: e_mm, unit: mm}
    z: {field: d_mm, unit: mm}
  attitude:
    w: qw
    x: qx
    y: qy
    z: qz
  gyro:
    z: {field: r_dps, unit: deg/s}
  command:
    esc: {field: pwm, scale: 1.5259021896696422e-05}
    servo: {field: servo_deg, unit: deg, scale: 5e-1, offset: 1e-1}
  mode:
    field: phase
    values: {hover: HOVER}
free_flight:
  command_above: {esc: 5e-2}
  z_above_m: 1e-1
  min_span_s: 0.2
timing: {gap_min_s: 5e-2}
"""


def _make_csv(path: Path) -> None:
    rows = ["t_ms,n_mm,e_mm,d_mm,qw,qx,qy,qz,r_dps,pwm,servo_deg,phase"]
    for k in range(200):
        t = 10.0 * k + (300.0 if k >= 100 else 0.0)  # 10 ms steps, a 310 ms gap after 990 ms
        psi = 0.01 * k
        rows.append(f"{t},{1000.0 + k},{-2000.0},{-500.0},{math.cos(psi / 2)},0,0,{math.sin(psi / 2)},"
                    f"{-90.0},{32768 if k >= 10 else 0},{20.0},{'hover' if k < 150 else 'land'}")
    path.write_text("\n".join(rows) + "\n")


def test_nan_spans_are_trimmed_as_such_and_n_by_1_columns_read(tmp_path: Path) -> None:
    import scipy.io

    t = np.arange(0.0, 6.0, 0.01)
    z = np.where(t > 0.5, 1.0, 0.0)
    z[(t > 2.0) & (t < 3.0)] = np.nan  # tracking lost for a second
    scipy.io.savemat(tmp_path / "n.mat", {"time": t[:, None], "pos": np.column_stack([t, t, z]),
                                          "thr": np.full((len(t), 1), 0.5)})
    mapping = parse_mapping(yaml.safe_load("""
format: mat
vehicle: v
actuators: [motor]
time: {field: time}
channels:
  position: {x: {field: pos, index: 0}, y: {field: pos, index: 1}, z: {field: pos, index: 2}}
  command: {motor: thr}
free_flight: {command_above: {motor: 0.1}, z_above_m: 0.15, min_span_s: 0.5}
"""), "inline")
    res = import_log(str(tmp_path / "n.mat"), mapping, None)
    assert [r for _a, _b, r in res.metadata["trimmed"]] == ["on the ground, motor on", "no data (NaN)"]
    nan_span = res.metadata["trimmed"][1]
    assert nan_span[0] == pytest.approx(2.0, abs=0.011) and nan_span[1] == pytest.approx(3.0, abs=0.011)
    assert len(res.metadata["kept"]) == 2 and res.counts[names.TOPIC_MOCAP_POSITION] > 400


def test_csv_units_frames_and_uniform_resampling(tmp_path: Path) -> None:
    src = tmp_path / "log.csv"
    _make_csv(src)
    mp = tmp_path / "map.yaml"
    mp.write_text(CSV_MAP)
    mapping = load_mapping(str(mp))  # 5e-2, 1e-1, 5e-1 are strings to PyYAML
    assert mapping.free_flight is not None and mapping.free_flight.command_above == {"esc": 0.05}
    out = tmp_path / "keep"
    import_log(str(src), mapping, str(out))
    got = _topics(out)
    p0 = got[names.TOPIC_MOCAP_POSE][0]
    assert p0.stamp_ns == 100_000_000  # motor on from row 10 (0.1 s)
    assert np.allclose(p0.position_m, (-2.0, 1.01, 0.5))  # NED mm -> ENU m
    assert got[names.TOPIC_IMU][0].gyro_rad_s[2] == pytest.approx(math.pi / 2)  # -90 deg/s FRD -> +z
    assert got[names.TOPIC_ACTUATORS][0].positions == pytest.approx((32768 / 65535, math.radians(20) * 0.5 + 0.1))
    # Each kept span starts with the mode in force; "land" has no name in the map: kept as is.
    assert [m.mode for m in got[names.TOPIC_MODE]] == ["HOVER", "HOVER", "land"]
    # uniform:50 -> a 20 ms grid inside each kept span, nothing in the gap, slerped attitude.
    out2 = tmp_path / "uniform"
    res = import_log(str(src), mapping, str(out2), resample="uniform:50")
    pose = _topics(out2)[names.TOPIC_MOCAP_POSE]
    t = np.array([p.stamp_ns for p in pose]) * 1e-9
    assert not np.any((t > 0.99) & (t < 1.3))
    assert np.allclose(np.diff(t[t < 0.99]), 0.02)
    for p in pose[:5] + pose[-5:]:
        k = (p.stamp_ns * 1e-6 - (300.0 if p.stamp_ns > 1.2e9 else 0.0)) / 10.0
        assert p.position_m[1] == pytest.approx((1000.0 + k) / 1000.0)  # linear
        psi = 0.01 * k  # NED yaw psi -> our body x at (sin psi, cos psi, 0)
        assert np.allclose(_rotate(p.quaternion_wxyz, (1, 0, 0)), (math.sin(psi), math.cos(psi), 0), atol=1e-9)
    assert res.metadata["resampling"]["policy"] == "uniform:50"
    assert "never across a gap" in res.metadata["resampling"]["what"]


# =======================================================================================
# ROS 2 bags of another stack

PX4_SENSOR_COMBINED = """uint64 timestamp
float32[3] gyro_rad
uint32 gyro_integral_dt
int32 accelerometer_timestamp_relative
float32[3] accelerometer_m_s2
uint32 accelerometer_integral_dt
uint8 accelerometer_clipping
uint8 gyro_clipping
uint8 accel_calibration_count
uint8 gyro_calibration_count
"""
PX4_ACTUATOR_MOTORS = """uint64 timestamp
uint64 timestamp_sample
uint16 reversible_flags
float32[12] control
"""
PX4_VEHICLE_ODOMETRY = """uint64 timestamp
uint64 timestamp_sample
uint8 pose_frame
float32[3] position
float32[4] q
uint8 velocity_frame
float32[3] velocity
float32[3] angular_velocity
"""
PX4_BATTERY = """uint64 timestamp
bool connected
float32 voltage_v
float32 current_a
float32 remaining
"""


def _make_bag(path: Path) -> Path:
    """A rosbag2 folder (MCAP storage) with px4_msgs, a vrpn pose and a foreign JointState."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name, text in (("px4_msgs/msg/SensorCombined", PX4_SENSOR_COMBINED),
                       ("px4_msgs/msg/ActuatorMotors", PX4_ACTUATOR_MOTORS),
                       ("px4_msgs/msg/VehicleOdometry", PX4_VEHICLE_ODOMETRY),
                       ("px4_msgs/msg/BatteryStatus", PX4_BATTERY)):
        types.update(get_types_from_msg(text, name))
    store.register(types)
    T = store.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Pose, Point, Quat = T["geometry_msgs/msg/Pose"], T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
    f32 = lambda *v: np.array(v, dtype=np.float32)  # noqa: E731
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as bag:
        c_pose = bag.add_connection("/vrpn_client_node/Thor/pose", "geometry_msgs/msg/PoseStamped", typestore=store)
        c_js = bag.add_connection("/thor_hw/joint_states", "sensor_msgs/msg/JointState", typestore=store)
        c_sc = bag.add_connection("/fmu/out/sensor_combined", "px4_msgs/msg/SensorCombined", typestore=store)
        c_am = bag.add_connection("/fmu/out/actuator_motors", "px4_msgs/msg/ActuatorMotors", typestore=store)
        c_od = bag.add_connection("/fmu/out/vehicle_odometry", "px4_msgs/msg/VehicleOdometry", typestore=store)
        c_bs = bag.add_connection("/fmu/out/battery_status", "px4_msgs/msg/BatteryStatus", typestore=store)
        for k in range(400):  # 4 s at 100 Hz, receive time from 1.7e9 s
            log = 1_700_000_000 * 10**9 + k * 10_000_000
            px4_us = 5_000_000 + k * 10_000  # PX4 clock: other origin
            flying = k >= 100
            stamp = Time(sec=log // 10**9, nanosec=log % 10**9)
            pose = T["geometry_msgs/msg/PoseStamped"](
                header=Header(stamp=stamp, frame_id="world"),
                pose=Pose(position=Point(x=0.5, y=-0.25, z=1.0 if flying else 0.01),
                          orientation=Quat(x=0.0, y=0.0, z=math.sin(0.2), w=math.cos(0.2))))
            bag.write(c_pose, log, store.serialize_cdr(pose, "geometry_msgs/msg/PoseStamped"))
            js = T["sensor_msgs/msg/JointState"](
                header=Header(stamp=stamp, frame_id=""),
                name=["servo_wing_right", "servo_flap_left", "servo_wing_left", "servo_flap_right"],
                position=np.array([15.0, -10.0, 15.0, 10.0]), velocity=np.array([], dtype=float),
                effort=np.array([], dtype=float))
            bag.write(c_js, log, store.serialize_cdr(js, "sensor_msgs/msg/JointState"))
            sc = T["px4_msgs/msg/SensorCombined"](
                timestamp=px4_us, gyro_rad=f32(0.0, 0.0, -6.0), gyro_integral_dt=5000,
                accelerometer_timestamp_relative=0, accelerometer_m_s2=f32(0.0, 0.0, -9.75),
                accelerometer_integral_dt=5000, accelerometer_clipping=0, gyro_clipping=0,
                accel_calibration_count=1, gyro_calibration_count=1)
            bag.write(c_sc, log + 2_000_000, store.serialize_cdr(sc, "px4_msgs/msg/SensorCombined"))
            am = T["px4_msgs/msg/ActuatorMotors"](
                timestamp=px4_us, timestamp_sample=px4_us, reversible_flags=0,
                control=f32(*([0.6 if flying else 0.0] * 2 + [math.nan] * 10)))
            bag.write(c_am, log, store.serialize_cdr(am, "px4_msgs/msg/ActuatorMotors"))
            od = T["px4_msgs/msg/VehicleOdometry"](
                timestamp=px4_us, timestamp_sample=px4_us, pose_frame=1, position=f32(0, 0, 0),
                q=f32(1, 0, 0, 0), velocity_frame=1, velocity=f32(0, 0, 0), angular_velocity=f32(0, 0, 0))
            bag.write(c_od, log, store.serialize_cdr(od, "px4_msgs/msg/VehicleOdometry"))
            if k % 10 == 0:
                bs = T["px4_msgs/msg/BatteryStatus"](timestamp=px4_us, connected=True, voltage_v=16.0,
                                                     current_a=2.5, remaining=0.5)
                bag.write(c_bs, log, store.serialize_cdr(bs, "px4_msgs/msg/BatteryStatus"))
    return path


def test_ros2_bag_of_another_stack(tmp_path: Path) -> None:
    bag = _make_bag(tmp_path / "foreign_bag")
    out = tmp_path / "rec"
    result = import_log(str(bag), load_mapping("foreign_ros2_px4"), str(out))
    got = _topics(out)
    pose = got[names.TOPIC_MOCAP_POSE][0]
    assert pose.stamp_ns == 1_700_000_001 * 10**9  # receive clock, first flying sample (1 s)
    assert np.allclose(pose.position_m, (0.5, -0.25, 1.0))  # ENU kept as ENU (channel frames)
    assert np.allclose(pose.quaternion_wxyz, (math.cos(0.2), 0, 0, math.sin(0.2)))
    imu = got[names.TOPIC_IMU][0]
    assert np.allclose(imu.gyro_rad_s, (0, 0, 6.0)) and np.allclose(imu.specific_force_m_s2, (0, 0, 9.75), atol=1e-5)
    # VehicleOdometry q = identity FRD->NED -> our body x points north: ENU y.
    assert np.allclose(_rotate(imu.orientation_wxyz, (1, 0, 0)), (0, 1, 0), atol=1e-6)
    act = got[names.TOPIC_ACTUATORS][0]
    want = (0.6, 0.6, math.radians(-10), math.radians(10), math.radians(15), math.radians(15))
    assert np.allclose(act.positions, want, atol=1e-6)  # by name, whatever the order
    assert got[names.TOPIC_BATTERY][0].current_a == -2.5
    assert result.metadata["source_format"] == "ros2bag"
    assert result.metadata["trimmed"][0][2] == "motor off, on the ground"


def test_bare_mcap_with_header_stamps(tmp_path: Path) -> None:
    """A bare .mcap written with mcap-ros2-support; stamps from the headers (time.stamp source)."""
    from mcap_ros2.writer import Writer

    pose_def = ("std_msgs/Header header\ngeometry_msgs/Pose pose\n" + "=" * 80 + "\nMSG: std_msgs/Header\n"
                "builtin_interfaces/Time stamp\nstring frame_id\n" + "=" * 80 + "\nMSG: builtin_interfaces/Time\n"
                "int32 sec\nuint32 nanosec\n" + "=" * 80 + "\nMSG: geometry_msgs/Pose\n"
                "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n" + "=" * 80
                + "\nMSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n" + "=" * 80
                + "\nMSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n")
    cmd_def = "std_msgs/Header header\nfloat64 throttle\n" + pose_def[pose_def.index("=" * 80):pose_def.index("MSG: geometry_msgs/Pose") - 81 + 81].rstrip("=\n") + "\n"
    path = tmp_path / "flight.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        s_pose = w.register_msgdef("geometry_msgs/msg/PoseStamped", pose_def)
        s_cmd = w.register_msgdef("acme_msgs/msg/Throttle", cmd_def)
        for k in range(100):
            st = {"sec": 7, "nanosec": k * 10_000_000}
            w.write_message("/mocap/body", s_pose, {"header": {"stamp": st, "frame_id": "map"},
                            "pose": {"position": {"x": 1.0, "y": 2.0, "z": 0.5},
                                     "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}},
                            log_time=10**12 + k, publish_time=10**12 + k)
            w.write_message("/acme/throttle", s_cmd, {"header": {"stamp": st, "frame_id": ""}, "throttle": 0.4},
                            log_time=10**12 + k, publish_time=10**12 + k)
        w.finish()
    mapping = parse_mapping(yaml.safe_load("""
format: ros2bag
vehicle: acme
actuators: [motor]
channels:
  position: {x: {stream: /mocap/body, field: pose.position.x}, y: {stream: /mocap/body, field: pose.position.y},
             z: {stream: /mocap/body, field: pose.position.z}}
  command: {motor: {stream: /acme/throttle, field: throttle}}
"""), "inline")
    res = import_log(str(path), mapping, str(tmp_path / "rec"), trim="none")
    got = _topics(tmp_path / "rec")
    assert [p.stamp_ns for p in got[names.TOPIC_MOCAP_POSITION][:2]] == [7 * 10**9, 7 * 10**9 + 10_000_000]
    assert got[names.TOPIC_ACTUATORS][0].positions == (0.4,)
    assert res.metadata["trimmed"] == [] and res.metadata["kept"] == [[7.0, 7.99]]


# =======================================================================================
# The mapping loader

def _map_error(tmp_path: Path, text: str) -> str:
    p = tmp_path / "m.yaml"
    p.write_text(text)
    with pytest.raises(ImportFailure) as info:
        load_mapping(str(p))
    return str(info.value)


BASE = """format: mat
vehicle: v
actuators: [motor]
time: {field: t}
channels:
  command: {motor: {field: c}}
"""


def test_loader_is_strict_and_names_key_and_file(tmp_path: Path) -> None:
    msg = _map_error(tmp_path, BASE + "colour: red\n")
    assert str(tmp_path / "m.yaml") in msg and "'colour'" in msg
    assert "'vehicle'" in _map_error(tmp_path, BASE.replace("vehicle: v\n", ""))
    assert "channels.command.motor.scael" in _map_error(tmp_path, BASE.replace("{field: c}", "{field: c, scael: 2}")) \
        or "'scael'" in _map_error(tmp_path, BASE.replace("{field: c}", "{field: c, scael: 2}"))
    assert "expected a number" in _map_error(tmp_path, BASE.replace("{field: c}", "{field: c, scale: lots}"))
    assert "unknown unit" in _map_error(tmp_path, BASE.replace("{field: c}", "{field: c, unit: furlong}"))
    assert "length" in _map_error(tmp_path, BASE + "  position: {x: {field: p, unit: s}, y: p, z: p}\n")
    assert "not a rotation" in _map_error(tmp_path, BASE + "frames: {world: {x: '+x', y: '+x', z: '+z'}}\n")
    assert "missing key 'flap'" in _map_error(tmp_path, BASE.replace("actuators: [motor]", "actuators: [motor, flap]"))
    assert "not valid YAML" in _map_error(tmp_path, "format: [mat\n")
    p = tmp_path / "ok.yaml"
    p.write_text(BASE.replace("{field: c}", "{field: c, scale: 5e-7, offset: -1E+2}"))
    spec = load_mapping(str(p)).channels["command"]["motor"][0]
    assert (spec.scale, spec.offset) == (5e-7, -100.0)
    with pytest.raises(ImportFailure, match="no such mapping file"):
        load_mapping(str(tmp_path / "none.yaml"))


# =======================================================================================
# The command line: one line and exit 2 for every bad input

def _cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = cli_main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_bad_inputs_one_line_each(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mat = tmp_path / "sam.mat"
    _make_sam_mat(mat, n=1200)
    junk = tmp_path / "junk.bin"
    junk.write_bytes(bytes(range(256)) * 4)
    nocmd = tmp_path / "nocmd.mat"
    import scipy.io

    scipy.io.savemat(nocmd, {"Data_time": np.arange(10.0)[None, :], "Monocopter_XYZ": np.ones((10, 6)),
                             "motor_actual_cmd": np.full((1, 10), np.nan), "yawrate": np.ones((1, 10))})
    wrong = tmp_path / "wrong.yaml"
    wrong.write_text(yaml.safe_dump({**yaml.safe_load(BASE), "channels": {"command": {"motor": {"field": "throttle"}}},
                                     "time": {"field": "Data_time"}}))
    (tmp_path / "exists").mkdir()
    (tmp_path / "exists" / "x").write_text("")
    cases = [
        ((str(tmp_path / "missing.mat"), "--map", "sam_g4_short", "--out", str(tmp_path / "o1")), "no such file"),
        ((str(junk), "--map", "sam_g4_short", "--out", str(tmp_path / "o2")), "unknown format"),
        ((str(tmp_path), "--map", "sam_g4_short", "--out", str(tmp_path / "o3")), "is a directory"),
        ((str(mat), "--map", str(wrong), "--out", str(tmp_path / "o4")), "'throttle'.*it has: .*motor_actual_cmd"),
        ((str(nocmd), "--map", "sam_g4_short", "--out", str(tmp_path / "o5")), "no command"),
        ((str(mat), "--map", "thor_px4_ulog", "--out", str(tmp_path / "o6")), "MATLAB .mat file, but the mapping"),
        ((str(mat), "--map", "sam_g4_short", "--out", str(tmp_path / "exists")), "exists"),
        ((str(mat), "--map", "sam_g4_short", "--out", str(tmp_path / "o7"), "--resample", "uniform:x"), "uniform:RATE_HZ"),
        ((str(mat), "--map", "no_such_map", "--out", str(tmp_path / "o8")), "no built-in mapping"),
        ((str(mat), "--map", str(tmp_path), "--out", str(tmp_path / "o9")), "is a directory, expected a mapping"),
    ]
    for args, pattern in cases:
        code, out, err = _cli(capsys, *args)
        assert code == 2, (args, err)
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
        assert re.search(pattern, err), (pattern, err)
        assert out == ""
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("o")) == []  # nothing written
    assert (tmp_path / "exists" / "x").exists()
    code, out, err = _cli(capsys, str(mat), "--map", "sam_g4_short", "--out", str(tmp_path / "good"))
    assert code == 0 and "kept" in out and "missing: attitude" in out and err == ""


def test_console_script_runs(tmp_path: Path) -> None:
    mat = tmp_path / "sam.mat"
    _make_sam_mat(mat, n=1200)
    exe = Path(sys.executable).with_name("thor-import")
    run = subprocess.run([str(exe), str(mat), "--map", "sam_g4_short", "--dry-run"],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert "vehicle SAM-short" in run.stdout and "/thor/mocap/position" in run.stdout
    bad = subprocess.run([str(exe), str(tmp_path / "nope.ulg"), "--map", "thor_px4_ulog", "--out", str(tmp_path / "r")],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "no such file" in bad.stderr


# =======================================================================================
# The SAM development logs (../shared/data/monocopter-ocp)

needs_data = pytest.mark.skipif(not (DATA / "README.md").is_file(),
                                reason=f"the SAM development logs are not at {DATA}")


def _readme_rows() -> dict[str, tuple[float, float]]:
    text = (DATA / "README.md").read_text()
    rows = re.findall(r"- `(OCP_MPC/[^`]+\.mat)` \([^)]*\) [^;]*; log ([\d.]+) s, flying ([\d.]+) s", text)
    return {path: (float(log), float(fly)) for path, log, fly in rows}


@needs_data
def test_every_sam_log_imports_and_keeps_its_flight(tmp_path: Path) -> None:
    from thor_msgs_py.importers.survey import sam_mapping_name

    readme = _readme_rows()
    files = sorted(DATA.rglob("*.mat"))
    assert len(files) == len(readme) == 29
    import scipy.io

    for i, f in enumerate(files):
        rel = str(f.relative_to(DATA))
        out = tmp_path / f"r{i}"
        res = import_log(str(f), load_mapping(sam_mapping_name(f)), str(out))
        meta = res.metadata
        log_s, fly_s = readme[rel]
        assert meta["log_s"] == pytest.approx(log_s, abs=0.06), rel
        assert abs(meta["kept_s"] - fly_s) < 3.0, (rel, meta["kept_s"], fly_s)
        # Jitter is counted apart from gaps, by the rule, from the raw stamps.
        t = scipy.io.loadmat(f, variable_names=["Data_time"])["Data_time"].ravel()
        dt = np.diff(t)
        med = np.median(dt)
        thr = max(10 * med, 0.1)
        j = meta["jitter"]["table"]
        assert j["gaps"] == int(np.sum(dt > thr)) and j["jitter_intervals"] == int(np.sum((dt > 2 * med) & (dt <= thr)))
        assert j["gaps"] <= 5 < j["jitter_intervals"], rel
        assert read_import_metadata(out)["kept_s"] == pytest.approx(meta["kept_s"])  # type: ignore[index]


@needs_data
def test_sam_g4_position_only_columns_and_spin_sign() -> None:
    """The imported position is Monocopter_XYZ[:, 0:3]; omega_z has the sign of the wobble."""
    import scipy.io

    from thor_msgs_py.importers.core import open_source, resolve_channels
    from thor_msgs_py.importers.survey import sam_mapping_name, wobble

    for f in sorted(DATA.rglob("*.mat")):
        name = sam_mapping_name(f)
        if not name.startswith("sam_g4"):
            continue
        mapping = load_mapping(name)
        channels, _ = resolve_channels(open_source(str(f), mapping), mapping)
        xyz = scipy.io.loadmat(f, variable_names=["Monocopter_XYZ"])["Monocopter_XYZ"]
        assert np.array_equal(channels["position"].values, xyz[:, :3])
        gz = channels["gyro"].values[:, 2]
        assert np.nanmax(np.abs(gz)) <= 300 and np.isnan(channels["gyro"].values[:, :2]).all()
        rate, _yaw, _amp, _ccw = wobble(f)
        assert np.sign(np.nanmedian(gz)) == np.sign(rate), f.name
