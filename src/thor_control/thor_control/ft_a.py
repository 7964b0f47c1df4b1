"""FT-a (Sec. 3.2): stop the spin while the wings rotate to the cruise angle.

A cascaded attitude -> body-rate controller in the style of PX4's multicopter controller
(Sec. 3.2 cites PX4 [24, 25]; no code is taken from it):

* :class:`AttitudeController` — quaternion error with tilt priority: the reduced attitude
  that only aligns the thrust axis (body z) with the wanted one is reached first, the yaw
  about it is mixed in with ``yaw_weight``; rate setpoint = P * error + yaw-rate
  feed-forward, clamped. In FT-a the wanted body z is world Z and the yaw rate is 0
  (Sec. 3.2: "a desired attitude for pitch and roll is set such that the body z-axis
  coincides with the inertial Z-axis. The desired yaw rate is set to zero").
* :class:`RateController` — PID on the body rates with feed-forward; the integrator stops in
  the direction an axis is saturated by the allocation, and is clamped; rate setpoints can be
  given directly (FT-b's tables command body rates, Sec. 3.3).
* :class:`ControlAllocator` — wanted body thrust and torques -> the two motors and the two
  flaps, from the effectiveness of the model itself (``thor_dynamics.model.wrench``) at the
  wing angle and spin rate of that instant: a table over (wing angle, omega_z) of the
  wrench at a reference command and its derivative by the four commands, interpolated,
  inverted by weighted least squares with box limits (torques about x, y first, then thrust,
  then yaw).

The wing angle is not a torque actuator: it is scheduled to the cruise angle at the
servo's rate (Table A.2, 1 rad/s), and the controller tracks the servo's position with the
same first-order + rate-limit model the simulator uses.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from thor_dynamics.model import initial_state, wrench
from thor_dynamics.params import VehicleParams

# ---------------------------------------------------------------- quaternions (w, x, y, z)


def quat_mul(a: Any, b: Any) -> np.ndarray:
    """Hamilton product a (x) b."""
    aw, ax, ay, az = (float(v) for v in a)
    bw, bx, by, bz = (float(v) for v in b)
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


def quat_conj(q: np.ndarray) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def _cross3(a: Any, b: Any) -> tuple[float, float, float]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """v rotated by q (body -> world for the project's convention); q of unit norm."""
    w, u = float(q[0]), (float(q[1]), float(q[2]), float(q[3]))
    vv = (float(v[0]), float(v[1]), float(v[2]))
    t = _cross3(u, vv)
    t = (2 * t[0], 2 * t[1], 2 * t[2])
    c = _cross3(u, t)
    return np.array([vv[i] + w * t[i] + c[i] for i in range(3)])


def quat_from_two_vectors(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Shortest rotation taking unit vector a to unit vector b (a half turn if opposite)."""
    c = float(a[0] * b[0] + a[1] * b[1] + a[2] * b[2])
    if c < -1.0 + 1e-9:
        perp = np.array(_cross3(a, (1.0, 0.0, 0.0)))
        if np.linalg.norm(perp) < 1e-6:
            perp = np.array(_cross3(a, (0.0, 1.0, 0.0)))
        perp /= np.linalg.norm(perp)
        return np.array([0.0, *perp])
    ax = _cross3(a, b)
    q = np.array([1.0 + c, ax[0], ax[1], ax[2]])
    return q / math.sqrt(float(q @ q))


def quat_canonical(q: np.ndarray) -> np.ndarray:
    """q or -q, whichever has w >= 0 (same rotation)."""
    return -q if q[0] < 0 else q


def quat_integrate(q: np.ndarray, omega_body: np.ndarray, dt: float) -> np.ndarray:
    """q (x) exp(omega dt / 2): attitude propagated by body rates over dt."""
    wx, wy, wz = (float(v) for v in omega_body)
    n = math.sqrt(wx * wx + wy * wy + wz * wz)
    if n * dt < 1e-12:
        return q
    s = math.sin(0.5 * n * dt) / n
    out = quat_mul(q, (math.cos(0.5 * n * dt), s * wx, s * wy, s * wz))
    return out / math.sqrt(float(out @ out))


# ---------------------------------------------------------------- attitude

_EZ = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class AttitudeGains:
    """P gains on the attitude error (1/s), yaw weight (0..1) and rate limits (rad/s)."""

    kp: tuple[float, float, float] = (6.0, 6.0, 2.0)
    yaw_weight: float = 0.0
    max_rate_rad_s: tuple[float, float, float] = (4.0, 4.0, 40.0)


@dataclass
class AttitudeStatus:
    rate_sp: tuple[float, float, float] = (0.0, 0.0, 0.0)
    error: tuple[float, float, float] = (0.0, 0.0, 0.0)
    invalid_input: bool = False
    invalid_count: int = 0


@dataclass
class AttitudeController:
    """``update(q, q_sp, dt, yaw_rate_ff=0) -> body-rate setpoint (3,)`` (rad/s).

    q, q_sp: (w, x, y, z) body -> world; q and -q give the same output.
    """

    gains: AttitudeGains = field(default_factory=AttitudeGains)
    status: AttitudeStatus = field(default_factory=AttitudeStatus)

    def reset(self) -> None:
        self.status = AttitudeStatus()

    def update(self, q: np.ndarray, q_sp: np.ndarray, dt_s: float, yaw_rate_ff: float = 0.0) -> np.ndarray:
        st, g = self.status, self.gains
        q = np.asarray(q, float)
        qd = np.asarray(q_sp, float)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd)) and math.isfinite(yaw_rate_ff)
                and np.linalg.norm(q) > 0 and np.linalg.norm(qd) > 0):
            st.invalid_input = True
            st.invalid_count += 1
            return np.array(st.rate_sp)
        st.invalid_input = False
        q = q / math.sqrt(float(q @ q))
        qd = qd / math.sqrt(float(qd @ qd))
        e_z = quat_rotate(q, _EZ)
        e_z_d = quat_rotate(qd, _EZ)
        # tilt priority: first the rotation that only aligns the thrust axes ...
        qd_red = quat_mul(quat_from_two_vectors(e_z, e_z_d), q)
        # ... then the yaw about it, weighted
        q_mix = quat_canonical(quat_mul(quat_conj(qd_red), qd))
        wz = min(max(q_mix[0], -1.0), 1.0)
        zz = min(max(q_mix[3], -1.0), 1.0)
        q_mix = np.array([math.cos(g.yaw_weight * math.acos(wz)), 0.0, 0.0, math.sin(g.yaw_weight * math.asin(zz))])
        qd = quat_mul(qd_red, q_mix)
        qe = quat_canonical(quat_mul(quat_conj(q), qd))
        err = 2.0 * qe[1:]
        rate = np.array(g.kp) * err
        # yaw-rate feed-forward about the world Z axis, expressed in the body frame
        if yaw_rate_ff != 0.0:
            rate = rate + quat_rotate(quat_conj(q), _EZ) * yaw_rate_ff
        rate = np.clip(rate, -np.array(g.max_rate_rad_s), np.array(g.max_rate_rad_s))
        st.rate_sp = (float(rate[0]), float(rate[1]), float(rate[2]))
        st.error = (float(err[0]), float(err[1]), float(err[2]))
        return rate


# ---------------------------------------------------------------- body rates


@dataclass(frozen=True)
class RateGains:
    """Body-rate PID (per axis x, y, z) giving an angular-acceleration demand (rad/s²)."""

    kp: tuple[float, float, float] = (6.0, 6.0, 1.0)
    ki: tuple[float, float, float] = (2.0, 2.0, 0.0)
    kd: tuple[float, float, float] = (0.0, 0.0, 0.0)
    ff: tuple[float, float, float] = (0.0, 0.0, 0.0)
    integral_limit: tuple[float, float, float] = (3.0, 3.0, 3.0)
    dt_min_s: float = 1e-4
    dt_max_s: float = 0.05


@dataclass
class RateStatus:
    output: tuple[float, float, float] = (0.0, 0.0, 0.0)
    integral: tuple[float, float, float] = (0.0, 0.0, 0.0)
    error: tuple[float, float, float] = (0.0, 0.0, 0.0)
    invalid_input: bool = False
    invalid_count: int = 0
    dt_clamped_count: int = 0


@dataclass
class RateController:
    """``update(rate, rate_sp, dt, saturated_pos, saturated_neg) -> angular accel demand (3,)``.

    ``saturated_pos[i]`` / ``saturated_neg[i]``: the allocation could not give more / less
    on axis i at the last step; the integrator then does not move that way.
    """

    gains: RateGains = field(default_factory=RateGains)
    status: RateStatus = field(default_factory=RateStatus)

    def __post_init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._i = np.zeros(3)
        self._last_rate: np.ndarray | None = None
        self.status = RateStatus()

    def update(self, rate: np.ndarray, rate_sp: np.ndarray, dt_s: float,
               saturated_pos: Any = (False, False, False), saturated_neg: Any = (False, False, False)) -> np.ndarray:
        g, st = self.gains, self.status
        w = np.asarray(rate, float).reshape(3)
        sp = np.asarray(rate_sp, float).reshape(3)
        if not (np.all(np.isfinite(w)) and np.all(np.isfinite(sp))):
            st.invalid_input = True
            st.invalid_count += 1
            return np.array(st.output)
        st.invalid_input = False
        if not math.isfinite(dt_s) or dt_s < g.dt_min_s or dt_s > g.dt_max_s:
            st.dt_clamped_count += 1
            dt_s = g.dt_min_s if not math.isfinite(dt_s) or dt_s < g.dt_min_s else g.dt_max_s
        e = sp - w
        accel = np.zeros(3) if self._last_rate is None else (w - self._last_rate) / dt_s
        self._last_rate = w
        ki = np.array(g.ki)
        for i in range(3):
            di = e[i] * dt_s
            if (di > 0 and saturated_pos[i]) or (di < 0 and saturated_neg[i]):
                di = 0.0
            lim = g.integral_limit[i] / ki[i] if ki[i] > 0 else 0.0
            self._i[i] = min(max(self._i[i] + di, -lim), lim)
        out = np.array(g.kp) * e + ki * self._i - np.array(g.kd) * accel + np.array(g.ff) * sp
        st.output = (float(out[0]), float(out[1]), float(out[2]))
        st.integral = (float(self._i[0]), float(self._i[1]), float(self._i[2]))
        st.error = (float(e[0]), float(e[1]), float(e[2]))
        return out


# ---------------------------------------------------------------- allocation


@dataclass(frozen=True)
class EffectivenessTable:
    """Wrench [F_z, tau_x, tau_y, tau_z] (body) = w0 + B (u - u_ref) over (wing angle, omega_z).

    u = (motor_port, motor_starboard, flap_port, flap_starboard). Built from
    ``thor_dynamics.model.wrench`` at a level state with no translation.
    """

    wing_angles_rad: np.ndarray
    omegas_rad_s: np.ndarray
    w0: np.ndarray  # (n_theta, n_omega, 4)
    b: np.ndarray  # (n_theta, n_omega, 4, 4)
    u_ref: np.ndarray

    @classmethod
    def build(cls, p: VehicleParams, wing_angles_rad: Any = None, omegas_rad_s: Any = None,
              height_m: float = 5.0, airspeed_m_s: float = 0.0, throttle_ref: float = 0.5) -> "EffectivenessTable":
        """Tabulate at a level state at ``height_m`` with the air coming along -body z at
        ``airspeed_m_s`` (the cruise flight direction; 0 for FT-a), linearised about both
        throttles at ``throttle_ref`` and the flaps at 0."""
        th = np.linspace(p.actuators.hover_wing_angle_rad, p.actuators.cruise_wing_angle_rad, 14) \
            if wing_angles_rad is None else np.asarray(wing_angles_rad, float)
        om = np.linspace(0.0, 1.1 * p.control.omega_z_target_rad_s, 9) if omegas_rad_s is None \
            else np.asarray(omegas_rad_s, float)
        u_ref = np.array([throttle_ref, throttle_ref, 0.0, 0.0])
        steps = np.array([0.05, 0.05, 0.05, 0.05])
        w0 = np.zeros((len(th), len(om), 4))
        b = np.zeros((len(th), len(om), 4, 4))

        def wr(x: np.ndarray, u4: np.ndarray, t: float) -> np.ndarray:
            w = wrench(list(x), [u4[0], u4[1], u4[2], u4[3], t, t], p)
            return np.array([float(w.force_body[2]), *(float(v) for v in w.torque_body)])

        for i, t in enumerate(th):
            for j, o in enumerate(om):
                x = initial_state(p, position=(0.0, 0.0, height_m), omega_z_rad_s=float(o))
                x[13:15] = t
                x[5] = airspeed_m_s  # identity attitude: world Z is body z
                base = wr(x, u_ref, float(t))
                w0[i, j] = base
                for k in range(4):
                    du = np.zeros(4)
                    du[k] = steps[k]
                    b[i, j, :, k] = (wr(x, u_ref + du, float(t)) - wr(x, u_ref - du, float(t))) / (2 * steps[k])
        return cls(th, om, w0, b, u_ref)

    def at(self, wing_angle_rad: float, omega_z_rad_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(w0 (4,), B (4, 4)) bilinearly interpolated (clamped to the grid).

        A grid of non-negative rates (FT-a's spin) is looked up with |omega_z|; a grid that
        reaches below 0 (the wings at the cruise angle, where omega_z is the roll rate and
        the wings' roll damping changes sign with it) with the signed rate. Looked up with
        |omega_z| there, a roll at -1 rad/s got the damping torque of +1 rad/s, 0.7 N m the
        wrong way (the FT-b asymmetry between yaw_init -3 and +3, docs/control.md).
        """
        ti, tf = _bracket(self.wing_angles_rad, wing_angle_rad)
        signed = float(self.omegas_rad_s[0]) < 0.0
        oi, of = _bracket(self.omegas_rad_s, omega_z_rad_s if signed else abs(omega_z_rad_s))

        def lerp(a: np.ndarray) -> np.ndarray:
            lo = a[ti, oi] * (1 - of) + a[ti, oi + 1] * of
            hi = a[ti + 1, oi] * (1 - of) + a[ti + 1, oi + 1] * of
            return lo * (1 - tf) + hi * tf

        return lerp(self.w0), lerp(self.b)


def _bracket(grid: np.ndarray, v: float) -> tuple[int, float]:
    v = min(max(v, float(grid[0])), float(grid[-1]))
    i = min(max(int(np.searchsorted(grid, v)) - 1, 0), len(grid) - 2)
    return i, (v - grid[i]) / (grid[i + 1] - grid[i])


@dataclass(frozen=True)
class AllocationWeights:
    """Weights of [F_z, tau_x, tau_y, tau_z] in the least-squares allocation (tilt first)."""

    weights: tuple[float, float, float, float] = (1.0, 100.0, 100.0, 3.0)


@dataclass
class AllocationStatus:
    command: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    achieved: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    saturated_pos: tuple[bool, bool, bool, bool] = (False, False, False, False)
    saturated_neg: tuple[bool, bool, bool, bool] = (False, False, False, False)
    invalid_input: bool = False
    invalid_count: int = 0


@dataclass
class ControlAllocator:
    """``update(demand [F_z, tau_x, tau_y, tau_z], wing_angle, omega_z) -> (4,) commands``.

    Weighted least squares with box limits (throttle 0..1, flaps +-pi/8): solve, clip the
    actuators past a limit, fix them and solve again for the others (at most 4 passes).
    """

    table: EffectivenessTable
    flap_limit_rad: float
    weights: AllocationWeights = field(default_factory=AllocationWeights)
    status: AllocationStatus = field(default_factory=AllocationStatus)

    def reset(self) -> None:
        self.status = AllocationStatus()

    def update(self, demand: np.ndarray, wing_angle_rad: float, omega_z_rad_s: float) -> np.ndarray:
        st = self.status
        d = np.asarray(demand, float).reshape(4)
        if not (np.all(np.isfinite(d)) and math.isfinite(wing_angle_rad) and math.isfinite(omega_z_rad_s)):
            st.invalid_input = True
            st.invalid_count += 1
            return np.array(st.command)
        st.invalid_input = False
        w0, b = self.table.at(wing_angle_rad, omega_z_rad_s)
        lo = np.array([0.0, 0.0, -self.flap_limit_rad, -self.flap_limit_rad])
        hi = np.array([1.0, 1.0, self.flap_limit_rad, self.flap_limit_rad])
        sw = np.sqrt(np.array(self.weights.weights))
        target = d - w0 + b @ self.table.u_ref
        u = np.zeros(4)
        free = np.ones(4, dtype=bool)
        for _ in range(4):
            rhs = target - b[:, ~free] @ u[~free]
            a = sw[:, None] * b[:, free]
            sol, *_ = np.linalg.lstsq(a, sw * rhs, rcond=1e-6)
            u[free] = sol
            over = free & ((u < lo) | (u > hi))
            u = np.clip(u, lo, hi)
            if not np.any(over):
                break
            free &= ~over
            if not np.any(free):
                break
        achieved = w0 + b @ (u - self.table.u_ref)
        miss = d - achieved
        tol = 1e-6 + 1e-3 * np.abs(d)
        st.command = tuple(float(v) for v in u)  # type: ignore[assignment]
        st.achieved = tuple(float(v) for v in achieved)  # type: ignore[assignment]
        st.saturated_pos = tuple(bool(m > t) for m, t in zip(miss, tol))  # type: ignore[assignment]
        st.saturated_neg = tuple(bool(m < -t) for m, t in zip(miss, tol))  # type: ignore[assignment]
        return u


# ---------------------------------------------------------------- the FT-a controller


@dataclass(frozen=True)
class FtAConfig:
    """FT-a settings.

    Attributes
    ----------
    height_sp_m : altitude to hold (m); None: the height at the start of FT-a.
    kp_z_per_s2, kd_z_per_s : altitude PD on the body-z thrust demand.
    wing_rate_rad_s : scheduled rate of the wing-angle command (the servo's own limit).
    gyroscopic_feedforward : add omega x I omega to the torque demand (Eq. 3). Off: at
        33 rad/s it turns every small tilt rate into a torque demand of ~0.45 N m per
        rad/s that the allocation can only meet in the wrong direction (the motors'
        differential gives x and y torque in a fixed ratio, precession Eq. 17 + thrust
        lever), and the craft tumbled within 0.25 s in simulation.
    """

    height_sp_m: float | None = None
    kp_z_per_s2: float = 4.0
    kd_z_per_s: float = 3.0
    wing_rate_rad_s: float = 1.0
    gyroscopic_feedforward: bool = False
    attitude: AttitudeGains = field(default_factory=AttitudeGains)
    rate: RateGains = field(default_factory=RateGains)
    allocation: AllocationWeights = field(default_factory=AllocationWeights)


@dataclass
class FtAStatus:
    t_s: float = 0.0
    wing_angle_estimate_rad: float = 0.0
    wing_command_rad: float = 0.0
    height_m: float = 0.0
    rate_sp: tuple[float, float, float] = (0.0, 0.0, 0.0)
    attitude_from_rates: bool = False


class FtAController:
    """FT-a :class:`~thor_dynamics.scenarios.Controller` (mode ``FT_A``) for the Mini.

    Sensors: gyro (rates), mocap (attitude, propagated with the gyro between samples;
    height). ``set_rate_setpoint(rates)`` bypasses the attitude loop (FT-b tables);
    ``set_rate_setpoint(None)`` returns to it.
    """

    mode = "FT_A"

    def __init__(self, p: VehicleParams, config: FtAConfig | None = None, table: EffectivenessTable | None = None,
                 wing_angle_rad: float | None = None) -> None:
        if not p.actuators.has_collective_servo:
            raise ValueError(f"{p.name}: FT-a needs a collective servo to rotate the wings (THOR-Mini)")
        self.p = p
        self.config = FtAConfig() if config is None else config
        self.table = EffectivenessTable.build(p) if table is None else table
        self.attitude = AttitudeController(self.config.attitude)
        self.rates = RateController(self.config.rate)
        self.allocator = ControlAllocator(self.table, p.actuators.flap_limit_rad, self.config.allocation)
        self.inertia = np.array(p.rigid_body.inertia_kg_m2, dtype=float)
        self.status = FtAStatus()
        a = p.actuators
        self._wing = a.hover_wing_angle_rad if wing_angle_rad is None else wing_angle_rad
        self._wing_cmd = self._wing
        self._q: np.ndarray | None = None
        self._q_ns: int | None = None
        self._pose_ns: int | None = None
        self._z: float | None = None
        self._vz = 0.0
        self._height_sp = self.config.height_sp_m
        self._rate_sp_direct: np.ndarray | None = None
        self._last_t: float | None = None

    def set_rate_setpoint(self, rates_rad_s: Any | None) -> None:
        """Body-rate setpoint (3,) in rad/s, used instead of the attitude loop; None to stop."""
        if rates_rad_s is None:
            self._rate_sp_direct = None
            return
        r = np.asarray(rates_rad_s, float).reshape(3)
        if not np.all(np.isfinite(r)):
            raise ValueError(f"rate setpoint must be 3 finite values, got {r.tolist()}")
        self._rate_sp_direct = r

    def start_from_wing_angle(self, wing_angle_rad: float) -> None:
        """The wings' angle (and command) when FT-a takes over, rad."""
        self._wing = self._wing_cmd = float(wing_angle_rad)

    def _servo(self, dt: float) -> None:
        a = self.p.actuators
        self._wing_cmd = min(self._wing_cmd + self.config.wing_rate_rad_s * dt, a.cruise_wing_angle_rad)
        rate = (self._wing_cmd - self._wing) / a.wing_time_constant_s
        rate = min(max(rate, -a.wing_rate_limit_rad_s), a.wing_rate_limit_rad_s)
        self._wing += rate * dt

    def update(self, t: float, sensors: Any, dt_s: float) -> np.ndarray:
        st = self.status
        g = self.config
        dt = min(max(dt_s, 1e-4), 0.05) if math.isfinite(dt_s) else 0.004
        imu, pose = sensors.imu, sensors.pose
        gyro = np.zeros(3) if imu is None else np.asarray(imu.gyro_rad_s, float)
        if pose is not None and pose.stamp_ns != self._pose_ns:
            dtp = 1.0 / self.p.sensors.mocap_rate_hz if self._pose_ns is None else (pose.stamp_ns - self._pose_ns) * 1e-9
            self._pose_ns = pose.stamp_ns
            self._q = np.asarray(pose.quaternion_wxyz, float)
            self._q_ns = pose.stamp_ns
            z = float(pose.position_m[2])
            if self._z is not None and dtp > 0:
                a = dtp / (0.05 + dtp)
                self._vz += a * ((z - self._z) / dtp - self._vz)
            self._z = z
            if self._height_sp is None:
                self._height_sp = z
        stamp = int(round(t * 1e9))
        q = None
        if self._q is not None and self._q_ns is not None:
            q = quat_integrate(self._q, gyro, max(0.0, (stamp - self._q_ns) * 1e-9))
        # attitude -> rates
        if self._rate_sp_direct is not None:
            rate_sp = self._rate_sp_direct
        elif q is not None:
            rate_sp = self.attitude.update(q, np.array([1.0, 0.0, 0.0, 0.0]), dt, yaw_rate_ff=0.0)
        else:
            rate_sp = np.zeros(3)
        al = self.allocator.status
        acc = self.rates.update(gyro, rate_sp, dt, al.saturated_pos[1:], al.saturated_neg[1:])
        # torque = I acc + omega x I omega  (Eq. 3 solved for the torque)
        torque = self.inertia @ acc + (np.cross(gyro, self.inertia @ gyro) if self.config.gyroscopic_feedforward else 0.0)
        # thrust along body z for the altitude PD, divided by the tilt cosine
        cos_tilt = 1.0 if q is None else max(0.5, float(quat_rotate(q, np.array([0.0, 0.0, 1.0]))[2]))
        z, zsp = (self._z or 0.0), (self._height_sp if self._height_sp is not None else (self._z or 0.0))
        fz = self.p.rigid_body.mass_kg * (self.p.environment.gravity_m_s2 + g.kp_z_per_s2 * (zsp - z)
                                          - g.kd_z_per_s * self._vz) / cos_tilt
        u4 = self.allocator.update(np.array([fz, *torque]), self._wing, float(gyro[2]))
        self._servo(dt)
        st.t_s, st.wing_angle_estimate_rad, st.wing_command_rad, st.height_m = t, self._wing, self._wing_cmd, z
        st.rate_sp = (float(rate_sp[0]), float(rate_sp[1]), float(rate_sp[2]))
        st.attitude_from_rates = self._rate_sp_direct is not None
        return np.array([u4[0], u4[1], u4[2], u4[3], self._wing_cmd, self._wing_cmd])


class HoverThenFtA:
    """Hover (any hover controller) until ``t_switch_s``, then FT-a; mode follows."""

    def __init__(self, hover: Any, ft_a: FtAController, t_switch_s: float) -> None:
        self.hover, self.ft_a, self.t_switch_s = hover, ft_a, t_switch_s
        self.mode = hover.mode

    def update(self, t: float, sensors: Any, dt_s: float) -> np.ndarray:
        if t < self.t_switch_s:
            self._last = self.hover.update(t, sensors, dt_s)
            return self._last
        if self.mode != self.ft_a.mode:
            self.mode = self.ft_a.mode
            if getattr(self, "_last", None) is not None:
                self.ft_a.start_from_wing_angle(float(self._last[4]))
        return self.ft_a.update(t, sensors, dt_s)
