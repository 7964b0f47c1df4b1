"""Cruise (Sec. 3.5): airspeed / altitude / course hold of the transformed THOR-Mini.

Wings at pi/2: body z is the forward (roll) axis, body x the starboard wing, body y = z x x
points down. The law is the FT-a cascade (:mod:`thor_control.ft_a`) with a wanted attitude
built from the flight-path loops:

* course chi (ENU, rad) -> bank: phi = k_chi V/g wrap(chi_sp - chi) (+ the orbit's
  V^2/(g R)), clamped;
* altitude -> pitch of the forward axis: PI on the height error minus climb-rate damping,
  clamped (the integral finds the trim angle of attack);
* airspeed -> thrust along body z: PI, added to the weight component.

:class:`~thor_control.ft_a.ControlAllocator` then uses the model's effectiveness at the
cruise wing angle and airspeed: common flaps roll (about body z), opposite flaps are the
elevator (about body x: the two wings' normals are opposite, so an aircraft "elevator"
is opposite deflections here), and differential thrust yaws (about body y) — the paper's
"differential thrust for yaw control" (Sec. 3.5). ``orbit_center_m`` turns the course loop
into an orbit of ``orbit_radius_m``.
"""
from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from thor_dynamics.model import initial_state
from thor_dynamics.params import VehicleParams

from .azimuth import wrap_angle
from .ft_a import (AttitudeController, AttitudeGains, AllocationWeights, ControlAllocator, EffectivenessTable,
                   RateController, RateGains, _qintegrate, _qrot)


def _quat_from_columns(x: Any, y: Any, z: Any) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z), w >= 0, of the rotation whose matrix has the columns x, y, z."""
    m00, m10, m20 = x
    m01, m11, m21 = y
    m02, m12, m22 = z
    tr = m00 + m11 + m22
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s]
    else:
        m = ((m00, m01, m02), (m10, m11, m12), (m20, m21, m22))
        d = (m00, m11, m22)
        i = 0 if d[0] >= d[1] and d[0] >= d[2] else (1 if d[1] >= d[2] else 2)  # np.argmax: first maximum
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + m[i][i] - m[j][j] - m[k][k])
        q = [0.0, 0.0, 0.0, 0.0]
        q[0] = (m[k][j] - m[j][k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (m[j][i] + m[i][j]) / s
        q[1 + k] = (m[k][i] + m[i][k]) / s
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    sign = -1.0 if q[0] / n < 0 else 1.0
    return (sign * q[0] / n, sign * q[1] / n, sign * q[2] / n, sign * q[3] / n)


def quat_from_matrix(r: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) with w >= 0 of a rotation matrix (body -> world)."""
    m = np.asarray(r, float)
    return np.array(_quat_from_columns(m[:, 0].tolist(), m[:, 1].tolist(), m[:, 2].tolist()))


def _cruise_attitude(course_rad: float, pitch_rad: float, bank_rad: float) -> tuple[float, float, float, float]:
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    f = (cp * math.cos(course_rad), cp * math.sin(course_rad), sp)
    up = (-sp * f[0], -sp * f[1], 1.0 - sp * f[2])
    n = math.sqrt(up[0] * up[0] + up[1] * up[1] + up[2] * up[2])
    up = (up[0] / n, up[1] / n, up[2] / n)
    right = _cross(f, up)
    cb, sb = math.cos(bank_rad), math.sin(bank_rad)
    y_b = (-(cb * up[0] + sb * right[0]), -(cb * up[1] + sb * right[1]), -(cb * up[2] + sb * right[2]))
    x_b = _cross(y_b, f)
    return _quat_from_columns(x_b, y_b, f)


def _cross(a: Any, b: Any) -> tuple[float, float, float]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def cruise_attitude(course_rad: float, pitch_rad: float, bank_rad: float) -> np.ndarray:
    """Quaternion of the cruise attitude: body z along the course pitched up, banked right by ``bank``.

    course: ENU direction of the forward axis' ground track (0 = east, CCW).
    """
    return np.array(_cruise_attitude(course_rad, pitch_rad, bank_rad))


