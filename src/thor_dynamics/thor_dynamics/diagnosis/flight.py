"""Stage 1 of the diagnosis: a recording in, the measured flight on a uniform grid out.

Reads whatever of these a recording has (simulated or imported from a real log,
docs/import.md); nothing it does not use is required, the magnetometer is never read, and
``/thor/ground_truth/odom`` is never opened:

| topic | gives | needed for |
|---|---|---|
| ``/thor/mocap/pose`` or ``/thor/mocap/position`` | position (and attitude) | every channel (required) |
| ``/thor/imu`` | gyro (per axis; NaN axes are absent), specific force | torque channels (rates) |
| ``/thor/actuators`` | commands, by the vehicle's actuator names | every model prediction (required) |
| ``/thor/battery`` | voltage | thrust-drift candidate |
| ``/thor/mode`` | flight modes | segmentation (otherwise inferred) |

Which wrench channels each combination can assess is :func:`assessable_channels`.

Stamps: the position stream's median interval sets the grid. An interval longer than
``max(gap_factor x median, gap_min_s)`` is a *gap* (the samples around it are dropped);
shorter irregular intervals are *jitter* (kept, counted). Derivatives come from one linear
smoothing kernel and its derivatives (:class:`Smoother`): the measured acceleration is
``h'' * p``, and every model prediction is smoothed by the same ``h`` so that measured and
predicted wrenches carry the same filter. The default ``h`` is the Savitzky-Golay one of a
0.25 s window; a tracked point off the spin axis (``sensors.tracked_point_radius_m`` > 0:
a once-per-revolution circle in the position) gets a low-pass FIR whose stop band starts
below the spin frequency.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.ndimage import convolve1d
from scipy.signal import firwin, savgol_coeffs

from thor_msgs_py import cdr, names
from thor_msgs_py.recording import RecordingError, iter_raw

from ..monocopter import MonocopterDescription

TOPIC_POSITION = names.TOPIC_MOCAP_POSITION
READ_TOPICS = (names.TOPIC_MOCAP_POSE, TOPIC_POSITION, names.TOPIC_IMU, names.TOPIC_ACTUATORS, names.TOPIC_BATTERY,
               names.TOPIC_MODE)
CHANNELS = ("force_x_world", "force_y_world", "force_z_world", "torque_x_body", "torque_y_body", "torque_z_body")


class DiagnosisInputError(ValueError):
    """The recording cannot be analysed (missing topics, too short, unreadable)."""


@dataclass(frozen=True)
class FlightSettings:
    """How a recording becomes a flight on a grid."""

    #: Smoothing window (s) of the default (Savitzky-Golay) kernel.
    window_s: float = 0.25
    gap_factor: float = 10.0
    gap_min_s: float = 0.1
    #: Samples lower than rest height + this (m) are ground contact.
    contact_margin_m: float = 0.03
    min_duration_s: float = 4.0


@dataclass
class Smoother:
    """One smoothing kernel ``h`` (unit DC gain) and the derivative kernels built from it.

    ``acc`` = h'' (applied to positions: accelerations), ``vel`` = h', ``rate_dot`` = g'
    (applied to body rates), with ``h`` / ``g`` the kernels that smooth a model's force /
    torque alike (``force``, ``torque``). All odd-length, centred, applied by :func:`smooth`.
    """

    force: np.ndarray
    torque: np.ndarray
    acc: np.ndarray
    vel: np.ndarray
    rate_dot: np.ndarray
    half_width: int
    kind: str

    @classmethod
    def savgol(cls, window: int, dt: float) -> "Smoother":
        """The Savitzky-Golay kernels (order 2) and their matched antiderivatives."""
        acc = savgol_coeffs(window, 2, deriv=2, delta=dt, use="conv")
        rdot = savgol_coeffs(window, 2, deriv=1, delta=dt, use="conv")
        vel = savgol_coeffs(window, 3, deriv=1, delta=dt, use="conv")

        def anti(c: np.ndarray) -> np.ndarray:
            cs = np.concatenate([[0.0], np.cumsum(c)])
            return 0.5 * (cs[:-1] + cs[1:]) * dt

        k2 = anti(anti(acc))
        k1 = anti(rdot)
        return cls(k2 / k2.sum(), k1 / k1.sum(), acc, vel, rdot, window // 2, f"Savitzky-Golay, {window} samples")

    @classmethod
    def lowpass(cls, cutoff_hz: float, dt: float, stop_hz: float) -> "Smoother":
        """A Kaiser-window low-pass FIR (60 dB stop band from ``stop_hz``) and its finite-
        difference derivatives: for a tracked point that circles the spin axis."""
        fs = 1.0 / dt
        width = max(stop_hz - cutoff_hz, 0.5) / (0.5 * fs)
        n = int(math.ceil((60.0 - 7.95) / (14.36 * width / 2.0))) | 1
        n = max(n, 7)
        h = firwin(n, cutoff_hz, window=("kaiser", 5.65), fs=fs)
        h = h / h.sum()
        hp = np.pad(h, 1)
        acc = (hp[2:] - 2 * hp[1:-1] + hp[:-2]) / dt**2
        vel = (hp[2:] - hp[:-2]) / (2 * dt)
        return cls(h, h, acc, vel, vel, n // 2 + 1,
                   f"low-pass FIR {cutoff_hz:.2f} Hz, stop band from {stop_hz:.2f} Hz, {n} taps")


def smooth(a: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """Convolve along axis 0 (same length; edges are invalid and masked by the caller)."""
    return convolve1d(np.asarray(a, dtype=float), kernel[::-1], axis=0, mode="nearest")


@dataclass
class Flight:
    """A measured flight on a uniform grid of N samples (``t`` from the first position sample).

    Attributes
    ----------
    position, velocity, acceleration : (N, 3)
        World ENU (m, m/s, m/s^2): position measurement, and its smoothed derivatives.
    quaternion : (N, 4) or None
        Attitude (w, x, y, z) body -> world when the recording has one.
    rates : (N, 3)
        Body rates (rad/s); NaN in axes not measured. ``rates_source`` says from what.
    rates_dot : (N, 3)
    command : (N, nu)
        Commands in force (zero-order hold) in ``actuator_names`` order.
    valid : (N,) bool
        Usable samples: no gap, no NaN, away from the ends, the filter's reach and the ground.
    """

    t: np.ndarray
    dt: float
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    quaternion: np.ndarray | None
    rates: np.ndarray
    rates_dot: np.ndarray
    rates_source: str
    command: np.ndarray
    actuator_names: tuple[str, ...]
    valid: np.ndarray
    smoother: Smoother
    dropped: list = field(default_factory=list)
    stamps: dict = field(default_factory=dict)
    raw_command_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    raw_command: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    imu_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    imu_gyro: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    imu_sf: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    battery_v: np.ndarray | None = None
    mode: np.ndarray | None = None
    mode_source: str = ""
    provenance: dict | None = None
    source: str = ""
    #: Grid time of t = 0 in the recording's clock, s.
    t0_s: float = 0.0

    @property
    def n(self) -> int:
        return int(self.t.size)

    @property
    def has_attitude(self) -> bool:
        return self.quaternion is not None

    @property
    def gyro_axes(self) -> tuple[bool, bool, bool]:
        ok = np.isfinite(self.imu_gyro).all(axis=0) if self.imu_gyro.size else np.zeros(3, dtype=bool)
        return tuple(bool(x) for x in ok)  # type: ignore[return-value]

    @property
    def channels_present(self) -> dict[str, Any]:
        g = self.gyro_axes
        return {"position": True, "attitude": self.has_attitude, "gyro_axes": [a for a, b in zip("xyz", g) if b],
                "accelerometer": bool(self.imu_sf.size and np.isfinite(self.imu_sf).all()),
                "command": list(self.actuator_names), "battery": self.battery_v is not None,
                "mode": self.mode_source or None, "rates_from": self.rates_source}

    def usable_s(self) -> float:
        return float(np.count_nonzero(self.valid) * self.dt)


def assessable_channels(flight: Flight) -> dict[str, str | None]:
    """For each wrench channel: None when the flight's sensors allow it, else why not."""
    out: dict[str, str | None] = {}
    for c in CHANNELS[:2]:
        out[c] = None if flight.has_attitude else "no attitude: the direction of the thrust in the world is unknown"
    out["force_z_world"] = None
    rates_ok = np.isfinite(flight.rates).all(axis=0)
    for k, c in enumerate(CHANNELS[3:5]):
        out[c] = None if (rates_ok[0] and rates_ok[1] and flight.has_attitude) else (
            "no gyro and no attitude: the roll/pitch rates are unknown")
    out["torque_z_body"] = None if rates_ok[2] else "no spin-rate measurement (gyro z or attitude)"
    return out


