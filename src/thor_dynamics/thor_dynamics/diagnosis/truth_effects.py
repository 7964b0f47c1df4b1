"""Hidden effects for the blind benchmark: simulator extra-physics plug-ins and recording edits.

Written independently of :mod:`.candidates` (no shared code, different formulations:
these work on the simulator's ``state`` view and the applied command mapping, per physics
step, with their own state where an effect has memory). The benchmark draws from them,
records, and asks the diagnosis what is missing without telling it.

Each plug-in follows INTERFACES.md: ``force_body, torque_body = model(t, state, command)``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any
from pathlib import Path

import numpy as np

from thor_msgs_py import cdr, names
from thor_msgs_py.recording import RecordingWriter, iter_raw
from thor_msgs_py.samples import ActuatorSample, ImuSample, PoseSample

from ..params import VehicleParams


def _body_from_world(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    # columns of R^T applied to v, written out (R: body -> world)
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    return r.T @ v


class Window:
    """Active only for t0 <= t < t1 (an effect that is only briefly excited)."""

    def __init__(self, inner: Any, t0: float, t1: float) -> None:
        self.inner, self.t0, self.t1 = inner, t0, t1

    def __call__(self, t: float, state: Any, command: dict) -> tuple[np.ndarray, np.ndarray]:
        if self.t0 <= t < self.t1:
            return self.inner(t, state, command)
        return np.zeros(3), np.zeros(3)


@dataclass
class SteadyWind:
    """Bluff-body drag of a steady horizontal wind: F = c |w - v| (w - v), world, to body."""

    wind_world_m_s: tuple[float, float]
    drag_n_s2_m2: float = 0.05

    def __call__(self, t: float, state: Any, command: dict) -> tuple[np.ndarray, np.ndarray]:
        rel = np.array([self.wind_world_m_s[0], self.wind_world_m_s[1], 0.0]) - np.array(state.velocity) * [1, 1, 0]
        f_world = self.drag_n_s2_m2 * float(np.linalg.norm(rel)) * rel
        return _body_from_world(np.array(state.quaternion), f_world), np.zeros(3)

    def force_at_rest(self) -> np.ndarray:
        w = np.array(self.wind_world_m_s)
        return self.drag_n_s2_m2 * float(np.linalg.norm(w)) * w


@dataclass
class CentreOfMassShift:
    """Lift acting at a point offset from the CoM: lift ~ m g (omega_z / omega_ref)^2."""

    offset_m: tuple[float, float]
    weight_n: float
    omega_ref_rad_s: float

    def __call__(self, t: float, state: Any, command: dict) -> tuple[np.ndarray, np.ndarray]:
        lift = self.weight_n * (float(state.angular_velocity[2]) / self.omega_ref_rad_s) ** 2
        dx, dy = self.offset_m
        return np.zeros(3), np.array([dy * lift, -dx * lift, 0.0])


class ForceAtOffset:
    """A CoM offset in the model's own forces: the forces of the model (wings, flaps, motors;
    not gravity) act at d = (d_x, d_y, 0) from the CoM in the body frame, so the body torque
    gains d x F_body(x, u) (the library's com_offset convention). Unlike :class:`CentreOfMassShift` (lift ~ omega_z^2) this
    follows the thrust and the ground effect through spin-rate steps.

    ``every_s`` > 0 evaluates the model's force at most that often and holds it in between
    (the force is nearly constant in the body frame of a spinning craft and its command
    changes at the control rate; one evaluation costs ~0.2 ms, five times a 1 kHz physics
    step): the benchmark's flights use the 4 ms control period."""

    def __init__(self, p: VehicleParams, opts: Any, offset_m: tuple[float, float], every_s: float = 0.0) -> None:
        import casadi as ca

        from ..model import NU, NX, wrench
        from ..symbolic import CASADI

        x = ca.SX.sym("x", NX)
        u = ca.SX.sym("u", NU)
        w = wrench([x[i] for i in range(NX)], [u[i] for i in range(NU)], p, opts, CASADI)
        self.f = ca.Function("force_body", [x, u], [ca.vertcat(*w.force_body)])
        self.d = np.array([offset_m[0], offset_m[1], 0.0])
        self.names = names.ACTUATOR_NAMES
        self.every_s = float(every_s)
        self._last: tuple[float, np.ndarray] | None = None

    def __call__(self, t: float, state: Any, command: dict) -> tuple[np.ndarray, np.ndarray]:
        held = self._last
        if held is not None and 0.0 <= t - held[0] < self.every_s - 1e-9:
            return np.zeros(3), held[1]
        x = np.concatenate([state.position, state.velocity, state.quaternion, state.angular_velocity, state.wing_angles])
        u = np.array([float(command[k]) for k in self.names])
        f = np.array(self.f(x, u)).ravel()
        tau = np.cross(self.d, f)
        self._last = (float(t), tau)
        return np.zeros(3), tau


class MotorMismatch:
    """The starboard motor makes eps more thrust per throttle, the port one eps less."""

    def __init__(self, p: VehicleParams, eps: float) -> None:
        m = p.motor
        s = min(max(m.freestream_design_m_s / m.freestream_ref_m_s, 0.0), 1.5)
        self.gain = m.thrust_gain_static_n + (m.thrust_gain_ref_n - m.thrust_gain_static_n) * s
        self.tgain = m.torque_gain_nm
        self.r = p.geometry.motor_radius_m
        self.eps = eps
        self.spins = (float(m.spin_port), float(m.spin_starboard))

    def __call__(self, t: float, state: Any, command: dict) -> tuple[np.ndarray, np.ndarray]:
        f = np.zeros(3)
        tq = np.zeros(3)
        wings = state.wing_angles
        for side, key, sign, k in ((-1.0, "motor_port", -1.0, 0), (1.0, "motor_starboard", 1.0, 1)):
            th = float(wings[k])
            axis = np.array([0.0, side * math.cos(th), math.sin(th)])
            d_thrust = sign * self.eps * self.gain * float(command[key])
            df = d_thrust * axis
            f += df
            tq += np.cross(np.array([side * self.r, 0.0, 0.0]), df)
            tq -= self.spins[k] * sign * self.eps * self.tgain * float(command[key]) * axis
        return f, tq


class LaggingMotors:
    """ESC/motor first-order lag: the wrench difference between lagged and applied throttle."""

    def __init__(self, p: VehicleParams, tau_s: float, dt_s: float = 1e-3) -> None:
        self.inner = MotorMismatch(p, 0.0)
        self.tau = tau_s
        self.dt = dt_s
        self.state: np.ndarray | None = None

    def __call__(self, t: float, state: Any, command: dict) -> tuple[np.ndarray, np.ndarray]:
        u = np.array([float(command["motor_port"]), float(command["motor_starboard"])])
        if self.state is None:
            self.state = u.copy()
        lagged = self.state.copy()
        self.state = self.state + (1.0 - math.exp(-self.dt / self.tau)) * (u - self.state)
        f = np.zeros(3)
        tq = np.zeros(3)
        r = self.inner.r
        for side, k in ((-1.0, 0), (1.0, 1)):
            th = float(state.wing_angles[k])
            axis = np.array([0.0, side * math.cos(th), math.sin(th)])
            du = float(lagged[k] - u[k])
            df = self.inner.gain * du * axis
            f += df
            tq += np.cross(np.array([side * r, 0.0, 0.0]), df)
            tq -= self.inner.spins[k] * self.inner.tgain * du * axis
        return f, tq


@dataclass
class RotorSpeedMismatch:
    """The starboard rotor spins d_omega faster than the port one: gyroscopic -w x h."""

    p: VehicleParams
    d_omega_rad_s: float

    def __call__(self, t: float, state: Any, command: dict) -> tuple[np.ndarray, np.ndarray]:
        th = float(state.wing_angles[1])
        h = self.p.motor.rotor_inertia_kg_m2 * self.d_omega_rad_s * np.array([0.0, math.cos(th), math.sin(th)])
        return np.zeros(3), -np.cross(np.array(state.angular_velocity), h)


def rewrite_recording(src: str | Path, dst: str | Path, gyro_bias: tuple = (0.0, 0.0, 0.0),
                      accel_bias: tuple = (0.0, 0.0, 0.0), actuator_delay_s: float = 0.0,
                      mocap_misalignment: tuple = (0.0, 0.0, 0.0)) -> None:
    """Copy a recording, adding an IMU bias, delaying the actuator stamps, and/or rotating the
    mocap attitude by a fixed body-frame misalignment (rotation vector, rad: the rigid body the
    mocap tracks is not exactly aligned with the IMU's axes).

    A positive ``actuator_delay_s`` stamps each command that much *later* than it acted
    (the log's clock for that topic lags).
    """
    gb = np.array(gyro_bias, dtype=float)
    ab = np.array(accel_bias, dtype=float)
    shift = int(round(actuator_delay_s * 1e9))
    mis = np.array(mocap_misalignment, dtype=float)
    ang = float(np.linalg.norm(mis))
    dq = (math.cos(ang / 2), *(mis / ang * math.sin(ang / 2) if ang > 0 else np.zeros(3)))
    with RecordingWriter(dst) as w:
        for topic, type_name, log_ns, payload in iter_raw(src):
            if topic == names.TOPIC_MOCAP_POSE and ang > 0:
                ps = cdr.decode_pose(payload)
                a, b = ps.quaternion_wxyz, dq
                q = (a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3], a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
                     a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1], a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0])
                nq = math.sqrt(sum(c * c for c in q))
                w.write(topic, PoseSample(ps.stamp_ns, ps.position_m, tuple(c / nq for c in q)), log_time_ns=log_ns)
            elif topic == names.TOPIC_IMU and (np.any(gb) or np.any(ab)):
                s = cdr.decode_imu(payload)
                g3 = np.array(s.gyro_rad_s) + gb
                a3 = np.array(s.specific_force_m_s2) + ab
                s2 = ImuSample(s.stamp_ns, (float(g3[0]), float(g3[1]), float(g3[2])),
                               (float(a3[0]), float(a3[1]), float(a3[2])), s.orientation_wxyz)
                w.write(topic, s2, log_time_ns=log_ns)
            elif topic == names.TOPIC_ACTUATORS and shift:
                js = cdr.decode_joint_state(payload)
                row = [0.0] * 6
                for nm, v in zip(js.name, js.position):
                    row[names.ACTUATOR_NAMES.index(nm)] = float(v)
                if js.stamp_ns + shift < 0 or log_ns + shift < 0:
                    continue  # stamped before the recording began: lost, as a real log would
                w.write(topic, ActuatorSample(js.stamp_ns + shift, tuple(row)), log_time_ns=log_ns + shift)
            else:
                w.write_raw(topic, type_name, log_ns, payload)