@dataclass(frozen=True)
class CruiseConfig:
    """Setpoints and gains of :class:`CruiseController` (tuned in simulation, docs/control.md)."""

    airspeed_sp_m_s: float = 8.0
    altitude_sp_m: float = 8.0
    course_sp_rad: float = math.pi / 2
    orbit_center_m: tuple[float, float] | None = None
    orbit_radius_m: float = 25.0
    orbit_gain_per_m: float = 0.1
    k_course: float = 1.5
    max_bank_rad: float = 0.6
    pitch_trim_rad: float = 0.55
    k_alt_rad_per_m: float = 0.08
    ki_alt_rad_per_m_s: float = 0.03
    k_climb_rad_s_per_m: float = 0.08
    max_pitch_rad: float = 1.2
    min_pitch_rad: float = -0.3
    #: Scale the pitch trim by (airspeed_sp / airspeed)^2 (clamped to 0.5..2): the wings' lift
    #: grows as V^2 at a given angle of attack, so the trim angle falls as 1/V^2. Off keeps the
    #: fixed trim of the 8 m/s orbit; on damps the climb after FT-b, which ends faster or
    #: slower than the cruise speed with the nose level.
    speed_scaled_trim: bool = False
    #: Lower bound of the thrust demand, N. The flaps sit in the motors' slipstream: with
    #: the throttle cut (a speed loop braking from 15 m/s) the elevator loses its authority
    #: and the nose drops (seen in simulation after FT-b). 0 keeps the orbit's law.
    min_thrust_n: float = 0.0
    #: Pitch added per m/s above the airspeed setpoint, rad s/m. With the thrust at its
    #: floor the speed can only be shed by drag: more angle of attack (the height gained is
    #: then taken back by the altitude loop). 0 keeps the orbit's law.
    k_overspeed_pitch_rad_s_per_m: float = 0.0
    #: Largest pitch (rad) the altitude integral may add or take (inf: unbounded, the orbit's
    #: law). After FT-b the craft may stay above the setpoint for seconds, and the unbounded
    #: integral then held the nose level while it accelerated past 30 m/s.
    alt_integral_limit_rad: float = math.inf
    k_speed_n_s_per_m: float = 0.6
    ki_speed_n_per_m: float = 0.3
    attitude: AttitudeGains = field(default_factory=lambda: AttitudeGains(kp=(5.0, 5.0, 4.0), yaw_weight=1.0,
                                                                          max_rate_rad_s=(2.0, 2.0, 3.0)))
    # high rate gains and a wide integrator: the tiny inertia (Table A.2 layout) against the
    # wings' aerodynamic moments at the cruise angle of attack, which the zero-alpha
    # effectiveness table does not carry
    rate: RateGains = field(default_factory=lambda: RateGains(kp=(30.0, 30.0, 30.0), ki=(30.0, 30.0, 30.0),
                                                              integral_limit=(200.0, 200.0, 200.0)))
    allocation: AllocationWeights = field(default_factory=lambda: AllocationWeights((1.0, 30.0, 30.0, 30.0)))
    #: Airspeeds (m/s, increasing) of effectiveness tables to interpolate in the measured
    #: speed along body z (:class:`~thor_control.ft_b.SpeedScheduledAllocation`); None: the
    #: one table at ``airspeed_sp_m_s``. The flaps' authority grows as V^2: after FT-b the
    #: craft may fly at 13 m/s, where the one 8 m/s table nearly triples the loop gain.
    scheduled_airspeeds_m_s: tuple[float, ...] | None = None
    #: Ramp of the airspeed setpoint, m/s^2, from the speed at the first update (if above, or
    #: always with ``airspeed_ramp_from_below``)
    #: to ``airspeed_sp_m_s``; None: the setpoint at once (the orbit's law).
    airspeed_ramp_m_s2: float | None = None
    #: With the ramp, start the setpoint at the speed flown also when that is below
    #: ``airspeed_sp_m_s`` (and ramp it up). False: from below the setpoint is at once.
    airspeed_ramp_from_below: bool = False
    #: Level-flight trim past the stall, (airspeeds m/s, body angle of attack rad, thrust N),
    #: from the model (:func:`post_stall_trim`): the pitch trim and the thrust feed-forward are
    #: then looked up at the measured speed instead of ``pitch_trim_rad`` and m g sin(pitch).
    #: None: the fixed trim (the orbit's law).
    trim_schedule: tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]] | None = None
    #: Keep the wing past its stall: the pitch is held at or above the flight-path angle plus
    #: the body angle of attack at which the wing's local angle (Eqs. 30-31, the slipstream of
    #: the thrust demanded) is the section's stall angle plus this margin (a local angle, rad),
    #: and the thrust below the one whose slipstream would bring the local angle of the angle
    #: of attack flown under that (a slipstream re-attaches the flow), at speeds of
    #: the trim schedule (below its first speed there is no level flight past the stall, and
    #: the slipstream keeps the flow attached). None: no floor.
    stall_floor_margin_rad: float | None = None
    #: Thrust per metre below the altitude setpoint, N/m, and per m/s of climb rate, N s/m (the
    #: total-energy share of the thrust: past the stall the craft flies on the back of its
    #: power curve, where pitch alone cannot hold the height; at the stall floor it has none).
    #: 0, 0: the orbit's law (thrust for the speed alone).
    k_height_thrust_n_per_m: float = 0.0
    k_climb_thrust_n_s_per_m: float = 0.0


