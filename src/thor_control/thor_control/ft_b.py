"""FT-b (Sec. 3.3): follow the optimised body rates of the transition tables.

In FT-b the wings are at the cruise angle (pi/2) and the craft is a tailsitter on its two
motors: both thrust lines along body z, the flaps in the slipstream. The three body axes
are actuated by different means (docs/transition.md, "Body-rate bounds"):

* x (the FT-b pitch): opposite flaps (the flap moment, Eq. 38);
* y (normal to the wing plane): differential throttle;
* z (roll in cruise): equal flaps.

FT-a's allocation (:class:`~thor_control.ft_a.ControlAllocator` with weights tilt first,
yaw last, and a rate gain of 1 /s on z) is made for stopping the spin; here all three axes
matter equally, since the table's rates about y and z are as large as about x (up to
1.3 rad/s at ``yaw_init`` = pi). :class:`FtBRateFollower`:

* rate setpoint = table rate (feed-forward) + ``k_attitude`` x the attitude error to the
  sequencer's reference (``2 Im(q^-1 q_ref)``, canonical: q and -q agree), clamped;
* a body-rate PI (:class:`~thor_control.ft_a.RateController`) with the same gain on the
  three axes -> angular acceleration; torque = I alpha + omega x (I omega + h) (Eq. 3: at the
  FT-b rates the gyroscopic term is small and in the right direction, unlike at the FT-a
  spin; h, the propellers' momentum of Eqs. 16-17, both turning the same way: its
  precession torque is 0.05 N m about x at 1.3 rad/s about y);
* allocation over [F_z, tau_x, tau_y, tau_z] with equal torque weights, its effectiveness
  tabulated at the cruise wing angle for several speeds of the air along body z (the flight
  direction the craft turns into) and several throttles (the flaps sit in the slipstream),
  interpolated in the measured speed along body z and the last throttle, and looked up with
  the signed roll rate omega_z (the wings' roll damping, 0.36 N m s);
* thrust along body z: the weight plus an altitude PD, divided by the tilt cosine clamped
  at ``min_cos_tilt`` (so the thrust grows to 1/``min_cos_tilt`` of the weight as the nose
  comes down and the airspeed builds for the wings).

The follower sees the sensors only: mocap pose (attitude propagated with the gyro between
samples; position; velocity from differenced positions) and the gyro.
"""
from __future__ import annotations

import math
from bisect import bisect_left
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from thor_dynamics.model import motor_rate_rad_s
from thor_dynamics.params import VehicleParams

from .ft_a import (_EZ, AllocationWeights, ControlAllocator, EffectivenessTable, RateController, RateGains, _cross3,
                   _qintegrate, _qmul, _qrot, blend_cell, lu_solve, quat_canonical, quat_conj, quat_integrate, quat_mul,
                   quat_rotate)

#: np.clip's ufunc (np.clip itself adds ~2 us of argument handling per call; the same values)
_clip = np.clip if not hasattr(np, "_core") else getattr(np._core.umath, "clip", np.clip)


@dataclass(frozen=True)
class FtBConfig:
    """Gains of :class:`FtBRateFollower` (tuned in simulation, docs/control.md).

    Attributes
    ----------
    k_attitude_per_s : P gain on the attitude error to the reference, per body axis, 1/s.
    max_rate_rad_s : clamp of the total rate setpoint, rad/s.
    rate : body-rate PI (angular acceleration demand, rad/s^2).
    allocation : weights of [F_z, tau_x, tau_y, tau_z].
    airspeeds_m_s : speeds of the air along body z at which the effectiveness is tabulated, m/s.
    throttles : throttle levels the effectiveness is linearised about (:class:`SpeedScheduledAllocation`).
    kp_z_per_s2, kd_z_per_s : altitude PD on the thrust, 1/s^2 and 1/s.
    min_cos_tilt : lower clamp of the tilt cosine dividing the thrust.
    velocity_filter_s : time constant of the differenced-mocap velocity, s.
    """

    k_attitude_per_s: tuple[float, float, float] = (4.0, 4.0, 4.0)
    max_rate_rad_s: tuple[float, float, float] = (4.0, 6.0, 6.0)
    rate: RateGains = field(default_factory=lambda: RateGains(kp=(25.0, 25.0, 25.0), ki=(10.0, 10.0, 10.0),
                                                              integral_limit=(30.0, 30.0, 30.0)))
    allocation: AllocationWeights = field(default_factory=lambda: AllocationWeights((1.0, 100.0, 100.0, 100.0)))
    airspeeds_m_s: tuple[float, ...] = (0.0, 3.0, 6.0, 9.0, 12.0, 15.0)
    throttles: tuple[float, ...] = (0.1, 0.2, 0.35, 0.5, 0.7, 0.9)
    kp_z_per_s2: float = 2.0
    kd_z_per_s: float = 2.0
    min_cos_tilt: float = 0.85
    velocity_filter_s: float = 0.08


