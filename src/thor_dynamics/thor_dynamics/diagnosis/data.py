"""Flight data for the diagnosis: the real-recording topics only, states from measurements.

The analysis grid is the motion-capture stamps (uniform, 120 Hz on THOR). On it:

* position and attitude from ``/thor/mocap/pose``; world velocity and acceleration by
  Savitzky-Golay differentiation of the mocap position;
* body rates from ``/thor/imu`` (gyro, interpolated at the mocap stamps); body angular
  acceleration by Savitzky-Golay differentiation of those rates;
* commands from ``/thor/actuators`` (zero-order hold of the last command; the analysis
  averages the held command over each grid interval, :meth:`.analysis.Context.grid_average`).

``/thor/ground_truth/odom`` is never read: the loader asks the recording layer for the
four required topics only (``iter_raw(..., topics=REQUIRED_TOPICS)``).

Savitzky-Golay derivatives are linear filters: the *same* smoothing is applied to every
model prediction (:func:`matched_kernels`), so that measured and predicted wrenches carry
the same filter and a fast-varying term is attenuated alike in both.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.ndimage import convolve1d
from scipy.signal import savgol_coeffs

from thor_msgs_py import cdr, names
from thor_msgs_py.recording import RecordingError, iter_raw


class DiagnosisInputError(ValueError):
    """The recording cannot be analysed (missing topics, too short, unreadable)."""


@dataclass
class FlightData:
    """Measured flight on the mocap grid. N samples.

    Attributes
    ----------
    t : ndarray (N,)
        Time, s, from the first mocap sample.
    position, velocity, acceleration : ndarray (N, 3)
        World ENU, m, m/s, m/s^2 (mocap, Savitzky-Golay).
    quaternion : ndarray (N, 4)
        (w, x, y, z) body -> world, sign-continuous.
    rates, rates_dot : ndarray (N, 3)
        Body rates (gyro), rad/s, and their derivative, rad/s^2.
    command : ndarray (N, 6)
        Recorded actuator command (``ACTUATOR_NAMES`` order) in force at each sample.
    valid : ndarray of bool (N,)
        Usable samples (no gap, no NaN, away from the ends and from ground contact).
    dropped : list of (t0, t1, reason)
        Spans removed from the analysis.
    raw_command_t, raw_command : ndarray
        The actuator topic as recorded (s from the grid start; (M, 6)) for rollouts.
    imu_t, imu_gyro, imu_sf : ndarray
        The IMU topic (s from the grid start), for the IMU-consistency checks.
    """

    t: np.ndarray
    dt: float
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    quaternion: np.ndarray
    rates: np.ndarray
    rates_dot: np.ndarray
    command: np.ndarray
    valid: np.ndarray
    sg_window: int
    dropped: list = field(default_factory=list)
    raw_command_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    raw_command: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    imu_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    imu_gyro: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    imu_sf: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    source: str = ""

    @property
    def n(self) -> int:
        return int(self.t.size)

    def state(self, wing_angles: np.ndarray) -> np.ndarray:
        """Model states (N, 15) from the measurements; ``wing_angles`` (N, 2) rad."""
        return np.hstack([self.position, self.velocity, self.quaternion, self.rates, wing_angles])


@dataclass
class RawTopics:
    """The four required topics as arrays (s, float64)."""

    imu_t: np.ndarray
    gyro: np.ndarray
    sf: np.ndarray
    mag_t: np.ndarray
    pose_t: np.ndarray
    pos: np.ndarray
    quat: np.ndarray
    act_t: np.ndarray
    act: np.ndarray
    all_topics: dict


def read_topics(path: str | Path) -> RawTopics:
    """Decode the required topics of a recording (never the ground truth).

    Raises
    ------
    DiagnosisInputError
        If the recording cannot be opened or lacks a required topic; the message lists
        what is missing and what is there.
    """
    path = Path(path)
    if not path.exists():
        raise DiagnosisInputError(f"recording {str(path)!r}: no such file or folder")
    imu: list = []
    mag: list = []
    pose: list = []
    act: list = []
    counts: dict[str, int] = {}
    want = set(names.REQUIRED_TOPICS)
    try:
        for topic, type_name, _log, payload in iter_raw(path):
            counts[topic] = counts.get(topic, 0) + 1
            if topic not in want:
                continue  # the ground truth and other topics are counted, never decoded
            if topic == names.TOPIC_IMU:
                s = cdr.decode_imu(payload)
                imu.append((s.stamp_ns, *s.gyro_rad_s, *s.specific_force_m_s2))
            elif topic == names.TOPIC_MAG:
                m = cdr.decode_mag(payload)
                mag.append((m.stamp_ns,))
            elif topic == names.TOPIC_MOCAP_POSE:
                pp = cdr.decode_pose(payload)
                pose.append((pp.stamp_ns, *pp.position_m, *pp.quaternion_wxyz))
            elif topic == names.TOPIC_ACTUATORS:
                js = cdr.decode_joint_state(payload)
                row = [math.nan] * 6
                for name, value in zip(js.name, js.position):
                    if name in names.ACTUATOR_NAMES:
                        row[names.ACTUATOR_NAMES.index(name)] = float(value)
                act.append((js.stamp_ns, *row))
    except RecordingError as exc:
        raise DiagnosisInputError(f"recording {str(path)!r}: {exc}") from None
    missing = [t for t, rows in ((names.TOPIC_IMU, imu), (names.TOPIC_MAG, mag), (names.TOPIC_MOCAP_POSE, pose),
                                 (names.TOPIC_ACTUATORS, act)) if len(rows) == 0]
    if missing:
        present = ", ".join(f"{k} ({v})" for k, v in sorted(counts.items())) or "nothing"
        raise DiagnosisInputError(f"recording {str(path)!r}: missing topics {', '.join(missing)}; present: {present}")

    def arr(rows: list) -> np.ndarray:
        a = np.array(rows, dtype=float)
        return a[np.argsort(a[:, 0], kind="stable")]

    i, m_, p_, a_ = arr(imu), arr(mag), arr(pose), arr(act)
    t0 = p_[0, 0]
    return RawTopics((i[:, 0] - t0) * 1e-9, i[:, 1:4], i[:, 4:7], (m_[:, 0] - t0) * 1e-9, (p_[:, 0] - t0) * 1e-9,
                     p_[:, 1:4], p_[:, 4:8], (a_[:, 0] - t0) * 1e-9, a_[:, 1:7], counts)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (N, 4) quaternions (w, x, y, z)."""
    aw, ax, ay, az = a.T
    bw, bx, by, bz = b.T
    return np.column_stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