#: Local angle of attack (rad) at which the NACA 0012 section of the wing model stalls (its
#: lift peaks at 9 deg and drops to a sixth by 10 deg: thor_dynamics.section, the table data).
SECTION_STALL_RAD = math.radians(9.5)


def body_alpha_at_local(p: VehicleParams, local_alpha_rad: float, airspeed_m_s: float, thrust_n: float) -> float:
    """Body angle of attack (rad, air along body z) at which the wings' local angle is ``local_alpha``.

    Eqs. (30)-(31): v_sum^2 = (V cos a)^2 + 2 F_prop / (rho A_prop) with F_prop = thrust / 2
    per motor, tan(local) = V sin a / v_sum, so sin^2 a = k^2 (V^2 + c) / (V^2 (1 + k^2)),
    k = tan(local), c = thrust / (rho A_prop). The slipstream makes it grow with the thrust.
    """
    return _body_alpha(p.environment.air_density_kg_m3, _prop_area_m2(p), local_alpha_rad, airspeed_m_s, thrust_n)


def thrust_at_local(p: VehicleParams, local_alpha_rad: float, airspeed_m_s: float, body_alpha_rad: float) -> float:
    """Total thrust (N) whose slipstream puts the wings' local angle at ``local_alpha`` for the
    body angle ``body_alpha`` (the inverse of :func:`body_alpha_at_local`): more thrust than
    this at that angle re-attaches the flow. 0 when the angle is below it even without thrust."""
    return _thrust_at(p.environment.air_density_kg_m3, _prop_area_m2(p), local_alpha_rad, airspeed_m_s, body_alpha_rad)


def _prop_area_m2(p: VehicleParams) -> float:
    return math.pi * (0.5 * p.geometry.propeller_diameter_m) ** 2


# (the two on the air density and the disc area: the cruise law's tick takes them once)
def _body_alpha(rho: float, a_prop: float, local_alpha_rad: float, airspeed_m_s: float, thrust_n: float) -> float:
    c = max(thrust_n, 0.0) / (rho * a_prop)
    v2 = max(airspeed_m_s, 0.5) ** 2
    k = math.tan(local_alpha_rad)
    return math.asin(min(1.0, math.sqrt(k * k * (v2 + c) / (v2 * (1.0 + k * k)))))


def _thrust_at(rho: float, a_prop: float, local_alpha_rad: float, airspeed_m_s: float, body_alpha_rad: float) -> float:
    v2 = max(airspeed_m_s, 0.5) ** 2
    k = math.tan(local_alpha_rad)
    s2 = math.sin(max(body_alpha_rad, 0.0)) ** 2
    c = v2 * (1.0 + k * k) * s2 / (k * k) - v2
    return max(c, 0.0) * rho * a_prop


