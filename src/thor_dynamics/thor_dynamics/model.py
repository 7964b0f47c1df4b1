"""THOR dynamics: one implementation, evaluated by NumPy or built symbolically by CasADi.

State ``x`` (15): position p (world ENU, m), velocity v (world, m/s), quaternion q
(w, x, y, z; body -> world), body rates omega (rad/s), wing angles theta_port,
theta_starboard (rad). Command ``u`` (6), order of ``thor_msgs_py.names.ACTUATOR_NAMES``:
motor throttles (0..1), flap deflections (rad), wing-angle commands (rad).

Equations (paper numbers):

* rigid body, Eqs. (2)-(3), integrated with p, v in the world frame (equivalent to the
  paper's body-frame form of Eq. 2, which carries the -omega x m v term);
* motors, Eqs. (12)-(15), with the freestream effect of Sec. 2.3.1 as a thrust line
  (K_mf, c_mf) interpolated in the axial freestream at the propeller;
* precession, Eqs. (16)-(17), as the gyroscopic torque -omega x sum(h_m) of the two
  rotors, h_m = I_m Omega_m s_m c_m; it cancels for configurations A, D, E, H of Table 1;
* hover-mode wings: blade elements, Eqs. (18)-(21), (23), at least 40 per wing; each
  element sees its own velocity v + omega x r. The lift and drag chords are calibrated so
  that in pure spin the sums are exactly k_wl C_l(alpha) omega^2 and k_wd C_d(alpha) omega^2
  (docs/model.md: the paper's k_wd is 12x the blade-element value of its k_wl chord);
* disc drag, Eq. (24); ground effect, Eq. (25) as printed or Cheeseman-Bennett; flaps,
  Eqs. (26)-(27);
* transition/cruise wings, Eqs. (30)-(40): per wing, uniform flow with the propeller
  slipstream by momentum theory, NACA 0012 section data, forces rotated by the wing angle.

The two wing models are blended per wing by a smoothstep in the wing angle between
``transition_aero.handover_start_rad`` and ``handover_end_rad``.
"""
from __future__ import annotations

import math
from functools import lru_cache
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .ops import NUMPY
from .params import VehicleParams
from .section import load_table, parametric_coefficients

NX = 15
NU = 6
IP, IV, IQ, IW, ITH = slice(0, 3), slice(3, 6), slice(6, 10), slice(10, 13), slice(13, 15)

GROUND_EFFECT_FORMS = ("printed", "cheeseman_bennett", "off")


@dataclass(frozen=True)
class ModelOptions:
    """Which effects the model includes (the analysis compares a base model with richer ones)."""

    gravity: bool = True
    motor_thrust: bool = True
    freestream_effect: bool = True
    motor_torque: bool = True
    precession: bool = True
    wing_lift: bool = True
    wing_drag: bool = True
    #: Translational velocity enters the blade elements (climb inflow, cyclic damping).
    blade_inflow: bool = True
    disc_drag: bool = True
    ground_effect: str = "cheeseman_bennett"
    flaps: bool = True
    transition_model: bool = True
    ground_contact: bool = True

    def __post_init__(self) -> None:
        if self.ground_effect not in GROUND_EFFECT_FORMS:
            raise ValueError(f"ground_effect must be one of {GROUND_EFFECT_FORMS}, got {self.ground_effect!r}")

    @classmethod
    def from_spec(cls, disable: str = "", ground_effect: str | None = None) -> "ModelOptions":
        """Build from a comma list of effects to switch off, e.g. ``"disc_drag,flaps"``."""
        names = [n.strip() for n in disable.split(",") if n.strip()]
        known = {f for f in cls.__dataclass_fields__ if f != "ground_effect"}
        changes: dict[str, Any] = {}
        for n in names:
            if n == "ground_effect":
                changes["ground_effect"] = "off"
            elif n in known:
                changes[n] = False
            else:
                raise ValueError(f"unknown effect {n!r}; known: {', '.join(sorted(known | {'ground_effect'}))}")
        if ground_effect is not None:
            changes["ground_effect"] = ground_effect
        return replace(cls(), **changes)


#: The paper's monocopter model of Sec. 2.4 before disc drag and ground effect ("Base Model", Fig. 11).
BASE_HOVER_OPTIONS = ModelOptions(disc_drag=False, ground_effect="off", blade_inflow=False)