class ThrustFade:
    """Both motors lose thrust per throttle linearly in time: gain x (1 - rate t) (a battery
    that sags, motors that heat), the lost part as an extra wrench along each motor axis."""

    def __init__(self, p: VehicleParams, rate_per_s: float) -> None:
        self.inner = MotorMismatch(p, 0.0)
        self.rate = rate_per_s

    def __call__(self, t: float, state: Any, command: dict) -> tuple[np.ndarray, np.ndarray]:
        f = np.zeros(3)
        tq = np.zeros(3)
        k_loss = -self.rate * t
        for side, key, k in ((-1.0, "motor_port", 0), (1.0, "motor_starboard", 1)):
            th = float(state.wing_angles[k])
            axis = np.array([0.0, side * math.cos(th), math.sin(th)])
            u = float(command[key])
            df = k_loss * self.inner.gain * u * axis
            f += df
            tq += np.cross(np.array([side * self.inner.r, 0.0, 0.0]), df)
            tq -= self.inner.spins[k] * k_loss * self.inner.tgain * u * axis
        return f, tq


class FlapSaturation:
    """Flap lift that saturates with deflection: delta_eff = delta - kappa delta^3 / 3 (the
    leading term of a tanh), the lost lift as an extra wrench at each flap (Eq. 26)."""

    def __init__(self, p: VehicleParams, kappa_per_rad2: float) -> None:
        h = p.hover_aero
        self.k = h.k_fl * h.c_l_delta_flap
        self.r = p.geometry.flap_radius_m
        self.kappa = kappa_per_rad2

    def __call__(self, t: float, state: Any, command: dict) -> tuple[np.ndarray, np.ndarray]:
        wz2 = float(state.angular_velocity[2]) ** 2
        f = np.zeros(3)
        tq = np.zeros(3)
        for side, key in ((-1.0, "flap_port"), (1.0, "flap_starboard")):
            d = float(command[key])
            dl = -self.k * self.kappa * d ** 3 / 3.0 * wz2
            f[2] += dl
            tq[1] += -side * self.r * dl
        return f, tq