@dataclass
class FtBStatus:
    """For logging (body frame, rad/s; m/s)."""

    t_s: float = 0.0
    rate_sp: tuple[float, float, float] = (0.0, 0.0, 0.0)
    attitude_error: tuple[float, float, float] = (0.0, 0.0, 0.0)
    airspeed_body_z_m_s: float = 0.0
    thrust_n: float = 0.0
    have_pose: bool = False


class SpeedScheduledAllocation:
    """One :class:`ControlAllocator` per tabulated airspeed; the commands blended linearly in speed.

    The flaps sit in the propellers' slipstream, so their moments grow with the throttle
    (about body x at 12 m/s: 0.9 N m/rad at throttle 0.06, 3.5 at 0.5). With several
    ``throttles`` each speed's effectiveness is also tabulated about those throttle levels
    and interpolated at the mean throttle of the last command (one tick behind, the motors'
    own lag is longer); with one (the default, 0.5) it is the table about that throttle.

    Parameters
    ----------
    p : VehicleParams
    airspeeds_m_s : increasing speeds of the air along body z (m/s) of the tables.
    weights : allocation weights.
    throttles : increasing throttle levels (0..1) the tables are linearised about.
    """

    def __init__(self, p: VehicleParams, airspeeds_m_s: tuple[float, ...], weights: AllocationWeights,
                 throttles: tuple[float, ...] = (0.5,)) -> None:
        speeds = np.asarray(airspeeds_m_s, dtype=float)
        if speeds.ndim != 1 or speeds.size < 1 or np.any(np.diff(speeds) <= 0):
            raise ValueError(f"airspeeds_m_s must be increasing, got {list(airspeeds_m_s)}")
        thr = np.asarray(throttles, dtype=float)
        if thr.ndim != 1 or thr.size < 1 or np.any(np.diff(thr) <= 0) or np.any(thr < 0) or np.any(thr > 1):
            raise ValueError(f"throttles must be increasing within 0..1, got {list(throttles)}")
        wing = p.actuators.cruise_wing_angle_rad
        self.speeds = speeds
        self.throttles = thr
        # tables[i][k]: airspeed i, throttle k
        self.tables = [[EffectivenessTable.build(p, wing_angles_rad=[wing - 0.05, wing + 0.05],
                                                 omegas_rad_s=[-3.0, 0.0, 3.0], airspeed_m_s=float(v),
                                                 throttle_ref=float(ut)) for ut in thr]
                       for v in speeds]
        k0 = int(np.argmin(np.abs(thr - 0.5)))
        self.allocators = [ControlAllocator(row[k0], p.actuators.flap_limit_rad, weights) for row in self.tables]
        self.saturated_pos = (False, False, False, False)
        self.saturated_neg = (False, False, False, False)
        self.last_throttle = 0.5
        self._speed_list = [float(v) for v in speeds]
        self._thr_list = [float(v) for v in thr]
        # (speed, throttle, theta, omega, 20): every table's c0 | B, for one blend of a speed pair
        self._stack = np.array([[t._stack_c0b for t in row] for row in self.tables])  # type: ignore[attr-defined]
        # (speed pair k, throttle, theta, omega, 2, 20): speeds k and k + 1 side by side, so that
        # the blend of a pair runs on contiguous blocks (~30 % less time, the same products and sums)
        self._pairs = (np.ascontiguousarray(np.stack([self._stack[k:k + 2] for k in range(len(speeds) - 1)])
                                            .transpose(0, 2, 3, 4, 1, 5)) if len(speeds) > 1 else None)
        t00 = self.tables[0][0]
        self._theta_list: list[float] = t00._theta_list  # type: ignore[attr-defined]
        self._omega_list: list[float] = t00._omega_list  # type: ignore[attr-defined]
        self._signed: bool = t00._signed  # type: ignore[attr-defined]
        # the throttle-blended cells too, at construction (the tables' own cells are done)
        for alloc, row in zip(self.allocators, self.tables):
            t0 = row[0]
            for k in range(len(row) - 1):
                for ti in range(len(t0.wing_angles_rad) - 1):
                    for oi in range(len(t0.omegas_rad_s) - 1):
                        alloc.is_certified((k, ti, oi), lambda: row[k].corner_matrices((ti, oi))
                                           + row[k + 1].corner_matrices((ti, oi)))

    def _at_throttle(self, i: int, throttle: float) -> EffectivenessTable:
        """Speed ``i``'s effectiveness at ``throttle``: the two neighbouring tables' predictions
        w0_k + B_k (u - u_ref_k) blended linearly, written as one table about u = 0.

        (The allocation itself blends the two tables' affine forms at the looked-up cell,
        :meth:`_affine`, which is the same linear combination taken in the other order.)"""
        row = self.tables[i]
        if len(row) == 1:
            return row[0]
        k, a = self._throttle_bracket(throttle)
        w0 = np.zeros_like(row[k].w0)
        b = np.zeros_like(row[k].b)
        for t, wgt in ((row[k], 1.0 - a), (row[k + 1], a)):
            w0 += wgt * (t.w0 - np.einsum("...ij,j->...i", t.b, t.u_ref))
            b += wgt * t.b
        return EffectivenessTable(row[k].wing_angles_rad, row[k].omegas_rad_s, w0, b, np.zeros(4))

    def _throttle_bracket(self, throttle: float) -> tuple[int, float]:
        thr = self._thr_list
        v = min(max(throttle, thr[0]), thr[-1])
        k = min(max(bisect_left(thr, v) - 1, 0), len(thr) - 2)
        return k, (v - thr[k]) / (thr[k + 1] - thr[k])

    def _blend(self, k: int, n: int, wing_angle_rad: float, omega_z_rad_s: float) -> tuple[np.ndarray, tuple[int, ...]]:
        """The rows c0 | B (n, 20) of the speeds k .. k + n - 1 (n = 1 or 2) and their cell's key.

        Per element the same products and sums as a throttle blend of the four corners
        followed by the bilinear one, (1 - a) x_k + a x_k+1, then lo = x_00 (1 - of) +
        x_01 of, hi likewise, lo (1 - tf) + hi tf, done on stacked axes (9 numpy operations
        instead of 18)."""
        # the cell as EffectivenessTable.cell (_bracket_list on both axes), inline
        th, om = self._theta_list, self._omega_list
        v = min(max(wing_angle_rad, th[0]), th[-1])
        ti = min(max(bisect_left(th, v) - 1, 0), len(th) - 2)
        tf = (v - th[ti]) / (th[ti + 1] - th[ti])
        v = min(max(omega_z_rad_s if self._signed else abs(omega_z_rad_s), om[0]), om[-1])
        oi = min(max(bisect_left(om, v) - 1, 0), len(om) - 2)
        of = (v - om[oi]) / (om[oi + 1] - om[oi])
        x = self._pairs[k] if n == 2 else self._stack[k, :, :, :, None, :]  # type: ignore[index]  # (throttle, theta, omega, n, 20)
        if len(self._thr_list) == 1:
            key: tuple[int, ...] = (ti, oi)
            sub = x[0, ti:ti + 2, oi:oi + 2]  # (2, 2, n, 20)
        else:
            kt, a = self._throttle_bracket(self.last_throttle)
            key = (kt, ti, oi)
            sub = (1.0 - a) * x[kt, ti:ti + 2, oi:oi + 2] + a * x[kt + 1, ti:ti + 2, oi:oi + 2]
        lh = sub[:, 0] * (1 - of) + sub[:, 1] * of  # (2, n, 20): lo, hi
        return lh[0] * (1 - tf) + lh[1] * tf, key

    def update(self, demand: np.ndarray, wing_angle_rad: float, omega_z_rad_s: float, airspeed_m_s: float,
               throttle: float | None = None) -> np.ndarray:
        """Commands (motor_port, motor_starboard, flap_port, flap_starboard) for the demand at that speed.

        ``throttle``: the throttle the flaps' slipstream comes from (the caller's last command);
        None: the mean throttle of this allocation's last command.
        """
        return np.array(self.update_floats(demand, wing_angle_rad, omega_z_rad_s, airspeed_m_s, throttle))

    def update_floats(self, demand: Any, wing_angle_rad: float, omega_z_rad_s: float, airspeed_m_s: float,
                      throttle: float | None = None) -> tuple[float, float, float, float]:
        """:meth:`update`, the commands as a tuple (the per-tick core)."""
        if throttle is not None and math.isfinite(throttle):
            self.last_throttle = float(throttle)
        speeds = self._speed_list
        v = min(max(airspeed_m_s, speeds[0]), speeds[-1]) if math.isfinite(airspeed_m_s) else speeds[0]
        pairs: tuple[tuple[int, float], ...]
        if len(speeds) == 1:
            k, pairs = 0, ((0, 1.0),)
        else:
            k = min(max(bisect_left(speeds, v) - 1, 0), len(speeds) - 2)
            a = (v - speeds[k]) / (speeds[k + 1] - speeds[k])
            pairs = ((k, 1.0 - a), (k + 1, a))
        d = tuple(demand.tolist()) if isinstance(demand, np.ndarray) else tuple(map(float, demand))
        finite = (len(d) == 4 and all(map(math.isfinite, d)) and math.isfinite(wing_angle_rad)
                  and math.isfinite(omega_z_rad_s))
        u0 = u1 = u2 = u3 = 0.0
        p0 = p1 = p2 = p3 = n0 = n1 = n2 = n3 = False
        if finite:
            # both speeds' c0 | B in one blend, their first LU passes in one gufunc call
            n = len(pairs)
            rows, key = self._blend(k, n, wing_angle_rad, omega_z_rad_s)
            c0s = rows[:, :4]
            bs = rows[:, 4:].reshape(n, 4, 4)
            targets = np.array(d) - c0s
            allocs = self.allocators[k:k + n]
            certs = [a_._certified[key] for a_ in allocs]
            firsts: Any = (None,) * n
            inside = [False] * n
            if all(certs):
                firsts = lu_solve(bs, targets)
                sols = firsts.tolist()
                for j, (a_, (s0, s1, s2, s3)) in enumerate(zip(allocs, sols)):
                    lo, hi = a_._lo, a_._hi
                    inside[j] = lo[0] <= s0 <= hi[0] and lo[1] <= s1 <= hi[1] and lo[2] <= s2 <= hi[2] and lo[3] <= s3 <= hi[3]
                # a first pass inside the limits is where ControlAllocator._solve stops; the wrenches
                # of those in one batched matmul (the same gemv per speed)
                achieved = (c0s + (bs @ firsts[:, :, None])[:, :, 0]).tolist()
                for j in range(n):
                    if inside[j]:
                        allocs[j].status.invalid_input = False
                        allocs[j]._set_status(d, sols[j], achieved[j])
        for j, (i, wgt) in enumerate(pairs):
            if finite:
                alloc = allocs[j]
                if inside[j]:
                    ui = sols[j]
                else:
                    alloc.status.invalid_input = False
                    ui = alloc._solve(d, c0s[j], bs[j], certs[j], targets[j], firsts[j]).tolist()
            else:  # bad input: the allocator's own checks (its last command, counted)
                alloc = self.allocators[i]
                ui = alloc.update(demand, wing_angle_rad, omega_z_rad_s).tolist()
            u0, u1, u2, u3 = u0 + wgt * ui[0], u1 + wgt * ui[1], u2 + wgt * ui[2], u3 + wgt * ui[3]
            if wgt > 0.0:
                st = alloc.status
                a0, a1, a2, a3 = st.saturated_pos
                b0, b1, b2, b3 = st.saturated_neg
                p0, p1, p2, p3 = p0 or a0, p1 or a1, p2 or a2, p3 or a3
                n0, n1, n2, n3 = n0 or b0, n1 or b1, n2 or b2, n3 or b3
        self.saturated_pos = (p0, p1, p2, p3)  # type: ignore[assignment]
        self.saturated_neg = (n0, n1, n2, n3)  # type: ignore[assignment]
        if math.isfinite(u0) and math.isfinite(u1):
            self.last_throttle = 0.5 * (u0 + u1)
        return (u0, u1, u2, u3)


