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

import importlib
import math
from bisect import bisect_left
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from thor_dynamics.model import initial_state, wrench
from thor_dynamics.params import VehicleParams


def _private_gufunc(name: str = "solve1") -> Any:
    """numpy's private LAPACK gufunc ``name`` behind np.linalg.solve (``solve1``, see lu_solve) or
    np.linalg.lstsq (``lstsq``, see lstsq_solve), or None where this numpy has none (then those
    are the public calls)."""
    try:
        return getattr(importlib.import_module("numpy.linalg._umath_linalg"), name)
    except (ImportError, AttributeError):
        return None


_solve1 = _private_gufunc("solve1")
_lstsq = _private_gufunc("lstsq")

# ---------------------------------------------------------------- quaternions (w, x, y, z)


def _qmul(a: Any, b: Any) -> tuple[float, float, float, float]:
    """Hamilton product a (x) b of two 4-sequences, as a tuple (the per-tick core: no array)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def _qrot(q: Any, v: Any) -> tuple[float, float, float]:
    """v rotated by the unit quaternion q, as a tuple (v + w t + u x t, t = 2 u x v)."""
    w, ux, uy, uz = q
    vx, vy, vz = v
    tx, ty, tz = 2 * (uy * vz - uz * vy), 2 * (uz * vx - ux * vz), 2 * (ux * vy - uy * vx)
    return (vx + w * tx + (uy * tz - uz * ty), vy + w * ty + (uz * tx - ux * tz), vz + w * tz + (ux * ty - uy * tx))


def _floats(v: Any) -> tuple[float, ...]:
    return tuple(v.tolist()) if isinstance(v, np.ndarray) else tuple(map(float, v))


def quat_mul(a: Any, b: Any) -> np.ndarray:
    """Hamilton product a (x) b."""
    return np.array(_qmul(_floats(a), _floats(b)))


def quat_conj(q: np.ndarray) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def _cross3(a: Any, b: Any) -> tuple[float, float, float]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """v rotated by q (body -> world for the project's convention); q of unit norm."""
    return np.array(_qrot(_floats(q), _floats(v)))


def _from_two(a: Any, b: Any) -> tuple[float, float, float, float]:
    c = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    if c < -1.0 + 1e-9:
        perp = _cross3(a, (1.0, 0.0, 0.0))
        if math.sqrt(perp[0] ** 2 + perp[1] ** 2 + perp[2] ** 2) < 1e-6:
            perp = _cross3(a, (0.0, 1.0, 0.0))
        n = math.sqrt(perp[0] ** 2 + perp[1] ** 2 + perp[2] ** 2)
        return (0.0, perp[0] / n, perp[1] / n, perp[2] / n)
    ax = _cross3(a, b)
    w = 1.0 + c
    n = math.sqrt(w * w + ax[0] * ax[0] + ax[1] * ax[1] + ax[2] * ax[2])
    return (w / n, ax[0] / n, ax[1] / n, ax[2] / n)


def quat_from_two_vectors(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Shortest rotation taking unit vector a to unit vector b (a half turn if opposite)."""
    return np.array(_from_two(_floats(a), _floats(b)))


def quat_canonical(q: np.ndarray) -> np.ndarray:
    """q or -q, whichever has w >= 0 (same rotation)."""
    return -q if q[0] < 0 else q


def _qintegrate(q: Any, wx: float, wy: float, wz: float, dt: float) -> tuple[float, float, float, float] | None:
    """q (x) exp(omega dt / 2), normalised; None when the rotation is below 1e-12 rad (q unchanged)."""
    n = math.sqrt(wx * wx + wy * wy + wz * wz)
    if n * dt < 1e-12:
        return None
    s = math.sin(0.5 * n * dt) / n
    o = _qmul(q, (math.cos(0.5 * n * dt), s * wx, s * wy, s * wz))
    m = math.sqrt(o[0] * o[0] + o[1] * o[1] + o[2] * o[2] + o[3] * o[3])
    return (o[0] / m, o[1] / m, o[2] / m, o[3] / m)


def quat_integrate(q: np.ndarray, omega_body: np.ndarray, dt: float) -> np.ndarray:
    """q (x) exp(omega dt / 2): attitude propagated by body rates over dt."""
    wx, wy, wz = _floats(omega_body)
    out = _qintegrate(_floats(q), wx, wy, wz, dt)
    return q if out is None else np.array(out)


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

    def update(self, q: Any, q_sp: Any, dt_s: float, yaw_rate_ff: float = 0.0) -> np.ndarray:
        return np.array(self.update_floats(_floats(q), _floats(q_sp), dt_s, yaw_rate_ff))

    def update_floats(self, qa: tuple[float, ...], qb: tuple[float, ...], dt_s: float,
                      yaw_rate_ff: float = 0.0) -> tuple[float, float, float]:
        """:meth:`update` on tuples of floats, the rate setpoint as a tuple (the per-tick core)."""
        st, g = self.status, self.gains
        # (a0 a0 + a1 a1 + ...: the sum in the order sum() took it)
        na = math.sqrt(qa[0] * qa[0] + qa[1] * qa[1] + qa[2] * qa[2] + qa[3] * qa[3]) if len(qa) == 4 else 0.0
        nb = math.sqrt(qb[0] * qb[0] + qb[1] * qb[1] + qb[2] * qb[2] + qb[3] * qb[3]) if len(qb) == 4 else 0.0
        if not (math.isfinite(na) and math.isfinite(nb) and math.isfinite(yaw_rate_ff) and na > 0 and nb > 0):
            st.invalid_input = True
            st.invalid_count += 1
            return st.rate_sp
        st.invalid_input = False
        qa = (qa[0] / na, qa[1] / na, qa[2] / na, qa[3] / na)
        qd = (qb[0] / nb, qb[1] / nb, qb[2] / nb, qb[3] / nb)
        e_z = _qrot(qa, (0.0, 0.0, 1.0))
        e_z_d = _qrot(qd, (0.0, 0.0, 1.0))
        # tilt priority: first the rotation that only aligns the thrust axes ...
        qd_red = _qmul(_from_two(e_z, e_z_d), qa)
        # ... then the yaw about it, weighted
        m = _qmul((qd_red[0], -qd_red[1], -qd_red[2], -qd_red[3]), qd)
        if m[0] < 0:
            m = (-m[0], -m[1], -m[2], -m[3])
        wz = min(max(m[0], -1.0), 1.0)
        zz = min(max(m[3], -1.0), 1.0)
        qd = _qmul(qd_red, (math.cos(g.yaw_weight * math.acos(wz)), 0.0, 0.0, math.sin(g.yaw_weight * math.asin(zz))))
        qe = _qmul((qa[0], -qa[1], -qa[2], -qa[3]), qd)
        sgn = -2.0 if qe[0] < 0 else 2.0
        err = (sgn * qe[1], sgn * qe[2], sgn * qe[3])
        kp, lim = g.kp, g.max_rate_rad_s
        r0, r1, r2 = kp[0] * err[0], kp[1] * err[1], kp[2] * err[2]
        # yaw-rate feed-forward about the world Z axis, expressed in the body frame
        if yaw_rate_ff != 0.0:
            zb = _qrot((qa[0], -qa[1], -qa[2], -qa[3]), (0.0, 0.0, 1.0))
            r0, r1, r2 = r0 + zb[0] * yaw_rate_ff, r1 + zb[1] * yaw_rate_ff, r2 + zb[2] * yaw_rate_ff
        r = (min(max(r0, -lim[0]), lim[0]), min(max(r1, -lim[1]), lim[1]), min(max(r2, -lim[2]), lim[2]))
        st.rate_sp = r
        st.error = err
        return r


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
        self._i = [0.0, 0.0, 0.0]
        self._last_rate: tuple[float, ...] | None = None
        self.status = RateStatus()
        # (gains, per axis (kp, ki, kd, ff, integral limit / ki)): made once per gains object
        self._per_axis: tuple[RateGains, tuple[tuple[float, float, float, float, float], ...]] | None = None

    def update(self, rate: Any, rate_sp: Any, dt_s: float,
               saturated_pos: Any = (False, False, False), saturated_neg: Any = (False, False, False)) -> np.ndarray:
        w = _floats(rate)
        sp = _floats(rate_sp)
        if len(w) != 3 or len(sp) != 3:
            raise ValueError(f"rate and rate_sp must have 3 values, got {len(w)} and {len(sp)}")
        return np.array(self.update_floats(w, sp, dt_s, saturated_pos, saturated_neg))

    def update_floats(self, w: tuple[float, ...], sp: tuple[float, ...], dt_s: float,
                      saturated_pos: Any = (False, False, False),
                      saturated_neg: Any = (False, False, False)) -> tuple[float, float, float]:
        """:meth:`update` on two 3-tuples of floats, the demand as a tuple (the per-tick core)."""
        g, st = self.gains, self.status
        w0, w1, w2 = w
        s0, s1, s2 = sp
        if not (math.isfinite(w0) and math.isfinite(w1) and math.isfinite(w2)
                and math.isfinite(s0) and math.isfinite(s1) and math.isfinite(s2)):
            st.invalid_input = True
            st.invalid_count += 1
            return st.output
        st.invalid_input = False
        if not math.isfinite(dt_s) or dt_s < g.dt_min_s or dt_s > g.dt_max_s:
            st.dt_clamped_count += 1
            dt_s = g.dt_min_s if not math.isfinite(dt_s) or dt_s < g.dt_min_s else g.dt_max_s
        last = self._last_rate
        self._last_rate = w
        integ = self._i
        per = self._per_axis
        if per is None or per[0] is not g:
            per = self._per_axis = (g, tuple(zip(g.kp, g.ki, g.kd, g.ff, [lim / ki if ki > 0 else 0.0
                                                                          for lim, ki in zip(g.integral_limit, g.ki)])))
        (kp0, ki0, kd0, ff0, lim0), (kp1, ki1, kd1, ff1, lim1), (kp2, ki2, kd2, ff2, lim2) = per[1]
        # per axis: e = sp - w; the integral moves by e dt unless the allocation is saturated
        # that way, and is clamped; out = kp e + ki integral - kd (w - w_last) / dt + ff sp
        e0, e1, e2 = s0 - w0, s1 - w1, s2 - w2
        d0, d1, d2 = e0 * dt_s, e1 * dt_s, e2 * dt_s
        if (d0 > 0 and saturated_pos[0]) or (d0 < 0 and saturated_neg[0]):
            d0 = 0.0
        if (d1 > 0 and saturated_pos[1]) or (d1 < 0 and saturated_neg[1]):
            d1 = 0.0
        if (d2 > 0 and saturated_pos[2]) or (d2 < 0 and saturated_neg[2]):
            d2 = 0.0
        i0 = integ[0] = min(max(integ[0] + d0, -lim0), lim0)
        i1 = integ[1] = min(max(integ[1] + d1, -lim1), lim1)
        i2 = integ[2] = min(max(integ[2] + d2, -lim2), lim2)
        if last is None:
            a0 = a1 = a2 = 0.0
        else:
            a0, a1, a2 = (w0 - last[0]) / dt_s, (w1 - last[1]) / dt_s, (w2 - last[2]) / dt_s
        out = (kp0 * e0 + ki0 * i0 - kd0 * a0 + ff0 * s0, kp1 * e1 + ki1 * i1 - kd1 * a1 + ff1 * s1,
               kp2 * e2 + ki2 * i2 - kd2 * a2 + ff2 * s2)
        st.output = out
        st.integral = (i0, i1, i2)
        st.error = (e0, e1, e2)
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
        w0, b, _ = self._lookup(wing_angle_rad, omega_z_rad_s, self._stack_w0b, 4)  # type: ignore[attr-defined]
        return w0, b

    # The per-tick lookups work on precomputed stacks (one bilinear blend of 20 numbers
    # instead of two of 4 and 16) and Python lists for the bracketing (bisect instead of
    # np.searchsorted); test_control_speed.py checks them against the formulas above.
    def __post_init__(self) -> None:
        w0 = np.asarray(self.w0, float)
        b = np.asarray(self.b, float)
        c0 = w0 - np.einsum("...ij,j->...i", b, np.asarray(self.u_ref, float))
        flat = b.reshape(*b.shape[:2], 16)
        object.__setattr__(self, "_stack_w0b", np.concatenate([w0, flat], axis=-1))
        object.__setattr__(self, "_stack_c0b", np.concatenate([c0, flat], axis=-1))
        object.__setattr__(self, "_theta_list", [float(v) for v in self.wing_angles_rad])
        object.__setattr__(self, "_omega_list", [float(v) for v in self.omegas_rad_s])
        object.__setattr__(self, "_signed", float(self.omegas_rad_s[0]) < 0.0)

    def cell(self, wing_angle_rad: float, omega_z_rad_s: float) -> tuple[int, float, int, float]:
        """(theta index, fraction, omega index, fraction) of the bilinear lookup (as :meth:`at`)."""
        ti, tf = _bracket_list(self._theta_list, wing_angle_rad)  # type: ignore[attr-defined]
        oi, of = _bracket_list(self._omega_list,  # type: ignore[attr-defined]
                               omega_z_rad_s if self._signed else abs(omega_z_rad_s))  # type: ignore[attr-defined]
        return ti, tf, oi, of

    def _lookup(self, wing_angle_rad: float, omega_z_rad_s: float, stack: np.ndarray, _n: int
                ) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
        ti, tf, oi, of = self.cell(wing_angle_rad, omega_z_rad_s)
        v = blend_cell(stack, ti, tf, oi, of)
        return v[:4], v[4:].reshape(4, 4), (ti, oi)

    def affine_at(self, wing_angle_rad: float, omega_z_rad_s: float) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
        """(c0 (4,), B (4, 4), cell): the wrench as c0 + B u (c0 = w0 - B u_ref), bilinearly
        interpolated, and the (theta, omega) cell it came from."""
        return self._lookup(wing_angle_rad, omega_z_rad_s, self._stack_c0b, 4)  # type: ignore[attr-defined]

    def corner_matrices(self, cell: tuple[int, int]) -> list[np.ndarray]:
        """The four B of a cell's corners (the interpolated B is a convex combination of them)."""
        ti, oi = cell
        return [self.b[ti, oi], self.b[ti + 1, oi], self.b[ti, oi + 1], self.b[ti + 1, oi + 1]]


def lu_solve(b: np.ndarray, target: np.ndarray) -> np.ndarray:
    """``np.linalg.solve(b, target)`` for float64 (..., 4, 4) and (..., 4): the LAPACK gufunc it
    calls (``_umath_linalg.solve1``, dgesv per matrix) without its checks and error state
    (~4 us of a 5 us call). A singular matrix gives non-finite values there (and numpy's
    "invalid value" RuntimeWarning); then ``np.linalg.solve`` itself runs, and raises
    ``LinAlgError`` as before. The allocators call it on certified full-rank cells only."""
    x = None if _solve1 is None else _solve1(b, target, signature="dd->d")
    if x is None or not all(map(math.isfinite, x.ravel().tolist())):  # (np.isfinite(x).all(): 2.5x the time)
        return np.linalg.solve(b, target[..., None])[..., 0] if target.ndim > 1 else np.linalg.solve(b, target)
    return x


def lstsq_solve(a: np.ndarray, rhs: np.ndarray, rcond: float) -> list[float]:
    """``np.linalg.lstsq(a, rhs, rcond=rcond)[0].tolist()`` for float64 (m, n) and (m,), m >= 1:
    the LAPACK gufunc it calls (``_umath_linalg.lstsq``, dgelsd) without its checks, error state
    and output copies (~40 % of the call). Where dgelsd fails (numpy's "invalid value"
    RuntimeWarning, non-finite values) ``np.linalg.lstsq`` itself runs, and raises
    ``LinAlgError`` as before."""
    if _lstsq is not None:
        x = _lstsq(a, rhs[:, None], rcond, signature="ddd->ddid")[0][:, 0].tolist()
        if all(map(math.isfinite, x)):
            return x
    return np.linalg.lstsq(a, rhs, rcond=rcond)[0].tolist()


def blend_cell(stack: np.ndarray, ti: int, tf: float, oi: int, of: float) -> np.ndarray:
    """Bilinear blend of ``stack[ti:ti+2, oi:oi+2]`` (last axis kept)."""
    lo = stack[ti, oi] * (1 - of) + stack[ti, oi + 1] * of
    hi = stack[ti + 1, oi] * (1 - of) + stack[ti + 1, oi + 1] * of
    return lo * (1 - tf) + hi * tf


def _bracket(grid: np.ndarray, v: float) -> tuple[int, float]:
    v = min(max(v, float(grid[0])), float(grid[-1]))
    i = min(max(int(np.searchsorted(grid, v)) - 1, 0), len(grid) - 2)
    return i, (v - grid[i]) / (grid[i + 1] - grid[i])


def _bracket_list(grid: list[float], v: float) -> tuple[int, float]:
    """As :func:`_bracket` on a list (bisect_left is np.searchsorted's default side)."""
    v = min(max(v, grid[0]), grid[-1])
    i = min(max(bisect_left(grid, v) - 1, 0), len(grid) - 2)
    return i, (v - grid[i]) / (grid[i + 1] - grid[i])


def certified_full_rank(corners: list[np.ndarray], row_weights_sqrt: np.ndarray, rcond: float = 1e-6,
                        margin: float = 10.0, depth: int = 3) -> bool:
    """Whether every multilinear interpolation B of ``corners`` (2, 4 or 8 matrices, the
    corners of a cell in index order: bit j of the index is the cell's axis j) has, weighted
    (A = diag(w) B), its smallest singular value above ``margin * rcond`` times its largest.

    Weyl's inequality on a box: A is a convex combination of the corner matrices A_c, so with
    A_m their mean (the value at the box's centre) sigma_min(A) >= sigma_min(A_m) - max_c
    ||A_c - A_m||_F, and sigma_max(A) <= max_c ||A_c||_F. Where that does not settle it the box
    is halved along every axis (its sub-corners interpolated) down to ``depth`` times. Where it
    holds, ``lstsq(A, ., rcond)`` truncates nothing and equals the square system's solution,
    which :class:`ControlAllocator` then solves by LU (``np.linalg.solve``, a third of the cost).
    """
    a = row_weights_sqrt[None, :, None] * np.asarray(corners, float)
    k = int(round(math.log2(len(a))))
    if len(a) != 2 ** k:
        raise ValueError(f"corners: 2, 4 or 8 matrices, got {len(a)}")
    thresh = margin * rcond * float(np.max(np.linalg.norm(a, axis=(1, 2))))
    # index i = sum_j bit_j 2^j: numpy's C order has the last axis fastest, so reverse the axes
    grid = np.transpose(a.reshape((2,) * k + (4, 4)), tuple(reversed(range(k))) + (k, k + 1))
    return _certify_box(grid, k, thresh, depth)


def _certify_box(grid: np.ndarray, k: int, thresh: float, depth: int) -> bool:
    corners = grid.reshape(-1, 4, 4)
    mid = corners.mean(axis=0)
    smin = float(np.linalg.svd(mid, compute_uv=False)[-1])
    spread = float(np.max(np.linalg.norm(corners - mid, axis=(1, 2))))
    if smin - spread > thresh:
        return True
    if depth == 0 or smin <= thresh:
        return False
    fine = grid
    for j in range(k):  # insert the midpoints along axis j: 2 -> 3 points
        lo = np.take(fine, [0], axis=j)
        hi = np.take(fine, [1], axis=j)
        fine = np.concatenate([lo, 0.5 * (lo + hi), hi], axis=j)
    for bits in range(2 ** k):
        sl = tuple(slice((bits >> j) & 1, ((bits >> j) & 1) + 2) for j in range(k))
        if not _certify_box(fine[sl], k, thresh, depth - 1):
            return False
    return True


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

    def __post_init__(self) -> None:
        f = self.flap_limit_rad
        self._lo = (0.0, 0.0, -f, -f)
        self._hi = (1.0, 1.0, f, f)
        self._lo_a = np.array(self._lo)
        self._hi_a = np.array(self._hi)
        self._sw = np.sqrt(np.array(self.weights.weights))
        self._certified: dict[Any, bool] = {}
        # every cell now (a few ms a table), not at its first visit in flight
        t = self.table
        for ti in range(len(t.wing_angles_rad) - 1):
            for oi in range(len(t.omegas_rad_s) - 1):
                self.is_certified((ti, oi), lambda: t.corner_matrices((ti, oi)))

    def reset(self) -> None:
        self.status = AllocationStatus()

    def is_certified(self, key: Any, corners: Any) -> bool:
        """Cached :func:`certified_full_rank` of a cell (``corners``: a callable giving its corner matrices)."""
        ok = self._certified.get(key)
        if ok is None:
            ok = self._certified[key] = certified_full_rank(corners(), self._sw)
        return ok

    def update(self, demand: Any, wing_angle_rad: float, omega_z_rad_s: float,
               affine: tuple[np.ndarray, np.ndarray, bool] | None = None) -> np.ndarray:
        """Commands (4,) for ``demand``; ``affine`` = (c0, B, certified) instead of the table's
        (a blend of several tables, :class:`~thor_control.ft_b.SpeedScheduledAllocation`)."""
        st = self.status
        d = _floats(demand)
        if len(d) != 4:
            raise ValueError(f"demand must have 4 values, got {len(d)}")
        if not (all(map(math.isfinite, d)) and math.isfinite(wing_angle_rad) and math.isfinite(omega_z_rad_s)):
            st.invalid_input = True
            st.invalid_count += 1
            return np.array(st.command)
        st.invalid_input = False
        if affine is None:
            table = self.table
            c0, b, cell = table.affine_at(wing_angle_rad, omega_z_rad_s)
            certified = self.is_certified(cell, lambda: table.corner_matrices(cell))
        else:
            c0, b, certified = affine
        return self._solve(d, c0, b, certified)

    def _solve(self, d: tuple[float, ...], c0: np.ndarray, b: np.ndarray, certified: bool,
               target: np.ndarray | None = None, first: np.ndarray | None = None) -> np.ndarray:
        """Weighted least squares with box limits: solve, clip the actuators past a limit, fix
        them and solve again for the others (at most 4 passes). A first pass with all four
        free on a certified cell is the square system's LU solution (= lstsq there).

        ``target`` (= d - c0) and ``first`` (its LU solution, certified cells only) when the
        caller has them already (:class:`~thor_control.ft_b.SpeedScheduledAllocation` solves
        its speeds in one call)."""
        lo, hi, sw = self._lo, self._hi, self._sw
        if target is None:
            target = np.array(d) - c0
        u = [0.0, 0.0, 0.0, 0.0]
        u_a = None
        free = [True, True, True, True]
        for n_pass in range(4):
            if n_pass == 0 and certified:
                sol_a = lu_solve(b, target) if first is None else first
                sol = sol_a.tolist()
                s0, s1, s2, s3 = sol
                if lo[0] <= s0 <= hi[0] and lo[1] <= s1 <= hi[1] and lo[2] <= s2 <= hi[2] and lo[3] <= s3 <= hi[3]:
                    u, u_a = sol, sol_a  # inside the limits: done in one pass
                    break
                idx = [0, 1, 2, 3]
            else:
                idx = [i for i in range(4) if free[i]]
                if len(idx) == 4:
                    sol = lstsq_solve(sw[:, None] * b, sw * target, 1e-6)
                else:
                    fixed = [i for i in range(4) if not free[i]]
                    rhs = target - b[:, fixed] @ np.array([u[i] for i in fixed])
                    sol = lstsq_solve(sw[:, None] * b[:, idx], sw * rhs, 1e-6)
            over = []
            for i, v in zip(idx, sol):
                if v < lo[i]:
                    over.append(i)
                    v = lo[i]
                elif v > hi[i]:
                    over.append(i)
                    v = hi[i]
                u[i] = v
            if not over:
                break
            for i in over:
                free[i] = False
            if not any(free):
                break
        if u_a is None:
            u_a = np.array(u)
        self._set_status(d, u, (c0 + b @ u_a).tolist())
        return u_a

    def _set_status(self, d: tuple[float, ...], u: list[float], achieved: list[float]) -> None:
        """The command, the wrench it achieves (c0 + B u) and the saturation flags of it."""
        st = self.status
        st.command = (u[0], u[1], u[2], u[3])
        st.achieved = a = (achieved[0], achieved[1], achieved[2], achieved[3])
        # m = d - achieved against tol = 1e-6 + 1e-3 |d|, per axis
        m0, m1, m2, m3 = d[0] - a[0], d[1] - a[1], d[2] - a[2], d[3] - a[3]
        t0, t1, t2, t3 = (1e-6 + 1e-3 * abs(d[0]), 1e-6 + 1e-3 * abs(d[1]), 1e-6 + 1e-3 * abs(d[2]),
                          1e-6 + 1e-3 * abs(d[3]))
        st.saturated_pos = (m0 > t0, m1 > t1, m2 > t2, m3 > t3)
        st.saturated_neg = (m0 < -t0, m1 < -t1, m2 < -t2, m3 < -t3)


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