class WorldFixedTorque:
    """A horizontal torque fixed in the world (a tether, an asymmetric draught on the rotor):
    in the spinning body it turns once per revolution."""

    def __init__(self, torque_world_nm: tuple[float, float]) -> None:
        self.tw = np.array([torque_world_nm[0], torque_world_nm[1], 0.0])

    def __call__(self, t: float, state: Any, command: dict) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(3), _body_from_world(np.array(state.quaternion), self.tw)


class ScaledSwitch:
    """A model effect at strength s on top of a model without it: s (W_on - W_off), the
    project's own wrench with the switch on and off (e.g. climb inflow at 40 % strength)."""

    def __init__(self, p: VehicleParams, off: Any, on: Any, strength: float) -> None:
        import casadi as ca

        from ..model import NU, NX, wrench
        from ..symbolic import CASADI

        x = ca.SX.sym("x", NX)
        u = ca.SX.sym("u", NU)
        outs = []
        for o in (on, off):
            w = wrench([x[i] for i in range(NX)], [u[i] for i in range(NU)], p, o, CASADI)
            outs.append(ca.vertcat(*w.force_body, *w.torque_body))
        self.f = ca.Function("scaled_switch", [x, u], [outs[0] - outs[1]])
        self.s = strength
        self.names = names.ACTUATOR_NAMES

    def __call__(self, t: float, state: Any, command: dict) -> tuple[np.ndarray, np.ndarray]:
        x = np.concatenate([state.position, state.velocity, state.quaternion, state.angular_velocity, state.wing_angles])
        u = np.array([float(command[k]) for k in self.names])
        d = np.array(self.f(x, u)).ravel() * self.s
        return d[:3], d[3:]