# ----------------------------------------------------------------------------- reading

@dataclass
class _Streams:
    pos: list = field(default_factory=list)        # (stamp_ns, x, y, z, qw, qx, qy, qz)
    imu: list = field(default_factory=list)        # (stamp_ns, gx, gy, gz, ax, ay, az)
    act: list = field(default_factory=list)        # (stamp_ns, *values in actuator order)
    act_names: set = field(default_factory=set)
    battery: list = field(default_factory=list)    # (stamp_ns, volts)
    mode: list = field(default_factory=list)       # (log_ns, text)
    counts: dict = field(default_factory=dict)


def read_streams(path: str | Path, actuator_names: tuple[str, ...]) -> _Streams:
    """Decode the topics the diagnosis uses (never the ground truth, never the magnetometer)."""
    path = Path(path)
    if not path.exists():
        raise DiagnosisInputError(f"recording {str(path)!r}: no such file or folder")
    s = _Streams()
    want = set(READ_TOPICS)
    try:
        for topic, type_name, log_ns, payload in iter_raw(path):
            s.counts[topic] = s.counts.get(topic, 0) + 1
            if topic not in want:
                continue
            if topic == names.TOPIC_MOCAP_POSE:
                pp = cdr.decode_pose(payload)
                s.pos.append((pp.stamp_ns, *pp.position_m, *pp.quaternion_wxyz))
            elif topic == TOPIC_POSITION:
                pt = cdr.decode_point(payload)
                s.pos.append((pt.stamp_ns, *pt.position_m, math.nan, math.nan, math.nan, math.nan))
            elif topic == names.TOPIC_IMU:
                im = cdr.decode_imu(payload)
                s.imu.append((im.stamp_ns, *im.gyro_rad_s, *im.specific_force_m_s2))
            elif topic == names.TOPIC_ACTUATORS:
                js = cdr.decode_joint_state(payload)
                row = [math.nan] * len(actuator_names)
                for nm, v in zip(js.name, js.position):
                    s.act_names.add(nm)
                    if nm in actuator_names:
                        row[actuator_names.index(nm)] = float(v)
                s.act.append((js.stamp_ns, *row))
            elif topic == names.TOPIC_BATTERY:
                bt = cdr.decode_battery(payload)
                s.battery.append((bt.stamp_ns, float(bt.voltage_v)))
            elif topic == names.TOPIC_MODE:
                s.mode.append((log_ns, cdr.decode_mode(payload, log_ns).mode))
    except RecordingError as exc:
        raise DiagnosisInputError(f"recording {str(path)!r}: {exc}") from None
    except (KeyError, ValueError, AssertionError) as exc:
        raise DiagnosisInputError(f"recording {str(path)!r}: a message cannot be decoded ({exc})") from None
    present = ", ".join(f"{k} ({v})" for k, v in sorted(s.counts.items())) or "nothing"
    if not s.pos:
        raise DiagnosisInputError(f"recording {str(path)!r}: no position ({names.TOPIC_MOCAP_POSE} or {TOPIC_POSITION}); "
                                  f"present: {present}")
    if not s.act:
        raise DiagnosisInputError(f"recording {str(path)!r}: no commands ({names.TOPIC_ACTUATORS}); present: {present}")
    missing = [a for a in actuator_names if a not in s.act_names]
    if len(missing) == len(actuator_names):
        raise DiagnosisInputError(
            f"recording {str(path)!r}: {names.TOPIC_ACTUATORS} names {sorted(s.act_names)}, none of the vehicle's "
            f"actuators {list(actuator_names)}: is it the right vehicle?")
    return s