def quat_conj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def rotation_vector(q: np.ndarray) -> np.ndarray:
    """Rotation vectors (N, 3), rad, of unit quaternions (shortest way)."""
    q = np.where(q[:, :1] < 0, -q, q)
    v = q[:, 1:]
    sv = np.linalg.norm(v, axis=1)
    ang = 2.0 * np.arctan2(sv, q[:, 0])
    k = np.where(sv > 1e-12, ang / np.maximum(sv, 1e-12), 2.0)
    return v * k[:, None]


def slerp(q0: np.ndarray, q1: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Spherical interpolation q0 -> q1 at fractions s (N,)."""
    rv = rotation_vector(quat_mul(quat_conj(q0), q1)) * s[:, None]
    ang = np.linalg.norm(rv, axis=1)
    axis = rv / np.maximum(ang, 1e-12)[:, None]
    dq = np.column_stack([np.cos(ang / 2), axis * np.sin(ang / 2)[:, None]])
    out = quat_mul(q0, dq)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def _sg(window: int, order: int, deriv: int, dt: float) -> np.ndarray:
    return savgol_coeffs(window, order, deriv=deriv, delta=dt, use="conv")


def matched_kernels(window: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Kernels that smooth a prediction as the SG derivatives smooth the measurement.

    The order-2 SG second derivative of p equals a smoothing of p'' by the kernel's second
    antiderivative (its first two moments vanish); likewise for the first derivative.
    Returns (kernel for accelerations, kernel for angular accelerations), each summing to 1.
    """
    def anti(c: np.ndarray) -> np.ndarray:
        # antiderivative on the integer offsets (a plain cumsum would sit half a sample off)
        cs = np.concatenate([[0.0], np.cumsum(c)])
        return 0.5 * (cs[:-1] + cs[1:]) * dt

    k2 = anti(anti(_sg(window, 2, 2, dt)))
    k1 = anti(_sg(window, 2, 1, dt))
    return k2 / k2.sum(), k1 / k1.sum()


def smooth(a: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """Convolve along axis 0 (same length; the edges are invalid and masked by the caller)."""
    return convolve1d(np.asarray(a, dtype=float), kernel[::-1], axis=0, mode="nearest")


def _spans(mask: np.ndarray, t: np.ndarray) -> list[tuple[float, float]]:
    out = []
    i = 0
    n = mask.size
    while i < n:
        if mask[i]:
            j = i
            while j + 1 < n and mask[j + 1]:
                j += 1
            out.append((float(t[i]), float(t[j])))
            i = j + 1
        else:
            i += 1
    return out


def load_flight(path: str | Path, rest_height_m: float, window_s: float = 0.25,
                min_duration_s: float = 4.0) -> FlightData:
    """Read a recording and estimate states on the mocap grid (see the module docstring).

    Parameters
    ----------
    path : str or Path
        rosbag2 folder or bare MCAP file.
    rest_height_m : float
        CoM height on the skids (m): samples below ``rest_height_m + 0.03`` are contact.
    window_s : float
        Savitzky-Golay window, s.
    min_duration_s : float
        Shorter usable data is refused ("not identifiable").
    """
    raw = read_topics(path)
    return flight_from_topics(raw, rest_height_m, window_s, min_duration_s, source=str(path))


def flight_from_topics(raw: RawTopics, rest_height_m: float, window_s: float = 0.25,
                       min_duration_s: float = 4.0, source: str = "") -> FlightData:
    dropped: list[tuple[float, float, str]] = []
    # --- mocap grid: drop non-finite poses, find gaps
    ok = np.all(np.isfinite(raw.pos), axis=1) & np.all(np.isfinite(raw.quat), axis=1)
    tp_all = raw.pose_t
    if np.count_nonzero(ok) < 10:
        raise DiagnosisInputError("/thor/mocap/pose: fewer than 10 finite samples")
    tp, pos_raw, q_raw = tp_all[ok], raw.pos[ok], raw.quat[ok]
    dts = np.diff(tp)
    if not np.all(dts > 0):
        raise DiagnosisInputError("/thor/mocap/pose: stamps do not increase")
    dt = float(np.mean(dts[dts < 3 * np.median(dts)]))
    t = np.arange(tp[0], tp[-1] + 1e-12, dt)
    n = t.size
    # uniform grid: position linear, attitude slerp between the bracketing finite samples
    k1 = np.clip(np.searchsorted(tp, t, side="right"), 1, tp.size - 1)
    k0 = k1 - 1
    near = (tp[k1] - tp[k0]) <= 3 * dt
    valid = near.copy()
    for a, b in _spans(~near, t):
        dropped.append((a, b, "mocap gap or non-finite pose"))
    pos = np.column_stack([np.interp(t, tp, pos_raw[:, j]) for j in range(3)])
    s = np.clip((t - tp[k0]) / (tp[k1] - tp[k0]), 0.0, 1.0)
    q = slerp(q_raw[k0], q_raw[k1], s)
    for k in range(1, n):  # sign continuity
        if np.dot(q[k], q[k - 1]) < 0:
            q[k] = -q[k]
    # --- IMU on the grid, gaps and NaN
    gi_ok = np.all(np.isfinite(raw.gyro), axis=1) & np.all(np.isfinite(raw.sf), axis=1)
    ti, gyro, sf = raw.imu_t[gi_ok], raw.gyro[gi_ok], raw.sf[gi_ok]
    if ti.size < 10:
        raise DiagnosisInputError("/thor/imu: fewer than 10 finite samples")
    # interpolated at the grid stamps, not averaged over the interval: an interval mean
    # lowers the gyro noise in the torque channels below the closed-loop part of it (the
    # rate loop feeds the same noise into the throttle), which then stands out as a
    # command-correlated residual (measured on the demo hover; docs/diagnosis.md)
    rates = np.column_stack([np.interp(t, ti, gyro[:, j]) for j in range(3)])
    idt = float(np.median(np.diff(ti)))
    ki = np.searchsorted(ti, t)
    prev_t = ti[np.clip(ki - 1, 0, ti.size - 1)]
    next_t = ti[np.clip(ki, 0, ti.size - 1)]
    gap_i = (next_t - prev_t > 5 * idt) | (t < ti[0]) | (t > ti[-1])
    for a, b in _spans(gap_i & valid, t):
        dropped.append((a, b, "IMU gap or non-finite sample"))
    valid &= ~gap_i
    # --- actuators, zero-order hold
    a_ok = np.all(np.isfinite(raw.act[:, :4]), axis=1)
    ta, act = raw.act_t[a_ok], raw.act[a_ok]
    if ta.size < 2:
        raise DiagnosisInputError("/thor/actuators: fewer than 2 finite commands")
    act = act.copy()
    act[:, 4:6] = np.where(np.isfinite(act[:, 4:6]), act[:, 4:6], 0.0)
    ka = np.searchsorted(ta, t, side="right") - 1
    cmd = act[np.clip(ka, 0, ta.size - 1)]
    adt = float(np.median(np.diff(ta)))
    held = t - ta[np.clip(ka, 0, ta.size - 1)]
    gap_a = (ka < 0) | (held > max(10 * adt, 0.1))
    for a, b in _spans(gap_a & valid, t):
        dropped.append((a, b, "actuator gap or non-finite command"))
    valid &= ~gap_a
    # --- derivatives
    w = int(round(window_s / dt)) | 1
    w = max(w, 7)
    if n < 3 * w:
        raise DiagnosisInputError(f"not identifiable: only {n * dt:.2f} s of mocap data")
    vel = np.column_stack([np.convolve(pos[:, j], _sg(w, 3, 1, dt), mode="same") for j in range(3)])
    acc = np.column_stack([np.convolve(pos[:, j], _sg(w, 2, 2, dt), mode="same") for j in range(3)])
    rdot = np.column_stack([np.convolve(rates[:, j], _sg(w, 2, 1, dt), mode="same") for j in range(3)])
    # invalidate the filter's reach around every invalid sample and the ends
    bad = ~valid
    bad[: w] = True
    bad[-w:] = True
    spread = np.convolve(bad.astype(float), np.ones(w), mode="same") > 0
    valid = ~spread
    contact = pos[:, 2] < rest_height_m + 0.03
    contact_s = np.convolve(contact.astype(float), np.ones(2 * w + 1), mode="same") > 0
    for a, b in _spans(contact_s & valid, t):
        dropped.append((a, b, "ground contact"))
    valid &= ~contact_s
    usable = np.count_nonzero(valid) * dt
    if usable < min_duration_s:
        raise DiagnosisInputError(
            f"not identifiable: {usable:.1f} s of usable flight (need {min_duration_s:.0f} s; "
            f"{len(dropped)} spans dropped: gaps, NaN or ground contact)")
    return FlightData(t=t - t[0], dt=dt, position=pos, velocity=vel, acceleration=acc, quaternion=q, rates=rates,
                      rates_dot=rdot, command=cmd, valid=valid, sg_window=w,
                      dropped=[(a - t[0], b - t[0], r) for (a, b, r) in dropped],
                      raw_command_t=ta - t[0], raw_command=act, imu_t=ti - t[0], imu_gyro=gyro, imu_sf=sf,
                      source=source)