@dataclass(frozen=True)
class Wrench:
    """Built-in forces and torques at one instant (body frame, about the CoM), by part."""

    force_body: Any
    torque_body: Any
    parts: dict = field(default_factory=dict)


# --------------------------------------------------------------------------- kinematics

def rotation_matrix(q: Any) -> list[list[Any]]:
    """Body -> world rotation of a unit quaternion (w, x, y, z), as nested lists."""
    w, x, y, z = q
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]


def _mat_vec(m: list[list[Any]], v: Any) -> list[Any]:
    return [m[i][0] * v[0] + m[i][1] * v[1] + m[i][2] * v[2] for i in range(3)]


def _mat_t_vec(m: list[list[Any]], v: Any) -> list[Any]:
    return [m[0][i] * v[0] + m[1][i] * v[1] + m[2][i] * v[2] for i in range(3)]


def _cross(a: Any, b: Any) -> list[Any]:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def quaternion_derivative(q: Any, w: Any) -> list[Any]:
    """q_dot = 1/2 q (x) (0, omega_body)."""
    qw, qx, qy, qz = q
    wx, wy, wz = w
    return [
        0.5 * (-qx * wx - qy * wy - qz * wz),
        0.5 * (qw * wx + qy * wz - qz * wy),
        0.5 * (qw * wy - qx * wz + qz * wx),
        0.5 * (qw * wz + qx * wy - qy * wx),
    ]


def rigid_body_accelerations(inertia: Any, inertia_inv: Any, omega: Any, torque: Any) -> list[Any]:
    """Eq. (3): I omega_dot = tau - omega x I omega (body frame)."""
    iw = [sum(inertia[i][j] * omega[j] for j in range(3)) for i in range(3)]
    gyro = _cross(omega, iw)
    rhs = [torque[i] - gyro[i] for i in range(3)]
    return [sum(inertia_inv[i][j] * rhs[j] for j in range(3)) for i in range(3)]


# --------------------------------------------------------------------------- effects

def ground_effect_ratio(height_m: Any, p: VehicleParams, form: str, ops: Any = NUMPY) -> Any:
    """T/T_inf of Eq. (25) ("printed") or Cheeseman & Bennett (1955), capped at the guard.

    printed: 1/(1 - R^2/(4 z^2)) for z/R >= 0.5, else c_ge; singular at z = R/2.
    cheeseman_bennett: 1/(1 - (R/(4 z))^2); singular at z = R/4, capped below it.
    """
    h = p.hover_aero
    r = p.geometry.wing_tip_radius_m
    cap = h.ground_effect_ratio_max
    z = ops.fmax(height_m, 1e-6)
    if form == "off":
        return 1.0 + 0.0 * z
    if form == "printed":
        denom = 1.0 - r * r / (4.0 * z * z)
        above = ops.fmin(1.0 / ops.fmax(denom, 1.0 / cap), cap)
        return ops.where(z / r >= 0.5, above, h.c_ge + 0.0 * z)
    if form == "cheeseman_bennett":
        denom = 1.0 - (r / (4.0 * z)) ** 2
        return ops.fmin(1.0 / ops.fmax(denom, 1.0 / cap), cap)
    raise ValueError(f"unknown ground-effect form {form!r}")