def interp(x: float, xp: Any, fp: Any) -> float:
    """``float(np.interp(x, xp, fp))`` for a float ``x`` and increasing sequences of floats (2 or
    more), by numpy's own steps (``arr_interp``: the last xp[j] <= x, fp[j] on a grid point,
    else slope (x - xp[j]) + fp[j], the other end if that is NaN), without its array
    conversions (~3 us a call)."""
    n = len(xp)
    if n < 2 or x != x:
        return float(np.interp(x, xp, fp))
    if x > xp[n - 1]:
        return float(fp[n - 1])
    if x < xp[0]:
        return float(fp[0])
    j = bisect_right(xp, x) - 1
    if j == n - 1 or xp[j] == x:
        return float(fp[j])
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    r = slope * (x - xp[j]) + fp[j]
    if r != r:
        r = slope * (x - xp[j + 1]) + fp[j + 1]
        if r != r and fp[j] == fp[j + 1]:
            r = fp[j]
    return float(r)


def post_stall_trim(p: VehicleParams, airspeeds_m_s: Any = (6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0, 13.0, 14.0, 15.0)
                    ) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    """Level, straight flight past the stall at each airspeed, from the model's own wrench
    (:func:`thor_dynamics.model.wrench`): (airspeeds m/s, body angle of attack rad, total thrust N)
    at which the forces along and across the flight path balance (flaps at 0, both throttles equal).

    The wing model has two level-flight branches at 8 m/s: attached flow (angle ~0.12 rad), where
    the thrust floor the flaps need exceeds the drag (the craft accelerates to ~12 m/s), and past
    the stall (~0.57 rad, thrust about the weight), where the cruise law flies (docs/control.md).
    """
    key = (p.digest(), tuple(float(v) for v in airspeeds_m_s))
    if key in _TRIM_CACHE:
        return _TRIM_CACHE[key]
    from scipy.optimize import fsolve

    from thor_dynamics.model import motor_thrust, rotation_matrix, wrench

    m, g = p.rigid_body.mass_kg, p.environment.gravity_m_s2
    wing = p.actuators.cruise_wing_angle_rad

    def residual(v: float, a: float, u: float) -> np.ndarray:
        x = initial_state(p, position=(0.0, 0.0, 8.0))
        x[3:6] = [v, 0.0, 0.0]
        x[6:10] = cruise_attitude(0.0, a, 0.0)
        x[10:13] = 0.0
        x[13:15] = wing
        w = wrench(list(x), [u, u, 0.0, 0.0, wing, wing], p)
        f = np.array(rotation_matrix(x[6:10]), float) @ np.array([float(c) for c in w.force_body])
        return np.array([f[0], f[2] - m * g])

    speeds, alphas, thrusts = [], [], []
    guess = np.array([0.75, 0.4])
    for v in airspeeds_m_s:
        sol, _, ier, _ = fsolve(lambda z: residual(float(v), z[0], z[1]), guess, full_output=True)
        stall = body_alpha_at_local(p, SECTION_STALL_RAD, float(v), 2.0 * float(motor_thrust(sol[1], v, p, True)))
        if ier != 1 or not (0.0 < sol[1] <= 1.0) or sol[0] <= stall:
            raise ValueError(f"post_stall_trim: no level flight past the stall at {v} m/s (got angle {sol[0]:.3f} "
                             f"rad, throttle {sol[1]:.3f}, stall at {stall:.3f} rad)")
        speeds.append(float(v))
        alphas.append(float(sol[0]))
        thrusts.append(2.0 * float(motor_thrust(float(sol[1]), float(v) * math.cos(float(sol[0])), p, True)))
        guess = sol
    _TRIM_CACHE[key] = (tuple(speeds), tuple(alphas), tuple(thrusts))
    return _TRIM_CACHE[key]


_TRIM_CACHE: dict[Any, tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]] = {}


def cruise_effectiveness_table(p: VehicleParams, airspeed_m_s: float) -> EffectivenessTable:
    """The cruise law's one-speed effectiveness table: the cruise wing angle +- 0.05 rad, roll
    rates -3, 0, 3 rad/s, the air along body z at ``airspeed_m_s``."""
    wing = p.actuators.cruise_wing_angle_rad
    return EffectivenessTable.build(p, wing_angles_rad=[wing - 0.05, wing + 0.05], omegas_rad_s=[-3.0, 0.0, 3.0],
                                    airspeed_m_s=airspeed_m_s)