class Sum:
    """Several plug-ins as one (the small imperfections of a null flight plus an effect)."""

    def __init__(self, parts: list[Any]) -> None:
        self.parts = parts

    def __call__(self, t: float, state: Any, command: dict) -> tuple[np.ndarray, np.ndarray]:
        f = np.zeros(3)
        tq = np.zeros(3)
        for p in self.parts:
            a, b = p(t, state, command)
            f += a
            tq += b
        return f, tq


class ModelWind:
    """A steady wind through the model's own aerodynamics: W(v - w) - W(v) (every aerodynamic
    term sees the airspeed; in cruise, Eqs. 30-40), the difference as an extra wrench."""

    def __init__(self, p: VehicleParams, opts: Any, wind_world_m_s: tuple[float, float, float]) -> None:
        import casadi as ca

        from ..model import NU, NX, wrench
        from ..symbolic import CASADI

        x = ca.SX.sym("x", NX)
        u = ca.SX.sym("u", NU)
        wv = ca.SX.sym("w", 3)
        xs, us = [x[i] for i in range(NX)], [u[i] for i in range(NU)]
        on = wrench(xs, us, p, opts, CASADI, [wv[i] for i in range(3)])
        off = wrench(xs, us, p, opts, CASADI)
        d = ca.vertcat(*on.force_body, *on.torque_body) - ca.vertcat(*off.force_body, *off.torque_body)
        self.f = ca.Function("model_wind", [x, u, wv], [d])
        self.w = np.array(wind_world_m_s, dtype=float)
        self.names = names.ACTUATOR_NAMES

    def __call__(self, t: float, state: Any, command: dict) -> tuple[np.ndarray, np.ndarray]:
        x = np.concatenate([state.position, state.velocity, state.quaternion, state.angular_velocity, state.wing_angles])
        u = np.array([float(command[k]) for k in self.names])
        d = np.array(self.f(x, u, self.w)).ravel()
        return d[:3], d[3:]