def handover_weight(theta: Any, p: VehicleParams, ops: Any = NUMPY) -> Any:
    """0 -> hover model only, 1 -> transition model only (smoothstep in the wing angle)."""
    t = p.transition_aero
    s = (theta - t.handover_start_rad) / (t.handover_end_rad - t.handover_start_rad)
    s = ops.fmin(ops.fmax(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


def blade_elements(p: VehicleParams) -> tuple[np.ndarray, float]:
    """Mid-points (m, from the spin axis) and width (m) of the equal blade elements of one wing."""
    g = p.geometry
    dx = (g.wing_tip_radius_m - g.wing_root_radius_m) / g.n_blade_elements
    r = g.wing_root_radius_m + dx * (np.arange(g.n_blade_elements) + 0.5)
    return r, dx


def calibrated_chords(p: VehicleParams) -> tuple[Any, Any]:
    """Lift and drag chords (m) for which the element sums equal Eqs. (23) and (21) in pure spin."""
    r, dx = blade_elements(p)
    rho = p.environment.air_density_kg_m3
    c_lift = p.hover_aero.k_wl / (0.5 * rho * float(np.sum(r**2)) * dx)
    c_drag = p.hover_aero.k_wd / (0.5 * rho * float(np.sum(r**3)) * dx)
    return c_lift, c_drag


def _wing_axes(theta: Any, side: float, sigma: float, ops: Any) -> tuple[list[Any], list[Any]]:
    """Chord (toward the leading edge) and upper-surface normal of one wing, body frame."""
    ct, st = ops.cos(theta), ops.sin(theta)
    chord = [0.0, sigma * side * ct, st]
    normal = [0.0, -sigma * side * st, ct]
    return chord, normal


def motor_thrust(u: Any, axial_freestream: Any, p: VehicleParams, freestream_effect: bool, ops: Any = NUMPY) -> Any:
    """Eq. (12)/(13): F = K_mf(V) u + c_mf(V), the thrust line interpolated in V; F >= 0."""
    m = p.motor
    v = axial_freestream if freestream_effect else m.freestream_design_m_s + 0.0 * u
    s = ops.fmin(ops.fmax(v, 0.0), 1.5 * m.freestream_ref_m_s) / m.freestream_ref_m_s
    gain = m.thrust_gain_static_n + (m.thrust_gain_ref_n - m.thrust_gain_static_n) * s
    offset = m.thrust_offset_static_n + (m.thrust_offset_ref_n - m.thrust_offset_static_n) * s
    return ops.fmax(gain * u + offset, 0.0)


def motor_torque(u: Any, p: VehicleParams, ops: Any = NUMPY) -> Any:
    """Eq. (14)/(15): tau = K_mtau u + c_mtau (>= 0, the motor does not brake)."""
    return ops.fmax(p.motor.torque_gain_nm * u + p.motor.torque_offset_nm, 0.0)


def motor_rate_rad_s(u: Any, p: VehicleParams, ops: Any = NUMPY) -> Any:
    """Propeller speed (rad/s), linear in the command (Fig. 6)."""
    return 2.0 * math.pi * ops.fmax(p.motor.rps_gain * u + p.motor.rps_offset, 0.0)


def wrench(x: Any, u: Any, p: VehicleParams, opts: ModelOptions = ModelOptions(), ops: Any = NUMPY,
           wind_world: Any = (0.0, 0.0, 0.0)) -> Wrench:
    """Built-in propulsion and aerodynamic forces and torques (no gravity, no ground contact)."""
    g = p.geometry
    rho = p.environment.air_density_kg_m3
    sigma = float(g.spin_direction)
    pos, vel, q, w = x[0:3], x[3:6], x[6:10], x[10:13]
    theta = (x[13], x[14])
    rot = rotation_matrix(q)
    v_air_b = _mat_t_vec(rot, [vel[i] - wind_world[i] for i in range(3)])
    height = pos[2]

    force = [0.0 * height, 0.0 * height, 0.0 * height]
    torque = [0.0 * height, 0.0 * height, 0.0 * height]
    parts: dict[str, Any] = {}

    def add(name: str, f: list[Any], t: list[Any]) -> None:
        for i in range(3):
            force[i] = force[i] + f[i]
            torque[i] = torque[i] + t[i]
        parts[name] = (f, t)

    sides = (-1.0, 1.0)  # port, starboard
    motor_u = (u[0], u[1])
    flap_u = (u[2], u[3])
    spins = (float(p.motor.spin_port), float(p.motor.spin_starboard))
    thrusts = []
    h_total = [0.0, 0.0, 0.0]
    weights = [handover_weight(th, p, ops) if opts.transition_model else 0.0 * th for th in theta]

    # --- motors: Eqs. (12)-(17) ---------------------------------------------------------
    for k in range(2):
        side = sides[k]
        chord, _ = _wing_axes(theta[k], side, sigma, ops)
        xm = side * g.motor_radius_m
        um = [v_air_b[0], v_air_b[1] + w[2] * xm, v_air_b[2] - w[1] * xm]
        v_axial = um[1] * chord[1] + um[2] * chord[2]
        thrust = motor_thrust(motor_u[k], v_axial, p, opts.freestream_effect, ops) if opts.motor_thrust else 0.0 * v_axial
        thrusts.append(thrust)
        f = [0.0 * thrust, thrust * chord[1], thrust * chord[2]]
        t = [0.0 * thrust, -xm * f[2], xm * f[1]]
        if opts.motor_torque:
            tq = motor_torque(motor_u[k], p, ops)
            t = [t[i] - spins[k] * tq * chord[i] for i in range(3)]
        add(f"motor_{'port' if k == 0 else 'starboard'}", f, t)
        if opts.precession:
            rate = motor_rate_rad_s(motor_u[k], p, ops) * p.motor.rotor_inertia_kg_m2 * spins[k]
            h_total = [h_total[i] + rate * chord[i] for i in range(3)]
    if opts.precession:
        gyro = _cross(w, h_total)
        add("precession", [0.0, 0.0, 0.0], [-gyro[0], -gyro[1], -gyro[2]])

    # --- hover wings: blade elements, Eqs. (18)-(21), (23), (25) ------------------------------
    r_el, dx = blade_elements(p)
    c_lift, c_drag = calibrated_chords(p)
    ge = ground_effect_ratio(height, p, opts.ground_effect, ops)
    vb = v_air_b if opts.blade_inflow else [0.0, 0.0, 0.0]
    for k in range(2):
        if not (opts.wing_lift or opts.wing_drag):
            break
        side = sides[k]
        hw = 1.0 - weights[k]
        chord, normal = _wing_axes(theta[k], side, sigma, ops)
        xn = ops.const(side * r_el)
        uy = vb[1] + w[2] * xn
        uz = vb[2] - w[1] * xn
        uc = uy * chord[1] + uz * chord[2]
        un = uy * normal[1] + uz * normal[2]
        speed = ops.sqrt(uc * uc + un * un + 1e-12)
        inv_speed = 1.0 / speed
        # Eq. (18)-(19) per element; alpha = atan2(-u_n, u_c) enters through sin and cos only.
        cl, cd, _ = parametric_coefficients(-un * inv_speed, uc * inv_speed, p.section)
        qdx = 0.5 * rho * speed * dx  # q dx / U
        a_l = qdx * c_lift * cl * ge if opts.wing_lift else 0.0 * qdx
        a_d = qdx * c_drag * cd if opts.wing_drag else 0.0 * qdx
        fy = a_l * (uc * normal[1] - un * chord[1]) - a_d * (uc * chord[1] + un * normal[1])
        fz = a_l * (uc * normal[2] - un * chord[2]) - a_d * (uc * chord[2] + un * normal[2])
        f = [0.0 * hw, hw * ops.sum(fy), hw * ops.sum(fz)]
        t = [0.0 * hw, -hw * ops.sum(xn * fz), hw * ops.sum(xn * fy)]
        add(f"wing_hover_{'port' if k == 0 else 'starboard'}", f, t)

    # --- flaps, Eqs. (26)-(27) -------------------------------------------------------------
    if opts.flaps:
        h = p.hover_aero
        wz2 = w[2] * w[2]
        for k in range(2):
            side = sides[k]
            hw = 1.0 - weights[k]
            lift = hw * h.k_fl * h.c_l_delta_flap * flap_u[k] * wz2
            drag = hw * h.k_fd * h.c_d_delta_flap * flap_u[k] * wz2
            xf = side * g.flap_radius_m
            f = [0.0 * lift, -sigma * side * drag, lift]
            add(f"flap_{'port' if k == 0 else 'starboard'}", f, [0.0 * lift, -xf * f[2], xf * f[1]])

    # --- disc drag, Eq. (24) ---------------------------------------------------------------
    if opts.disc_drag:
        hw = 1.0 - 0.5 * (weights[0] + weights[1])
        fz = -hw * p.hover_aero.k_dd * v_air_b[2] * ops.fabs(v_air_b[2])
        add("disc_drag", [0.0 * fz, 0.0 * fz, fz], [0.0 * fz, 0.0 * fz, 0.0 * fz])

    # --- transition / cruise wings, Eqs. (30)-(40) ------------------------------------------
    if opts.transition_model:
        table = load_table()
        sp = p.section
        area = g.wing_chord_m * (g.wing_tip_radius_m - g.wing_root_radius_m)
        a_prop = math.pi * (0.5 * g.propeller_diameter_m) ** 2
        r_ref = 0.5 * (g.wing_root_radius_m + g.wing_tip_radius_m)
        for k in range(2):
            side = sides[k]
            tw = weights[k]
            chord, normal = _wing_axes(theta[k], side, sigma, ops)
            xw = side * r_ref
            uy = v_air_b[1] + w[2] * xw
            uz = v_air_b[2] - w[1] * xw
            uc = uy * chord[1] + uz * chord[2]
            un = uy * normal[1] + uz * normal[2]
            v_sum = ops.sqrt(uc * uc + 2.0 * thrusts[k] / (rho * a_prop) + 1e-12)  # Eq. (30)
            alpha = ops.arctan2(-un, v_sum)  # Eq. (31)
            v2 = un * un + v_sum * v_sum  # Eq. (32)
            speed = ops.sqrt(v2)
            cl, cd = table.coefficients(alpha, ops)
            _, _, cm = parametric_coefficients(-un / speed, v_sum / speed, sp)
            delta = flap_u[k] if opts.flaps else 0.0
            cl = cl + sp.cl_delta * delta  # Eq. (36)
            cd = cd + sp.cd_delta * delta  # Eq. (37)
            cm = cm + sp.cm_delta * delta  # Eq. (38)
            qs = tw * 0.5 * rho * v2 * area  # Eqs. (33)-(35)
            lift_dir = [(v_sum * normal[i] - un * chord[i]) / speed for i in range(3)]
            drag_dir = [-(v_sum * chord[i] + un * normal[i]) / speed for i in range(3)]
            f = [qs * (cl * lift_dir[i] + cd * drag_dir[i]) for i in range(3)]  # Eq. (39)
            moment = qs * g.wing_chord_m * cm
            t = [moment * sigma * side, -xw * f[2], xw * f[1]]  # Eq. (40) + pitching moment
            add(f"wing_transition_{'port' if k == 0 else 'starboard'}", f, t)

    return Wrench(force, torque, parts)


def contact_wrench(x: Any, p: VehicleParams, ops: Any = NUMPY) -> tuple[list[Any], list[Any]]:
    """Penalty ground contact: (force in the world frame, torque in the body frame).

    A spring-damper under the skids when the CoM is below ``rest_height_m``, friction on
    horizontal motion and rotation, and a levelling torque, all scaled by the normal force.
    """
    g = p.geometry
    pos, vel, q, w = x[0:3], x[3:6], x[6:10], x[10:13]
    height = pos[2]
    rot = rotation_matrix(q)
    c = p.contact
    depth = g.rest_height_m - height
    on = ops.where(depth > 0.0, 1.0, 0.0)
    fn = on * ops.fmax(c.stiffness_n_m * depth - c.damping_n_s_m * vel[2], 0.0)
    vh = ops.sqrt(vel[0] * vel[0] + vel[1] * vel[1] + 1e-4)
    contact_f = [-c.friction_coefficient * fn * vel[0] / vh, -c.friction_coefficient * fn * vel[1] / vh, fn]
    wn = ops.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2] + 0.25)
    up_b = [rot[2][0], rot[2][1], rot[2][2]]
    level = fn / (p.rigid_body.mass_kg * p.environment.gravity_m_s2)
    contact_t = [
        -c.friction_coefficient * fn * c.spin_friction_radius_m * w[i] / wn
        + c.tilt_stiffness_nm_rad * level * (-up_b[1] if i == 0 else (up_b[0] if i == 1 else 0.0))
        for i in range(3)
    ]
    return contact_f, contact_t