@dataclass
class CruiseStatus:
    airspeed_m_s: float = 0.0
    course_rad: float = 0.0
    course_sp_rad: float = 0.0
    bank_sp_rad: float = 0.0
    pitch_sp_rad: float = 0.0
    thrust_n: float = 0.0
    stall_floor_rad: float = 0.0


class CruiseController:
    """Cruise :class:`~thor_dynamics.scenarios.Controller` (mode ``CRUISE``) for the THOR-Mini.

    Uses mocap pose (position, attitude; velocity by filtered differences) and the gyro.
    """

    mode = "CRUISE"

    def __init__(self, p: VehicleParams, config: CruiseConfig | None = None,
                 table: EffectivenessTable | None = None, scheduled_allocation: Any = None) -> None:
        if not p.actuators.has_collective_servo:
            raise ValueError(f"{p.name}: cruise needs the transformed wings (THOR-Mini)")
        self.p = p
        self.config = CruiseConfig() if config is None else config
        c = self.config
        wing = p.actuators.cruise_wing_angle_rad
        self.table = cruise_effectiveness_table(p, c.airspeed_sp_m_s) if table is None else table
        self.attitude = AttitudeController(c.attitude)
        self.rates = RateController(c.rate)
        self.allocator = ControlAllocator(self.table, p.actuators.flap_limit_rad, c.allocation)
        self.scheduled: Any = None
        if c.scheduled_airspeeds_m_s is not None:
            from .ft_b import SpeedScheduledAllocation

            self.scheduled = (SpeedScheduledAllocation(p, c.scheduled_airspeeds_m_s, c.allocation)
                              if scheduled_allocation is None else scheduled_allocation)
        self.status = CruiseStatus()
        self._pose_ns: int | None = None
        # the estimates on floats (the per-tick filter: the same products and sums as on (3,) arrays)
        self._q: tuple[float, ...] | None = None
        self._pos: tuple[float, float, float] | None = None
        self._vel = (0.0, 0.0, 0.0)
        # the velocity is unknown until two poses have been seen (or prime() gives it): a cold
        # start in cruise moves at the cruise speed, and a filter started from rest told the
        # speed loop it was 8 m/s too slow for its first 0.3 s
        self._vel_known = False
        self._i_alt = 0.0
        self._i_speed = 0.0
        self._v_sp: float | None = None
        self._wing = wing
        self._inertia = np.array(p.rigid_body.inertia_kg_m2, float).tolist()
        self._thrust_prev = p.rigid_body.mass_kg * p.environment.gravity_m_s2 * math.sin(self.config.pitch_trim_rad)
        self._rho, self._a_prop = p.environment.air_density_kg_m3, _prop_area_m2(p)

    def prime(self, position_m: Any, velocity_world_m_s: Any, pose_stamp_ns: int, quaternion_wxyz: Any) -> None:
        """Start from another controller's estimates (the FT-b -> cruise hand-over).

        Parameters
        ----------
        position_m, velocity_world_m_s : (3,) world ENU, m and m/s.
        pose_stamp_ns : stamp of the mocap pose that gave them, ns.
        quaternion_wxyz : (4,) that pose's attitude, body -> world.
        """
        pos = np.asarray(position_m, float).reshape(3)
        vel = np.asarray(velocity_world_m_s, float).reshape(3)
        q = np.asarray(quaternion_wxyz, float).reshape(4)
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel)) and np.all(np.isfinite(q))):
            raise ValueError("prime: position, velocity and quaternion must be finite")
        px, py, pz = pos.tolist()
        vx, vy, vz = vel.tolist()
        self._pos, self._vel, self._q, self._pose_ns = (px, py, pz), (vx, vy, vz), tuple(q.tolist()), int(pose_stamp_ns)
        self._vel_known = True

    def update(self, t: float, sensors: Any, dt_s: float) -> np.ndarray:
        c, st, p = self.config, self.status, self.p
        dt = min(max(dt_s, 1e-4), 0.05) if math.isfinite(dt_s) else 0.004
        imu, pose = sensors.imu, sensors.pose
        if imu is None:
            gyro: tuple[float, float, float] = (0.0, 0.0, 0.0)
        else:
            g0, g1, g2 = imu.gyro_rad_s
            gyro = (float(g0), float(g1), float(g2))
        if pose is not None and pose.stamp_ns != self._pose_ns:
            p0, p1, p2 = pose.position_m
            pos = (float(p0), float(p1), float(p2))
            if self._pos is not None and self._pose_ns is not None:
                dtp = (pose.stamp_ns - self._pose_ns) * 1e-9
                if dtp > 0:
                    (ox, oy, oz), (wx, wy, wz) = self._pos, self._vel
                    if self._vel_known:
                        a = dtp / (0.08 + dtp)
                        self._vel = (wx + a * ((pos[0] - ox) / dtp - wx), wy + a * ((pos[1] - oy) / dtp - wy),
                                     wz + a * ((pos[2] - oz) / dtp - wz))
                    else:
                        # the filter starts at the first difference (~0.09 m/s of mocap noise), not at rest
                        self._vel = ((pos[0] - ox) / dtp, (pos[1] - oy) / dtp, (pos[2] - oz) / dtp)
                        self._vel_known = True
            self._pos, self._pose_ns = pos, pose.stamp_ns
            self._q = tuple(map(float, pose.quaternion_wxyz))
        if self._q is None or self._pos is None or self._pose_ns is None or not self._vel_known:
            return np.array([0.5, 0.5, 0.0, 0.0, self._wing, self._wing])
        q0 = self._q
        qi = _qintegrate(q0, gyro[0], gyro[1], gyro[2], max(0.0, t - self._pose_ns * 1e-9))
        q = q0 if qi is None else qi
        vx, vy, vz = self._vel
        px, py, pz = self._pos
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
        course = math.atan2(vy, vx) if math.hypot(vx, vy) > 1.0 else c.course_sp_rad
        # course / orbit -> bank
        ff = 0.0
        chi_sp = c.course_sp_rad
        if c.orbit_center_m is not None:
            rx, ry = px - c.orbit_center_m[0], py - c.orbit_center_m[1]
            chi_sp = math.atan2(ry, rx) + math.pi / 2 + math.atan(c.orbit_gain_per_m * (math.hypot(rx, ry) - c.orbit_radius_m))
            ff = -math.atan(speed * speed / (p.environment.gravity_m_s2 * c.orbit_radius_m))  # counter-clockwise: bank left
        g = p.environment.gravity_m_s2
        bank = -c.k_course * max(speed, 1.0) / g * wrap_angle(chi_sp - course) + ff
        bank = min(max(bank, -c.max_bank_rad), c.max_bank_rad)
        # altitude -> pitch (PI, climb-rate damping)
        e_h = c.altitude_sp_m - pz
        v_sp = c.airspeed_sp_m_s
        if c.airspeed_ramp_m_s2 is not None:
            # the setpoint starts at the speed flown (if faster, or always with the ramp from below)
            # and ramps to airspeed_sp_m_s
            if self._v_sp is None:
                self._v_sp = speed if c.airspeed_ramp_from_below else max(speed, c.airspeed_sp_m_s)
            step = c.airspeed_ramp_m_s2 * dt
            self._v_sp += min(max(c.airspeed_sp_m_s - self._v_sp, -step), step)
            v_sp = self._v_sp
        # in a bank the wings' lift tilts away from the vertical: more pitch by 1/cos(bank) - 1
        trim = c.pitch_trim_rad
        trim_thrust = None
        sched = c.trim_schedule
        if sched is not None:
            trim = interp(speed, sched[0], sched[1])
            trim_thrust = interp(speed, sched[0], sched[2])
        if c.speed_scaled_trim:
            trim *= min(max((c.airspeed_sp_m_s / max(speed, 1e-3)) ** 2, 0.5), 2.0)
        bank_comp = trim * (1.0 / math.cos(bank) - 1.0)
        pitch_raw = trim + bank_comp + c.k_overspeed_pitch_rad_s_per_m * max(0.0, speed - v_sp) + c.k_alt_rad_per_m * e_h + c.ki_alt_rad_per_m_s * self._i_alt - c.k_climb_rad_s_per_m * vz
        lo_pitch = c.min_pitch_rad
        margin = c.stall_floor_margin_rad
        floor_active = margin is not None and sched is not None and speed >= sched[0][0]
        gamma = 0.0
        if floor_active:
            assert margin is not None
            # past the stall, always: the flight-path angle plus the stall angle of the
            # slipstreamed wing (Eqs. 30-31) at the thrust demanded last, plus a margin
            gamma = math.atan2(vz, max(math.hypot(vx, vy), 1e-3))
            stall = _body_alpha(self._rho, self._a_prop, SECTION_STALL_RAD + margin, speed, self._thrust_prev)
            lo_pitch = max(lo_pitch, gamma + stall)
            st.stall_floor_rad = lo_pitch
        pitch = min(max(pitch_raw, lo_pitch), c.max_pitch_rad)
        if pitch == pitch_raw:
            self._i_alt += e_h * dt
            if c.ki_alt_rad_per_m_s > 0:
                lim = c.alt_integral_limit_rad / c.ki_alt_rad_per_m_s
                self._i_alt = min(max(self._i_alt, -lim), lim)
        q_sp = _cruise_attitude(course, pitch, bank)  # forward axis on the ground track; the bank turns it
        rate_sp = self.attitude.update_floats(q, q_sp, dt)
        al = self.allocator.status if self.scheduled is None else self.scheduled
        sat_pos, sat_neg = al.saturated_pos, al.saturated_neg
        acc0, acc1, acc2 = self.rates.update_floats(gyro, rate_sp, dt, sat_pos[1:], sat_neg[1:])
        i0, i1, i2 = self._inertia
        torque = (i0[0] * acc0 + i0[1] * acc1 + i0[2] * acc2, i1[0] * acc0 + i1[1] * acc1 + i1[2] * acc2,
                  i2[0] * acc0 + i2[1] * acc1 + i2[2] * acc2)
        e_v = v_sp - speed
        ff = p.rigid_body.mass_kg * g * math.sin(pitch) if trim_thrust is None else trim_thrust
        thrust = (ff + c.k_speed_n_s_per_m * e_v + c.ki_speed_n_per_m * self._i_speed
                  + c.k_height_thrust_n_per_m * e_h - c.k_climb_thrust_n_s_per_m * vz)
        nose = _qrot(q, (0.0, 0.0, 1.0))
        if floor_active:
            # nor a slipstream that re-attaches the flow at the angle of attack flown now
            alpha = math.asin(max(-1.0, min(1.0, nose[2]))) - gamma
            thrust = min(thrust, max(_thrust_at(self._rho, self._a_prop, SECTION_STALL_RAD + (margin or 0.0), speed,
                                                alpha), c.min_thrust_n))
        clamped = thrust < c.min_thrust_n
        thrust = max(thrust, c.min_thrust_n)
        self._thrust_prev = thrust
        if not (sat_pos[0] and e_v > 0) and not ((sat_neg[0] or clamped) and e_v < 0):
            self._i_speed += e_v * dt
        if self.scheduled is None:
            u4 = self.allocator.update((thrust, *torque), self._wing, gyro[2]).tolist()
        else:
            along = vx * nose[0] + vy * nose[1] + vz * nose[2]
            u4 = self.scheduled.update_floats((thrust, *torque), self._wing, gyro[2], along)
        st.airspeed_m_s, st.course_rad, st.course_sp_rad = speed, course, chi_sp
        st.bank_sp_rad, st.pitch_sp_rad, st.thrust_n = bank, pitch, thrust
        return np.array([u4[0], u4[1], u4[2], u4[3], self._wing, self._wing])


def cruise_initial_state(p: VehicleParams, airspeed_m_s: float = 8.0, altitude_m: float = 8.0,
                         course_rad: float = math.pi / 2, pitch_rad: float = 0.55) -> np.ndarray:
    """Wings at pi/2, flying along ``course`` at ``airspeed`` (no wind), body z pitched up by ``pitch``."""
    x = initial_state(p, position=(0.0, 0.0, altitude_m))
    x[3:6] = [airspeed_m_s * math.cos(course_rad), airspeed_m_s * math.sin(course_rad), 0.0]
    x[6:10] = cruise_attitude(course_rad, pitch_rad, 0.0)
    x[10:13] = 0.0
    x[13:15] = p.actuators.cruise_wing_angle_rad
    return x