class FtBRateFollower:
    """Body-rate follower of FT-b (and of the tailsitter LEVEL stage of the abort), THOR-Mini.

    ``update(t, sensors, q_ref, rate_ff, dt_s, wing_angle_rad, altitude_sp_m) -> command (6,)``:
    ``q_ref`` (w, x, y, z) body -> world, the reference attitude (None: rates only);
    ``rate_ff`` (3,) body rates, rad/s (None: 0).

    Parameters
    ----------
    p : VehicleParams
        Needs a collective servo (the Mini).
    config : FtBConfig or None
    allocation : SpeedScheduledAllocation or None
        Built from ``p`` when None (~0.1 s); pass one to share it.
    """

    mode = "FT_B"

    def __init__(self, p: VehicleParams, config: FtBConfig | None = None,
                 allocation: SpeedScheduledAllocation | None = None) -> None:
        if not p.actuators.has_collective_servo:
            raise ValueError(f"{p.name}: FT-b needs the wings at the cruise angle (a collective servo, THOR-Mini)")
        self.p = p
        self.config = FtBConfig() if config is None else config
        c = self.config
        self.allocation = (SpeedScheduledAllocation(p, c.airspeeds_m_s, c.allocation, c.throttles) if allocation is None
                           else allocation)
        self.rates = RateController(c.rate)
        self.inertia = np.array(p.rigid_body.inertia_kg_m2, dtype=float)
        self.status = FtBStatus()
        self._q: np.ndarray | None = None
        self._pose_ns: int | None = None
        self._pos: np.ndarray | None = None
        self._vel = np.zeros(3)
        self._altitude_sp: float | None = None
        self._last_throttle = (0.5, 0.5)

    def _rotor_momentum(self, wing_angle_rad: float) -> np.ndarray:
        """Angular momentum of the two propellers (body, N m s) at the last throttle commands (Eq. 16).

        Each propeller turns about its wing's chord, (0, +-sigma cos(theta), sin(theta)) for
        port / starboard (body z at the cruise angle), in the sense of its ``spin_*``.
        """
        p = self.p
        sigma = float(p.geometry.spin_direction)
        ct, sn = math.cos(wing_angle_rad), math.sin(wing_angle_rad)
        h0 = h1 = h2 = 0.0  # on floats: the sums and products of the (3,) arrays of before
        for side, spin, u in ((-1.0, p.motor.spin_port, self._last_throttle[0]),
                              (1.0, p.motor.spin_starboard, self._last_throttle[1])):
            rate = float(motor_rate_rad_s(u, p)) * p.motor.rotor_inertia_kg_m2 * float(spin)
            h0 += rate * 0.0
            h1 += rate * (sigma * side * ct)
            h2 += rate * sn
        return np.array([h0, h1, h2])

    def reset(self) -> None:
        """Forget the rate integrator and the held altitude (the estimates are kept)."""
        self.rates.reset()
        self._altitude_sp = None

    @property
    def velocity_world_m_s(self) -> np.ndarray:
        """Velocity estimate (world ENU, m/s) from differenced mocap positions."""
        return self._vel.copy()

    @property
    def position_world_m(self) -> np.ndarray | None:
        """Last mocap position (world ENU, m), None before the first."""
        return None if self._pos is None else self._pos.copy()

    @property
    def pose_stamp_ns(self) -> int | None:
        """Stamp of the last mocap pose taken in, ns."""
        return self._pose_ns

    @property
    def quaternion_wxyz(self) -> np.ndarray | None:
        """Attitude of the last mocap pose (w, x, y, z), body -> world."""
        return None if self._q is None else self._q.copy()

    def observe(self, sensors: Any) -> None:
        """Take a new mocap pose into the attitude/velocity estimates (call every tick, any phase)."""
        pose = sensors.pose
        if pose is None or pose.stamp_ns == self._pose_ns:
            return
        p0, p1, p2 = pose.position_m
        x, y, z = float(p0), float(p1), float(p2)
        if self._pos is not None and self._pose_ns is not None:
            dtp = (pose.stamp_ns - self._pose_ns) * 1e-9
            if dtp > 0:
                a = dtp / (self.config.velocity_filter_s + dtp)
                # v + a ((pos - pos_last) / dtp - v) on floats: the (3,) array expression's
                # products and sums at a third of its time
                (ox, oy, oz), (vx, vy, vz) = self._pos.tolist(), self._vel.tolist()
                self._vel = np.array([vx + a * ((x - ox) / dtp - vx), vy + a * ((y - oy) / dtp - vy),
                                      vz + a * ((z - oz) / dtp - vz)])
        self._pos, self._pose_ns = np.array([x, y, z]), pose.stamp_ns
        self._q = np.asarray(pose.quaternion_wxyz, dtype=float)

    def update(self, t: float, sensors: Any, q_ref: Any, rate_ff: Any, dt_s: float,
               wing_angle_rad: float, altitude_sp_m: float | None = None,
               thrust_n: float | None = None, k_attitude_per_s: tuple[float, float, float] | None = None,
               max_rate_rad_s: tuple[float, float, float] | None = None) -> np.ndarray:
        """Command (6,) in ACTUATOR_NAMES order for [t, t + dt_s).

        ``thrust_n``: thrust demand along body z (N) instead of the altitude law;
        ``k_attitude_per_s``, ``max_rate_rad_s``: instead of the config's (the cruise capture).
        """
        c, st, p = self.config, self.status, self.p
        dt = min(max(dt_s, 1e-4), 0.05) if math.isfinite(dt_s) else 0.004
        self.observe(sensors)
        imu = sensors.imu
        gyro = np.zeros(3) if imu is None else np.asarray(imu.gyro_rad_s, dtype=float)
        ff = np.zeros(3) if rate_ff is None else np.asarray(rate_ff, dtype=float).reshape(3)
        st.t_s, st.have_pose = t, self._q is not None
        if self._q is None or self._pos is None or self._pose_ns is None:
            u0 = 0.5
            return np.array([u0, u0, 0.0, 0.0, wing_angle_rad, wing_angle_rad])
        q = quat_integrate(self._q, gyro, max(0.0, t - self._pose_ns * 1e-9))
        err = np.zeros(3)
        if q_ref is not None:
            qe = quat_canonical(quat_mul(quat_conj(q), np.asarray(q_ref, dtype=float)))
            err = 2.0 * qe[1:]
        lim = np.array(c.max_rate_rad_s if max_rate_rad_s is None else max_rate_rad_s)
        kat = c.k_attitude_per_s if k_attitude_per_s is None else k_attitude_per_s
        rate_sp = _clip(ff + np.array(kat) * err, -lim, lim)
        al = self.allocation
        acc = self.rates.update(gyro, rate_sp, dt, al.saturated_pos[1:], al.saturated_neg[1:])
        # Eq. (3) solved for the torque, with the propellers' precession torque -omega x h of
        # Eq. (17) taken back: both propellers spin the same way, so at FT-b's 1.3 rad/s about y
        # it is 0.05 N m about x, one way for yaw_init < 0 and the other for > 0
        # (np.cross of two 3-vectors is these products and differences, at ~20 us a call)
        h = (self.inertia @ gyro + self._rotor_momentum(wing_angle_rad)).tolist()
        torque = self.inertia @ acc + np.array(_cross3(gyro.tolist(), h))
        if self._altitude_sp is None or altitude_sp_m is not None:
            self._altitude_sp = float(self._pos[2]) if altitude_sp_m is None else float(altitude_sp_m)
        nose = quat_rotate(q, _EZ)
        cos_tilt = max(c.min_cos_tilt, float(nose[2]))
        g = p.environment.gravity_m_s2
        thrust = p.rigid_body.mass_kg * (g + c.kp_z_per_s2 * (self._altitude_sp - float(self._pos[2]))
                                         - c.kd_z_per_s * float(self._vel[2])) / cos_tilt
        airspeed = float(self._vel @ nose)
        if thrust_n is not None and math.isfinite(thrust_n):
            thrust = float(thrust_n)
        u4 = al.update(np.array([thrust, *torque]), wing_angle_rad, float(gyro[2]), airspeed,
                       0.5 * (self._last_throttle[0] + self._last_throttle[1]))
        self._last_throttle = (float(u4[0]), float(u4[1]))
        st.rate_sp = (float(rate_sp[0]), float(rate_sp[1]), float(rate_sp[2]))
        st.attitude_error = (float(err[0]), float(err[1]), float(err[2]))
        st.airspeed_body_z_m_s, st.thrust_n = airspeed, thrust
        return np.array([u4[0], u4[1], u4[2], u4[3], wing_angle_rad, wing_angle_rad])