def derivative(x: Any, u: Any, p: VehicleParams, opts: ModelOptions = ModelOptions(), ops: Any = NUMPY,
               extra_force_body: Any = (0.0, 0.0, 0.0), extra_torque_body: Any = (0.0, 0.0, 0.0),
               wind_world: Any = (0.0, 0.0, 0.0)) -> tuple[list[Any], list[Any]]:
    """State derivative and the body specific force (what an ideal accelerometer reads).

    Returns ``(x_dot, specific_force_body)`` as lists of scalars (NumPy floats or CasADi).
    """
    wr = wrench(x, u, p, opts, ops, wind_world)
    f_body = [wr.force_body[i] + extra_force_body[i] for i in range(3)]
    t_body = [wr.torque_body[i] + extra_torque_body[i] for i in range(3)]
    return rigid_derivative(x, u, f_body, t_body, p, opts, ops)


def rigid_derivative(x: Any, u: Any, force_body: Any, torque_body: Any, p: VehicleParams,
                     opts: ModelOptions = ModelOptions(), ops: Any = NUMPY) -> tuple[list[Any], list[Any]]:
    """Eqs. (2)-(3) and kinematics for a given body wrench; adds gravity and ground contact."""
    mass = p.rigid_body.mass_kg
    q = x[6:10]
    w = x[10:13]
    rot = rotation_matrix(q)
    if opts.ground_contact:
        contact_f, contact_t = contact_wrench(x, p, ops)
    else:
        contact_f, contact_t = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    f_body = list(force_body)
    t_body = [torque_body[i] + contact_t[i] for i in range(3)]
    f_world = _mat_vec(rot, f_body)
    grav = p.environment.gravity_m_s2 if opts.gravity else 0.0
    acc = [(f_world[i] + contact_f[i]) / mass for i in range(3)]
    acc[2] = acc[2] - grav
    inertia = p.rigid_body.inertia_kg_m2
    inertia_inv = _inertia_inverse(inertia) if _is_numeric(inertia) else _inv3(inertia)
    w_dot = rigid_body_accelerations(inertia, inertia_inv, w, t_body)
    q_dot = quaternion_derivative(q, w)
    a = p.actuators
    th_dot = []
    for k in range(2):
        if a.has_collective_servo:
            cmd = ops.fmin(ops.fmax(u[4 + k], a.wing_angle_min_rad), a.wing_angle_max_rad)
            rate = (cmd - x[13 + k]) / a.wing_time_constant_s
            th_dot.append(ops.fmin(ops.fmax(rate, -a.wing_rate_limit_rad_s), a.wing_rate_limit_rad_s))
        else:
            th_dot.append(0.0 * x[13 + k])
    specific_force = _mat_t_vec(rot, [(f_world[i] + contact_f[i]) / mass for i in range(3)])
    xdot = list(x[3:6]) + acc + q_dot + w_dot + th_dot
    return xdot, specific_force