def read_provenance(path: str | Path) -> dict | None:
    """The import metadata of a recording imported from a real log (docs/import.md), or None."""
    from thor_msgs_py.recording import read_import_metadata

    try:
        meta = read_import_metadata(path)
    except (RecordingError, OSError, ValueError):
        return None
    if meta is None:
        return None
    out = {}
    for k, v in dict(meta).items():
        if isinstance(v, str) and v[:1] in "[{":
            try:
                out[k] = json.loads(v)
                continue
            except ValueError:
                pass
        out[k] = v
    return out


# ----------------------------------------------------------------------------- quaternions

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


def exp_quat(rv: np.ndarray) -> np.ndarray:
    """Unit quaternions (N, 4) of rotation vectors (N, 3)."""
    ang = np.linalg.norm(rv, axis=1)
    k = np.where(ang > 1e-12, np.sin(0.5 * ang) / np.maximum(ang, 1e-12), 0.5)
    return np.column_stack([np.cos(0.5 * ang), rv * k[:, None]])


def slerp(q0: np.ndarray, q1: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Spherical interpolation q0 -> q1 at fractions s (N,)."""
    rv = rotation_vector(quat_mul(quat_conj(q0), q1)) * s[:, None]
    out = quat_mul(q0, exp_quat(rv))
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def rotations(q: np.ndarray) -> np.ndarray:
    """Body -> world rotation matrices (N, 3, 3) of quaternions (N, 4) (w, x, y, z)."""
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1)], axis=-2)


# ----------------------------------------------------------------------------- the grid

def spans(mask: np.ndarray, t: np.ndarray) -> list[tuple[float, float]]:
    """(t0, t1) of the runs where ``mask`` is true."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    return [(float(t[a]), float(t[b - 1])) for a, b in zip(edges[::2], edges[1::2])]


def _intervals(stamps_s: np.ndarray, st: FlightSettings) -> tuple[float, np.ndarray, dict]:
    d = np.diff(stamps_s)
    med = float(np.median(d)) if d.size else 0.0
    gap_thr = max(st.gap_factor * med, st.gap_min_s)
    gaps = d > gap_thr
    irregular = (~gaps) & (np.abs(d - med) > 0.5 * med)
    mean_ok = float(np.mean(d[~gaps])) if np.any(~gaps) else med
    info = {"median_interval_s": med, "mean_interval_s": mean_ok, "gap_threshold_s": gap_thr, "gaps": int(np.count_nonzero(gaps)),
            "jitter_intervals": int(np.count_nonzero(irregular)),
            "p99_interval_s": float(np.quantile(d, 0.99)) if d.size else 0.0, "max_interval_s": float(d.max()) if d.size else 0.0}
    return gap_thr, gaps, info


def load(path: str | Path, vehicle: MonocopterDescription, settings: FlightSettings = FlightSettings()) -> Flight:
    """Read a recording and put it on the grid (see the module docstring).

    Raises
    ------
    DiagnosisInputError
        Unreadable recording, no position or commands, too little usable flight.
    """
    s = read_streams(path, vehicle.actuator_names)
    fl = from_streams(s, vehicle, settings, source=str(path))
    fl.provenance = read_provenance(path)
    return fl


def from_streams(s: _Streams, vehicle: MonocopterDescription, st: FlightSettings, source: str = "") -> Flight:
    dropped: list[tuple[float, float, str]] = []
    pos = np.array(s.pos, dtype=float)
    pos = pos[np.argsort(pos[:, 0], kind="stable")]
    ok = np.all(np.isfinite(pos[:, 1:4]), axis=1)
    have_att = bool(np.any(np.all(np.isfinite(pos[:, 4:8]), axis=1)))
    if have_att:
        ok &= np.all(np.isfinite(pos[:, 4:8]), axis=1)
    if np.count_nonzero(ok) < 10:
        raise DiagnosisInputError("position: fewer than 10 finite samples")
    t0_ns = pos[ok][0, 0]
    tp = (pos[ok, 0] - t0_ns) * 1e-9
    if not np.all(np.diff(tp) > 0):
        keep = np.concatenate([[True], np.diff(tp) > 0])
        tp, okpos = tp[keep], pos[ok][keep]
    else:
        okpos = pos[ok]
    gap_thr, gaps, stamp_info = _intervals(tp, st)
    # the mean interval outside gaps: a 120 Hz stream on a 1 ms clock alternates 8 and 9 ms
    dt = stamp_info["mean_interval_s"]
    t = np.arange(tp[0], tp[-1] + 1e-12, dt)
    n = t.size
    k1 = np.clip(np.searchsorted(tp, t, side="right"), 1, tp.size - 1)
    k0 = k1 - 1
    near = (tp[k1] - tp[k0]) <= gap_thr
    valid = near.copy()
    for a, b in spans(~near, t):
        dropped.append((a, b, "position gap"))
    p_raw = okpos[:, 1:4]
    position = np.column_stack([np.interp(t, tp, p_raw[:, j]) for j in range(3)])
    quat = None
    if have_att:
        q_raw = okpos[:, 4:8] / np.linalg.norm(okpos[:, 4:8], axis=1, keepdims=True)
        for k in range(1, q_raw.shape[0]):
            if np.dot(q_raw[k], q_raw[k - 1]) < 0:
                q_raw[k] = -q_raw[k]
        sfrac = np.clip((t - tp[k0]) / (tp[k1] - tp[k0]), 0.0, 1.0)
        quat = slerp(q_raw[k0], q_raw[k1], sfrac)
        for k in range(1, n):
            if np.dot(quat[k], quat[k - 1]) < 0:
                quat[k] = -quat[k]
    stamps = {"position": stamp_info}
    # ---- IMU
    imu_t = np.zeros(0)
    gyro = np.zeros((0, 3))
    sf = np.zeros((0, 3))
    rates = np.full((n, 3), np.nan)
    rates_source = "none"
    if s.imu:
        im = np.array(s.imu, dtype=float)
        im = im[np.argsort(im[:, 0], kind="stable")]
        imu_t = (im[:, 0] - t0_ns) * 1e-9
        gyro, sf = im[:, 1:4], im[:, 4:7]
        axes = np.isfinite(gyro).mean(axis=0) > 0.5
        if np.any(axes):
            rows = np.all(np.isfinite(gyro[:, axes]), axis=1)
            ti = imu_t[rows]
            if ti.size >= 10:
                g_thr, _g, g_info = _intervals(ti, st)
                stamps["imu"] = g_info
                for j in range(3):
                    if axes[j]:
                        rates[:, j] = np.interp(t, ti, gyro[rows, j])
                ki = np.searchsorted(ti, t)
                prev_t = ti[np.clip(ki - 1, 0, ti.size - 1)]
                next_t = ti[np.clip(ki, 0, ti.size - 1)]
                gap_i = (next_t - prev_t > g_thr) | (t < ti[0]) | (t > ti[-1])
                for a, b in spans(gap_i & valid, t):
                    dropped.append((a, b, "IMU gap"))
                valid &= ~gap_i
                rates_source = "gyro" if axes.all() else f"gyro ({', '.join(a for a, b in zip('xyz', axes) if b)} only)"
        gyro = np.where(np.isfinite(gyro), gyro, np.nan)
    # ---- actuators (zero-order hold)
    act = np.array(s.act, dtype=float)
    act = act[np.argsort(act[:, 0], kind="stable")]
    ta = (act[:, 0] - t0_ns) * 1e-9
    cmd_raw = act[:, 1:]
    for j, nm in enumerate(vehicle.actuator_names):
        if not np.any(np.isfinite(cmd_raw[:, j])):
            cmd_raw[:, j] = 0.0  # an actuator the recording does not carry: held at zero, said in notes
            dropped.append((float(t[0]), float(t[0]), f"actuator {nm} not recorded: taken as 0"))
    a_ok = np.all(np.isfinite(cmd_raw), axis=1)
    ta, cmd_raw = ta[a_ok], cmd_raw[a_ok]
    if ta.size < 2:
        raise DiagnosisInputError(f"{names.TOPIC_ACTUATORS}: fewer than 2 finite commands")
    a_thr, _a, a_info = _intervals(ta, st)
    stamps["actuators"] = a_info
    ka = np.searchsorted(ta, t, side="right") - 1
    command = cmd_raw[np.clip(ka, 0, ta.size - 1)]
    held = t - ta[np.clip(ka, 0, ta.size - 1)]
    gap_a = (ka < 0) | (held > a_thr)
    for a, b in spans(gap_a & valid, t):
        dropped.append((a, b, "actuator gap"))
    valid &= ~gap_a
    # ---- battery and mode
    battery = None
    if s.battery:
        bat = np.array(s.battery, dtype=float)
        bat = bat[np.isfinite(bat[:, 1]) & (bat[:, 1] > 0)]
        if bat.shape[0] >= 2:
            battery = np.interp(t, (bat[:, 0] - t0_ns) * 1e-9, bat[:, 1])
    mode = None
    mode_source = ""
    if s.mode:
        mt = np.array([(m[0] - t0_ns) * 1e-9 for m in s.mode])
        order = np.argsort(mt, kind="stable")
        labels = [s.mode[i][1] for i in order]
        mt = mt[order]
        km = np.clip(np.searchsorted(mt, t, side="right") - 1, 0, len(labels) - 1)
        mode = np.array(labels, dtype=object)[km]
        mode_source = names.TOPIC_MODE
    # ---- smoothing and derivatives
    smoother = _smoother(vehicle, st, dt, rates)
    w = smoother.half_width
    if n < 6 * w + 10:
        raise DiagnosisInputError(f"not identifiable: only {n * dt:.2f} s of position data")
    # edges padded with the nearest sample (the samples within the kernel of an end are invalid
    # anyway, but the model's smoothed inputs reach further: a zero-padded end spiked to 670 m/s)
    velocity = smooth(position, smoother.vel[::-1])
    acceleration = smooth(position, smoother.acc[::-1])
    if rates_source == "none" and quat is not None:
        rates = _rates_from_attitude(quat, dt)
        rates_source = "mocap attitude"
    elif quat is not None and not np.isfinite(rates).all():
        ra = _rates_from_attitude(quat, dt)
        rates = np.where(np.isfinite(rates), rates, ra)
        rates_source += " + mocap attitude"
    rates_dot = np.column_stack([smooth(rates[:, j:j + 1], smoother.rate_dot[::-1])[:, 0]
                                 if np.isfinite(rates[:, j]).all() else np.full(n, np.nan) for j in range(3)])
    # every derivative and every smoothed prediction at a sample uses the samples within the
    # kernel's half width w of it, and the model's smoothed velocity (setup.model_inputs, a
    # 0.5 s window) a further 0.25 s: the samples that near an invalid one, or an end, are
    # invalid (with w alone, the first 0.1 s of a cruise that starts in a transient named a wind)
    reach = w + int(round(0.25 / dt))
    bad = ~valid
    bad[:reach] = True
    bad[-reach:] = True
    spread = np.convolve(bad.astype(float), np.ones(2 * reach + 1), mode="same") > 0
    valid = ~spread
    contact = position[:, 2] < vehicle.rest_height_m + st.contact_margin_m
    contact_s = np.convolve(contact.astype(float), np.ones(2 * w + 1), mode="same") > 0
    for a, b in spans(contact_s & valid, t):
        dropped.append((a, b, "ground contact"))
    valid &= ~contact_s
    usable = np.count_nonzero(valid) * dt
    if usable < st.min_duration_s:
        reasons: dict[str, int] = {}
        for _s0, _s1, r in dropped:
            reasons[r] = reasons.get(r, 0) + 1
        why = ", ".join(f"{v} {k}" for k, v in reasons.items()) or "the filter's reach at the ends"
        jit = stamp_info["jitter_intervals"]
        raise DiagnosisInputError(
            f"not identifiable: {usable:.1f} s of usable flight (need {st.min_duration_s:.0f} s); dropped: {why}; "
            f"{jit} jittery intervals were kept (not gaps: gap threshold {gap_thr * 1e3:.0f} ms)")
    return Flight(t=t - t[0], dt=dt, position=position, velocity=velocity, acceleration=acceleration, quaternion=quat,
                  rates=rates, rates_dot=rates_dot, rates_source=rates_source, command=command,
                  actuator_names=vehicle.actuator_names, valid=valid, smoother=smoother,
                  dropped=[(a - t[0], b - t[0], r) for (a, b, r) in dropped], stamps=stamps,
                  raw_command_t=ta - t[0], raw_command=cmd_raw, imu_t=imu_t - t[0], imu_gyro=gyro, imu_sf=sf,
                  battery_v=battery, mode=mode, mode_source=mode_source, source=source, t0_s=float(t0_ns * 1e-9 + t[0]))


def _smoother(vehicle: MonocopterDescription, st: FlightSettings, dt: float, rates: np.ndarray) -> Smoother:
    r = vehicle.sensors.tracked_point_radius_m
    if r > 0:
        wz = rates[:, 2]
        spin = float(np.nanmedian(np.abs(wz))) if np.isfinite(wz).any() else 0.0
        if not spin > 0:
            spin = abs(vehicle.hover_spin_rad_s)
        if spin > 0:
            f_spin = spin / (2 * math.pi)
            # the circle of the tracked point is r omega^2 in acceleration: 60 dB from 0.8 f_spin
            return Smoother.lowpass(0.3 * f_spin, dt, 0.8 * f_spin)
    window = max(int(round(st.window_s / dt)) | 1, 7)
    return Smoother.savgol(window, dt)


def _rates_from_attitude(q: np.ndarray, dt: float) -> np.ndarray:
    """Body rates (N, 3) from consecutive attitudes (central, over two intervals)."""
    rv = rotation_vector(quat_mul(quat_conj(q[:-2]), q[2:])) / (2 * dt)
    return np.vstack([rv[:1], rv, rv[-1:]])


def mode_segments(flight: Flight, vehicle: MonocopterDescription, min_s: float = 1.0) -> list[tuple[str, int, int]]:
    """Flight-mode segments (mode, i0, i1) on the grid: from ``/thor/mode`` when recorded,
    otherwise from the collective command and the spin rate (HOVER, TRANSITION, CRUISE).
    Segments shorter than ``min_s`` are merged into their predecessor."""
    n = flight.n
    if flight.mode is not None:
        lab = np.array([("TRANSITION" if m in ("FT_A", "FT_B") else str(m)) for m in flight.mode], dtype=object)
        source = "recorded"
    else:
        lab = np.array(["HOVER"] * n, dtype=object)
        source = "inferred"
        if vehicle.collective:
            idx = [vehicle.actuator_names.index(c) for c in vehicle.collective]
            wing = flight.command[:, idx].mean(axis=1)
            p = vehicle.thor
            hover = p.actuators.hover_wing_angle_rad if p is not None else float(np.min(wing))
            cruise = p.actuators.cruise_wing_angle_rad if p is not None else float(np.max(wing))
            spin = np.abs(np.nan_to_num(flight.rates[:, 2]))
            frac = (wing - hover) / max(cruise - hover, 1e-6)
            lab[frac > 0.1] = "TRANSITION"
            lab[(frac > 0.9) & (spin < 3.0)] = "CRUISE"
    _ = source
    segs: list[list] = []
    for i in range(n):
        if segs and segs[-1][0] == lab[i]:
            segs[-1][2] = i + 1
        else:
            segs.append([lab[i], i, i + 1])
    merged: list[list] = []
    for sg in segs:
        if merged and (sg[2] - sg[1]) * flight.dt < min_s:
            merged[-1][2] = sg[2]
        else:
            merged.append(sg)
    return [(str(a), int(b), int(c)) for a, b, c in merged]