class CruiseSectionMismatch:
    """The cruise wings' section data off (Sec. 3.1): C_l = (1 + k_lift) c_l(alpha), and the stall
    of the NACA 0012 table at alpha_s + d_alpha_s (the pre-stall line carried on for a later
    stall; the post-stall C_l and C_d translated by d_alpha_s), both exactly, not linearised.
    The lift and drag difference on each wing (Eqs. 30-35, 39-40, written out here from the
    wing geometry and the motors' thrust, weighted by the handover) as an extra wrench."""

    def __init__(self, p: VehicleParams, k_lift: float, d_alpha_stall_rad: float) -> None:
        from ..section import load_table

        self.p = p
        self.k = k_lift
        self.d = d_alpha_stall_rad
        self.table = load_table()
        cl = self.table.cl
        i = int(np.flatnonzero(np.diff(cl) < 0)[0])  # the last angle before the lift falls
        self.a_s = float(self.table.alpha_rad[i])
        self.cl_s = float(cl[i])
        self.slope_pre = float((cl[i] - cl[i - 1]) / (self.table.alpha_rad[i] - self.table.alpha_rad[i - 1]))
        self.cd_s = float(self.table.cd[i])
        self.cd_slope_pre = float((self.table.cd[i] - self.table.cd[i - 1])
                                  / (self.table.alpha_rad[i] - self.table.alpha_rad[i - 1]))

    def coefficients(self, alpha: float) -> tuple[float, float]:
        """(C_l, C_d) of the mismatched section at ``alpha`` (rad)."""
        a = abs(alpha)
        t = self.table
        if a <= self.a_s + self.d:
            if a <= self.a_s:
                cl, cd = float(np.interp(a, t.alpha_rad, t.cl)), float(np.interp(a, t.alpha_rad, t.cd))
            else:
                cl, cd = self.cl_s + self.slope_pre * (a - self.a_s), self.cd_s + self.cd_slope_pre * (a - self.a_s)
        else:
            b = min(max(a - self.d, 0.0), t.alpha_max)
            cl, cd = float(np.interp(b, t.alpha_rad, t.cl)), float(np.interp(b, t.alpha_rad, t.cd))
        return math.copysign(1.0, alpha) * (1.0 + self.k) * cl, cd

    def __call__(self, t: float, state: Any, command: dict) -> tuple[np.ndarray, np.ndarray]:
        from ..model import handover_weight, motor_thrust

        p = self.p
        g = p.geometry
        rho = p.environment.air_density_kg_m3
        sigma = float(g.spin_direction)
        area = g.wing_chord_m * (g.wing_tip_radius_m - g.wing_root_radius_m)
        a_prop = math.pi * (0.5 * g.propeller_diameter_m) ** 2
        r_ref = 0.5 * (g.wing_root_radius_m + g.wing_tip_radius_m)
        vb = _body_from_world(np.array(state.quaternion), np.array(state.velocity))
        w = np.array(state.angular_velocity)
        f = np.zeros(3)
        tq = np.zeros(3)
        for k, (side, motor) in enumerate(((-1.0, "motor_port"), (1.0, "motor_starboard"))):
            th = float(state.wing_angles[k])
            tw = float(handover_weight(th, p))
            if tw <= 0.0:
                continue
            chord = np.array([0.0, sigma * side * math.cos(th), math.sin(th)])
            normal = np.array([0.0, -sigma * side * math.sin(th), math.cos(th)])
            xm = side * g.motor_radius_m
            v_axial = (vb[1] + w[2] * xm) * chord[1] + (vb[2] - w[1] * xm) * chord[2]
            thrust = float(motor_thrust(float(command[motor]), v_axial, p, True))
            xw = side * r_ref
            rel = np.array([0.0, vb[1] + w[2] * xw, vb[2] - w[1] * xw])
            uc, un = float(rel @ chord), float(rel @ normal)
            v_sum = math.sqrt(uc * uc + 2.0 * thrust / (rho * a_prop))  # slipstream, Eq. (30)
            alpha = math.atan2(-un, v_sum)  # Eq. (31)
            speed = math.hypot(un, v_sum)  # Eq. (32)
            cl1, cd1 = self.coefficients(alpha)
            cl0, cd0 = self.table.coefficients(alpha)
            qs = tw * 0.5 * rho * speed * speed * area
            lift_dir = (v_sum * normal - un * chord) / speed
            drag_dir = -(v_sum * chord + un * normal) / speed
            df = qs * ((cl1 - float(cl0)) * lift_dir + (cd1 - float(cd0)) * drag_dir)
            f += df
            tq += np.array([0.0, -xw * df[2], xw * df[1]])
        return f, tq