@lru_cache(maxsize=64)
def _inertia_inverse(inertia: tuple) -> list[list[float]]:
    return np.linalg.inv(np.array(inertia, dtype=float)).tolist()


def _is_numeric(m: Any) -> bool:
    try:
        np.array(m, dtype=float)
        return True
    except (TypeError, ValueError):
        return False


def _inv3(m: Any) -> list[list[Any]]:
    a, b, c = m[0]
    d, e, f = m[1]
    g, h, i = m[2]
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    return [
        [(e * i - f * h) / det, (c * h - b * i) / det, (b * f - c * e) / det],
        [(f * g - d * i) / det, (a * i - c * g) / det, (c * d - a * f) / det],
        [(d * h - e * g) / det, (b * g - a * h) / det, (a * e - b * d) / det],
    ]


def initial_state(p: VehicleParams, position: Any = (0.0, 0.0, None), yaw_rad: float = 0.0,
                  omega_z_rad_s: float = 0.0, velocity: Any = (0.0, 0.0, 0.0)) -> np.ndarray:
    """A state at rest on its skids (or at ``position``) with heading ``yaw_rad`` (ENU, about z)."""
    x = np.zeros(NX)
    z = p.geometry.rest_height_m if position[2] is None else position[2]
    x[IP] = [position[0], position[1], z]
    x[IV] = velocity
    x[IQ] = [math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2)]
    x[IW] = [0.0, 0.0, omega_z_rad_s]
    x[ITH] = p.actuators.hover_wing_angle_rad
    return x


def derivative_numpy(x: np.ndarray, u: np.ndarray, p: VehicleParams, opts: ModelOptions = ModelOptions(),
                     extra: np.ndarray | None = None, wind_world: Any = (0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """NumPy convenience wrapper: arrays in, arrays out. ``extra`` = [F_body(3), tau_body(3)]."""
    e = np.zeros(6) if extra is None else extra
    xd, sf = derivative(list(x), list(u), p, opts, NUMPY, e[:3], e[3:], wind_world)
    return np.array([float(v) for v in xd]), np.array([float(v) for v in sf])
