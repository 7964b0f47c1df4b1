"""Stage 4: the candidate library: what a model may have left out, as data.

A :class:`Candidate` is a formula with parameters, written for any vehicle description
(:class:`~thor_dynamics.monocopter.MonocopterDescription`) where the physics allows: its
body-wrench columns per unit of each parameter (N, 6, k), optionally an offset (N, 6),
at most one nonlinear parameter searched on an interval, the physical bound of each
parameter (used to decide which parameters a flight can identify: a parameter whose
Cramér-Rao bound exceeds its physical bound is fixed, not fitted), nested sub-forms, the
regimes it belongs to and the measurements it needs.

Kinds:

* ``wrench`` — a force/torque the model lacks (wind, CoM offset, ...);
* ``switch`` — an effect the model implements behind a switch that is off (THOR's disc drag,
  ground effect, climb inflow, ...): the wrench change of switching it on, with a strength
  (nominal 1) and the parameters it brings;
* ``actuator`` — the command the actuators apply differs from the recorded one (lag, delay):
  the wrench change through the model's command Jacobian.

``ctx`` below is :class:`.engine.Setup`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from scipy.signal import lfilter

Columns = tuple["np.ndarray | None", np.ndarray]


@dataclass(frozen=True)
class Candidate:
    """One physics candidate.

    Attributes
    ----------
    name, family, label, formula, signature : str
        Identifier, the effect it is a form of, what it is, its formula (paper equation where
        there is one), where it shows.
    kind : str
        ``wrench``, ``switch`` or ``actuator``.
    params : tuple of str
        Parameter names with units, in the order of the columns.
    bounds : tuple of float or callable
        Physical bound of each parameter (same unit), or ``bounds(ctx) -> tuple``.
    subforms : tuple of int
        Numbers of leading parameters that form nested sub-forms (e.g. the wind: force only,
        force and linear drag, all). Default: all parameters only.
    columns : callable
        ``columns(ctx, nl) -> (offset (N, 6) or None, cols (N, 6, k))``, body frame.
    nonlinear : (name, low, high) or None
    regimes : tuple of str
        HOVER, TRANSITION, CRUISE.
    needs : tuple of str
        Channels that must be assessable (e.g. ``force_x_world``), ``attitude``, ``gyro``,
        ``battery``, ``two_motors``, ``flaps``, ``thor``.
    switch : str
        The predictor switch (``switch`` kind).
    command_transform : callable, optional
        ``(u_fine (M, nu), nl, dt, ctx) -> u_fine'`` for actuator candidates (rollouts).
    """

    name: str
    family: str
    label: str
    formula: str
    signature: str
    kind: str
    params: tuple[str, ...]
    bounds: Any
    columns: Callable[[Any, float], Columns] | None = None
    subforms: tuple[int, ...] = ()
    nonlinear: tuple[str, float, float] | None = None
    regimes: tuple[str, ...] = ("HOVER",)
    needs: tuple[str, ...] = ()
    switch: str = ""
    command_transform: Callable[..., np.ndarray] | None = None

    def bound_values(self, ctx: Any) -> tuple[float, ...]:
        return tuple(self.bounds(ctx)) if callable(self.bounds) else tuple(self.bounds)

    def forms(self) -> tuple[int, ...]:
        return self.subforms or (len(self.params),)


def _zero(n: int, k: int) -> np.ndarray:
    return np.zeros((n, 6, k))


def _weight(ctx: Any) -> float:
    return ctx.vehicle.mass_kg * ctx.vehicle.gravity_m_s2


# ----------------------------------------------------------------------------- wrench forms

def _constant_force(ctx: Any, _nl: float) -> Columns:
    # F_world = (f_x, f_y) - D v_h - E |v_h| v_h: a steady wind's drag to second order in the
    # craft's horizontal speed v_h (the quadratic drag of Eq. 24 in the horizontal)
    cols = _zero(ctx.n, 4)
    rt = np.transpose(ctx.rot, (0, 2, 1))
    cols[:, 0:3, 0] = rt[:, :, 0]
    cols[:, 0:3, 1] = rt[:, :, 1]
    vh = ctx.flight.velocity * np.array([1.0, 1.0, 0.0])
    cols[:, 0:3, 2] = -np.einsum("nij,nj->ni", rt, vh)
    cols[:, 0:3, 3] = -np.einsum("nij,nj->ni", rt, vh * np.linalg.norm(vh, axis=1, keepdims=True))
    return None, cols


def _vertical_force(ctx: Any, _nl: float) -> Columns:
    cols = _zero(ctx.n, 1)
    cols[:, 0:3, 0] = np.transpose(ctx.rot, (0, 2, 1))[:, :, 2]
    return None, cols


def _com_offset(ctx: Any, _nl: float) -> Columns:
    f = ctx.lin.wrench[:, 0:3]
    cols = _zero(ctx.n, 2)
    cols[:, 3:6, 0] = np.column_stack([np.zeros(ctx.n), -f[:, 2], f[:, 1]])  # e_x x F
    cols[:, 3:6, 1] = np.column_stack([f[:, 2], np.zeros(ctx.n), -f[:, 0]])  # e_y x F
    return None, cols


def _products_of_inertia(ctx: Any, _nl: float) -> Columns:
    # w_dot smoothed once more: the measured torque I w_dot carries the same derivative of the
    # gyro noise, which a column P w_dot would otherwise fit (errors in the variables)
    from .flight import smooth

    w, wd = ctx.rates, smooth(ctx.rates_dot, ctx.flight.smoother.torque)
    cols = _zero(ctx.n, 2)
    for k, (i, j) in enumerate(((0, 2), (1, 2))):
        pm = np.zeros((3, 3))
        pm[i, j] = pm[j, i] = 1.0
        # a product of inertia missing from I needs this extra torque: P w_dot + w x P w (Eq. 3)
        cols[:, 3:6, k] = -(wd @ pm.T + np.cross(w, w @ pm.T))
    return None, cols


def _motor_gain_column(ctx: Any, k: int) -> np.ndarray:
    """Body wrench (N, 6) of motor k's command-proportional thrust and reaction torque: its
    command Jacobian times its command, without the precession part (Eqs. 16-17 follow the
    rotor speed, which a gain change at the same command does not move)."""
    v = ctx.vehicle
    m = v.motors[k]
    j = v.actuator_names.index(m.actuator)
    d = ctx.lin.d_u[:, :, j].copy()
    if v.thor is not None and ctx.opts_precession and k < 2:
        p = v.thor
        th = ctx.x[:, 13 + k]
        side = -1.0 if k == 0 else 1.0
        chord = np.column_stack([np.zeros(ctx.n), side * p.geometry.spin_direction * np.cos(th), np.sin(th)])
        spin = p.motor.spin_port if k == 0 else p.motor.spin_starboard
        dh = p.motor.rotor_inertia_kg_m2 * 2.0 * np.pi * p.motor.rps_gain * spin * chord
        d[:, 3:6] -= -np.cross(ctx.rates, dh)
    return d * ctx.u[:, j:j + 1]


def _thrust_columns(ctx: Any) -> np.ndarray:
    """Body wrench (N, 6) of all motors' command-proportional thrust and reaction torque (the
    gain K of thrust K u + c scaled: what a weaker battery or a worn propeller changes)."""
    return sum((_motor_gain_column(ctx, k) for k in range(len(ctx.vehicle.motors))), np.zeros((ctx.n, 6)))


def _thrust_drift(ctx: Any, _nl: float) -> Columns:
    # thrust x (1 + a s + b s^2), s the normalised time (or battery voltage) of the flight
    if ctx.flight.battery_v is not None:
        v = ctx.flight.battery_v
        s = (v - np.mean(v[ctx.mask])) / max(float(np.mean(v[ctx.mask])), 1e-6)
    else:
        t = ctx.flight.t
        tm = t[ctx.mask]
        s = (t - tm.mean()) / max(tm.max() - tm.min(), 1e-6)
    th = _thrust_columns(ctx)
    cols = _zero(ctx.n, 2)
    cols[:, :, 0] = th * s[:, None]
    cols[:, :, 1] = th * (s * s - np.mean(s[ctx.mask] ** 2))[:, None]
    return None, cols


def _thrust_asymmetry(ctx: Any, _nl: float) -> Columns:
    # motor gains x (1 - eps) on the first motor (port) and (1 + eps) on the second, same speed
    col = _motor_gain_column(ctx, 1) - _motor_gain_column(ctx, 0)
    return None, col[:, :, None]


def _precession_mismatch(ctx: Any, _nl: float) -> Columns:
    p = ctx.vehicle.thor
    cols = _zero(ctx.n, 1)
    cols[:, 3, 0] = p.motor.rotor_inertia_kg_m2 * np.cos(ctx.x[:, 13]) * ctx.rates[:, 2]  # Eq. (17) per rad/s
    return None, cols


def _ground_effect_lumped(ctx: Any, _nl: float) -> Columns:
    # Cheeseman-Bennett: lift x 1 / (1 - (R / 4z)^2), capped at 2; strength s on (ratio - 1)
    v = ctx.vehicle
    r = max(abs(w.radius_m) for w in v.wings) * 2.0
    z = np.maximum(ctx.flight.position[:, 2], 1e-3)
    ratio = np.minimum(1.0 / np.maximum(1.0 - (r / (4 * z)) ** 2, 0.5), 2.0)
    cols = _zero(ctx.n, 1)
    cols[:, :, 0] = ctx.lift_part * (ratio - 1.0)[:, None]
    return None, cols


def _disc_drag_lumped(ctx: Any, _nl: float) -> Columns:
    vz = ctx.flight.velocity[:, 2]
    cols = _zero(ctx.n, 1)
    cols[:, 0:3, 0] = np.transpose(ctx.rot, (0, 2, 1))[:, :, 2] * (-vz * np.abs(vz))[:, None]
    return None, cols


def _climb_inflow_lumped(ctx: Any, _nl: float) -> Columns:
    # blade-element inflow: the angle of attack drops by v_z / (omega r) in climb, the lift by
    # about C_l_alpha / C_l of that: a lift change proportional to -v_z omega_z (Eqs. 18-20)
    vz = ctx.flight.velocity[:, 2]
    wz = np.abs(np.nan_to_num(ctx.rates[:, 2]))
    cols = _zero(ctx.n, 1)
    cols[:, 2, 0] = -vz * wz
    return None, cols


# ----------------------------------------------------------------------------- actuators

def lag_fine(u_fine: np.ndarray, channels: list[int], tau_s: float, dt: float) -> np.ndarray:
    """First-order lag (time constant ``tau_s``) of ``channels`` of a zero-order-held command."""
    a = math.exp(-dt / max(tau_s, 1e-6))
    out = np.array(u_fine, dtype=float, copy=True)
    for c in channels:
        out[:, c] = lfilter([1 - a], [1, -a], u_fine[:, c], zi=[a * u_fine[0, c]])[0]
    return out


def shift_fine(u_fine: np.ndarray, channels: list[int], delta_s: float, dt: float) -> np.ndarray:
    """``channels`` delayed by ``delta_s`` (s; negative: advanced)."""
    idx = np.clip(np.arange(u_fine.shape[0]) - int(round(delta_s / dt)), 0, u_fine.shape[0] - 1)
    out = np.array(u_fine, dtype=float, copy=True)
    out[:, channels] = u_fine[idx][:, channels]
    return out


def _motor_channels(ctx: Any) -> list[int]:
    return [ctx.vehicle.actuator_names.index(m.actuator) for m in ctx.vehicle.motors]


def _flap_channels(ctx: Any) -> list[int]:
    return [ctx.vehicle.actuator_names.index(f.actuator) for f in ctx.vehicle.flaps]


def _command_change(ctx: Any, channels: list[int], new_fine: np.ndarray) -> np.ndarray:
    du = ctx.grid_average(new_fine)[:, channels] - ctx.u[:, channels]
    return np.einsum("nij,nj->ni", ctx.lin.d_u[:, :, channels], du)


def _motor_lag(ctx: Any, tau: float) -> Columns:
    t, u = ctx.fine_command()
    ch = _motor_channels(ctx)
    return _command_change(ctx, ch, lag_fine(u, ch, tau, t[1] - t[0])), _zero(ctx.n, 0)


def _servo_lag(ctx: Any, tau: float) -> Columns:
    t, u = ctx.fine_command()
    ch = _flap_channels(ctx)
    return _command_change(ctx, ch, lag_fine(u, ch, tau, t[1] - t[0])), _zero(ctx.n, 0)


def _time_offset(ctx: Any, delta: float) -> Columns:
    t, u = ctx.fine_command()
    ch = _motor_channels(ctx) + _flap_channels(ctx)
    return _command_change(ctx, ch, shift_fine(u, ch, delta, t[1] - t[0])), _zero(ctx.n, 0)


def _motor_lag_cmd(u: np.ndarray, tau: float, dt: float, ctx: Any) -> np.ndarray:
    return lag_fine(u, _motor_channels(ctx), tau, dt)


def _servo_lag_cmd(u: np.ndarray, tau: float, dt: float, ctx: Any) -> np.ndarray:
    return lag_fine(u, _flap_channels(ctx), tau, dt)


def _time_offset_cmd(u: np.ndarray, delta: float, dt: float, ctx: Any) -> np.ndarray:
    return shift_fine(u, _motor_channels(ctx) + _flap_channels(ctx), delta, dt)


# ----------------------------------------------------------------------------- cruise

#: Gauss-Newton steps of the cruise wind's linearisation point and the change (m/s) that ends them.
WIND_ITERATIONS = 8
WIND_TOLERANCE_M_S = 1e-3


def cruise_wind_point(ctx: Any, iterations: int = WIND_ITERATIONS,
                      tol: float = WIND_TOLERANCE_M_S) -> tuple[np.ndarray, np.ndarray]:
    """The horizontal wind (w_x, w_y), m/s, the cruise wind is linearised at, and the model's
    body wrench at zero wind (N, 6) the estimate started from: the equation-error
    estimate of the wind through the model itself, W(v - w) - W(v), on top of the segment's
    recalibration and nuisance columns, by Gauss-Newton from zero (each step linearised at the
    last estimate, the nonlinear remainder an offset). The rows are weighted by each channel's
    robust spread about its 1 s mean (white: the point need only be near the estimate; the
    selection's own fit around it, under its noise model, gives the value).

    Why not at zero: the cruise trim's angle of attack (11.4-12.7 deg on THOR-Mini's orbit) sits
    on the section table's nodes, and the table is piecewise linear: at 12 deg the drag slope
    falls from 0.058 to 0.018 per deg, at 11 deg the lift slope turns from -0.02 to +0.04 per deg.
    A wind of 0.4 m/s moves the angle of attack by +-0.7 deg once per orbit, across a node on
    most samples, so the tangent at zero wind is not the wind's wrench: at the measured states
    of the 0.4 m/s orbit (seed 20) it is 0.11 N rms off in force_y_world (of 0.36) and 0.005 N m
    in torque_y (of 0.004), and fitted to the exact wind wrench, noise-free, it returns
    (0.31, 0.17) for (0.32, 0.24); linearised at the wind, (0.320, 0.240)."""
    from .estimation import ArNoise, solve, whiten_problem
    from .flight import smooth

    pr = ctx.base_problem()
    k = max(3, int(round(1.0 / ctx.flight.dt)))
    noise: dict[int, ArNoise] = {}
    for c in pr.channels:
        hf = (pr.target[:, c] - smooth(pr.target[:, c:c + 1], np.ones(k) / k)[:, 0])[pr.mask]
        noise[c] = ArNoise(np.zeros(0), max(float(1.4826 * np.median(np.abs(hf - np.median(hf)))), 1e-9))
    bound = np.array(by_name("cruise_wind").bound_values(ctx)[:2], dtype=float)
    still, j_still = ctx.pred.wind_response(ctx.x, ctx.u, np.zeros(3))
    w = np.zeros(2)
    wk, jk = still, j_still
    for _ in range(max(iterations, 1)):
        off = wk - still - np.einsum("nij,j->ni", jk[:, :, 0:2], w)
        p2 = pr.with_columns(ctx.observe(off), ctx.observe(jk[:, :, 0:2]), ["w_x", "w_y"])
        wh = whiten_problem(p2, noise)
        # columns the segment does not move (the hover-only calibration parameters in cruise)
        fixed = np.linalg.norm(wh.x, axis=0) <= 1e-12 * max(float(np.max(np.linalg.norm(wh.x, axis=0))), 1e-300)
        new = np.clip(solve(wh, p2.names, fixed=fixed, prior=p2.prior).params[-2:], -bound, bound)
        done = float(np.max(np.abs(new - w))) < tol
        w = new
        if done:
            break
        wk, jk = ctx.pred.wind_response(ctx.x, ctx.u, np.array([w[0], w[1], 0.0]))
    return w, still


def _cruise_wind(ctx: Any, _nl: float) -> Columns:
    # a steady wind in the world frame through the model's own aerodynamics, W(v - w) - W(v),
    # as columns exact at the flight's wind w0 (cruise_wind_point) with no offset (the selection
    # tests a candidate's columns alone): along w0 the secant (W(v - w0) - W(v)) / |w0|, across
    # it the tangent there. At zero wind (w0 = 0) both are the tangent, the model's d_wind.
    cols = _zero(ctx.n, 2)
    if not hasattr(ctx.pred, "wind_response"):
        cols[:, :, 0:2] = ctx.lin.d_wind[:, :, 0:2]
        return None, cols
    w0, wz = cruise_wind_point(ctx)
    speed = float(np.hypot(w0[0], w0[1]))
    if speed == 0.0:
        cols[:, :, 0:2] = ctx.lin.d_wind[:, :, 0:2]
        return None, cols
    along = w0 / speed
    across = np.array([-along[1], along[0]])
    ww, jw = ctx.pred.wind_response(ctx.x, ctx.u, np.array([w0[0], w0[1], 0.0]))
    secant = (ww - wz) / speed
    tangent = np.einsum("nij,j->ni", jw[:, :, 0:2], across)
    cols[:, :, 0:2] = secant[:, :, None] * along[None, None, :] + tangent[:, :, None] * across[None, None, :]
    return None, cols


#: Width of the NACA 0012 table's lift break (9 -> 10 deg) and the band either side of its middle
#: where the cruise section candidate has no columns (see ``_cruise_lift_curve``).
BREAK_WIDTH_RAD = math.radians(1.0)
BREAK_BAND_RAD = math.radians(1.5)


def section_stall_angle_rad(table: Any) -> float:
    """The cruise section's stall angle: the last angle before its C_l first falls (the
    Sheldahl-Klimas NACA 0012 table: 9 deg, C_l 0.85 -> 0.13 at 10 deg)."""
    drop = np.flatnonzero(np.diff(table.cl) < 0)
    return float(table.alpha_rad[drop[0]]) if drop.size else float(table.alpha_rad[-1])


def _cruise_lift_curve(ctx: Any, _nl: float) -> Columns:
    # the cruise section's data off (Eqs. 33-36): C_l = (1 + k_L) c_l(alpha) (the lift-curve
    # slope scaled; the whole curve, as the trim is past the table's stall), and the stall at
    # alpha_s + d_alpha_s: past it, c_l and c_d are the table's at |alpha| - d_alpha_s (the lift
    # break and the drag rise move together), so per unit d_alpha_s they change by minus the
    # table's slope there. The delta at the break itself is left out: a flight crosses it in
    # an instant. Both through the model's own wrench per unit C_l and C_d of each wing.
    from ..section import load_table

    cs = ctx.pred.cruise_section(ctx.x, ctx.u)
    table = load_table()
    a = np.abs(cs.alpha_rad)
    sgn = np.sign(cs.alpha_rad)
    h = math.radians(0.1)
    cl = sgn * np.interp(a, table.alpha_rad, table.cl)
    dcl = sgn * (np.interp(a + h, table.alpha_rad, table.cl) - np.interp(a - h, table.alpha_rad, table.cl)) / (2 * h)
    dcd = (np.interp(a + h, table.alpha_rad, table.cd) - np.interp(a - h, table.alpha_rad, table.cd)) / (2 * h)
    a_s = section_stall_angle_rad(table)
    past = a > a_s
    # across the break (C_l 0.85 -> 0.13 between 9 and 10 deg) the columns would follow the
    # alpha of the state estimate, which in a fast transient is a few tenths of a degree off:
    # there the candidate says nothing
    sure = np.abs(a - (a_s + 0.5 * BREAK_WIDTH_RAD)) > BREAK_BAND_RAD
    cols = _zero(ctx.n, 2)
    for k in range(2):
        cols[:, :, 0] += cs.lift[:, :, k] * (cl[:, k] * sure[:, k])[:, None]
        cols[:, :, 1] -= (cs.lift[:, :, k] * dcl[:, k, None] + cs.drag[:, :, k] * dcd[:, k, None]) * \
            (past[:, k] & sure[:, k])[:, None]
    return None, cols


# ----------------------------------------------------------------------------- bounds

def _force_bounds(ctx: Any) -> tuple[float, ...]:
    w = _weight(ctx)
    return (0.1 * w, 0.1 * w, 0.5 * ctx.vehicle.mass_kg, 0.5 * ctx.vehicle.mass_kg)


def _com_bounds(ctx: Any) -> tuple[float, ...]:
    r = max(abs(w.radius_m) for w in ctx.vehicle.wings)
    return (0.05 * r, 0.05 * r)


def _poi_bounds(ctx: Any) -> tuple[float, ...]:
    i = ctx.vehicle.inertia
    return (0.2 * float(i[2, 2]), 0.2 * float(i[2, 2]))


LIBRARY: tuple[Candidate, ...] = (
    Candidate("constant_wind", "constant_wind", "steady horizontal force (a wind, a draught)",
              "F_world = (f_x, f_y, 0) - D v_h - E |v_h| v_h: a steady wind's drag to second order in the craft's "
              "horizontal speed v_h", "horizontal drift in the world frame that the position loop holds with a tilt",
              "wrench", ("f_x [N]", "f_y [N]", "D [N s/m]", "E [N s^2/m^2]"), _force_bounds, _constant_force,
              subforms=(2, 3, 4), needs=("force_x_world", "force_y_world")),
    Candidate("vertical_force", "weight_mismatch", "unmodelled vertical force (a weight mismatch, a payload)",
              "F_world = (0, 0, f_z)", "constant vertical force: throttle trim off at every spin rate", "wrench",
              ("f_z [N]",), lambda ctx: (0.2 * _weight(ctx),), _vertical_force, needs=("force_z_world",)),
    Candidate("thrust_drift", "thrust_drift", "thrust drifting over the flight (battery sag, motor heating)",
              "thrust x (1 + a s + b (s^2 - <s^2>)), s = (V - <V>)/<V> when the battery is logged, else normalised time",
              "throttle trim that drifts: vertical force and spin torque residuals trending with time",
              "wrench", ("a [-]", "b [-]"), (0.3, 0.3), _thrust_drift, subforms=(1, 2)),
    Candidate("com_offset", "body_fixed_torque", "centre-of-mass offset", "tau = d x F_body, d = (d_x, d_y, 0)",
              "body-fixed roll/pitch torque proportional to the lift", "wrench", ("d_x [m]", "d_y [m]"), _com_bounds,
              _com_offset, needs=("torque_x_body", "torque_y_body")),
    Candidate("products_of_inertia", "body_fixed_torque", "products of inertia",
              "I_xz, I_yz in Eq. (3): extra torque P w_dot + w x P w",
              "body-fixed roll/pitch torque proportional to omega_z^2", "wrench", ("I_xz [kg m^2]", "I_yz [kg m^2]"),
              _poi_bounds, _products_of_inertia, needs=("torque_x_body", "torque_y_body")),
    Candidate("precession_mismatch", "precession_mismatch", "precession from a motor-speed mismatch",
              "tau_x = I_m cos(theta) (Omega_S - Omega_P) omega_z (Eq. 17, configuration A)",
              "body-x torque proportional to omega_z", "wrench", ("dOmega [rad/s]",), (200.0,), _precession_mismatch,
              needs=("torque_x_body", "thor")),
    Candidate("thrust_asymmetry", "thrust_asymmetry", "thrust asymmetry between the motors",
              "thrust and torque per unit command of the first motor x (1 - eps), the second x (1 + eps), same speed "
              "(Eqs. 12-15)",
              "body torque and in-plane force growing with throttle", "wrench", ("eps [-]",), (0.2,),
              _thrust_asymmetry, regimes=("HOVER", "CRUISE"), needs=("torque_x_body", "torque_y_body", "two_motors")),
    Candidate("ground_effect", "ground_effect", "ground effect (Cheeseman-Bennett form)",
              "L = L_inf / (1 - (R / 4z)^2), capped at 2 (Eq. 25 variant); strength s",
              "extra lift growing as the craft nears the ground", "wrench", ("s [-]",), (2.0,), _ground_effect_lumped,
              needs=("force_z_world", "lumped")),
    Candidate("disc_drag", "disc_drag", "disc drag", "F_z = -k_dd v_z |v_z| (Eq. 24)",
              "vertical force opposing vertical speed, quadratic", "wrench", ("k_dd [N s^2/m^2]",),
              lambda ctx: (20.0 * ctx.vehicle.mass_kg,), _disc_drag_lumped, needs=("force_z_world", "lumped")),
    Candidate("climb_inflow", "climb_inflow", "climb-inflow lift loss",
              "dL = -k_ci v_z omega_z (the blade elements see the climb speed, Eqs. 18-20)",
              "lift lost in climb, gained in descent, proportional to v_z omega_z", "wrench", ("k_ci [N s^2/m]",),
              lambda ctx: (5.0 * _weight(ctx) / max(ctx.vehicle.hover_spin_rad_s, 1.0),), _climb_inflow_lumped,
              needs=("force_z_world", "lumped")),
    Candidate("motor_lag", "actuator_dynamics", "motor (ESC) lag", "u_eff' = (u - u_eff) / tau",
              "responses late after throttle changes", "actuator", ("tau_motor [s]",), (), _motor_lag,
              nonlinear=("tau_motor [s]", 0.003, 0.4), command_transform=_motor_lag_cmd),
    Candidate("servo_lag", "actuator_dynamics", "flap servo lag", "delta_eff' = (delta - delta_eff) / tau",
              "flap effects late after flap changes", "actuator", ("tau_servo [s]",), (), _servo_lag,
              nonlinear=("tau_servo [s]", 0.003, 0.4), needs=("flaps",), command_transform=_servo_lag_cmd),
    Candidate("time_offset", "time_offset", "actuator topic time offset", "u_true(t) = u_recorded(t - delta)",
              "responses early or late by a constant delay", "actuator", ("delta [s]",), (), _time_offset,
              nonlinear=("delta [s]", -0.2, 0.2), command_transform=_time_offset_cmd),
    Candidate("cruise_wind", "constant_wind", "steady wind in cruise",
              "v_air = v - (w_x, w_y, 0) in every aerodynamic term (Eqs. 30-40)",
              "airspeed and sideslip offsets that turn with the heading", "wrench", ("w_x [m/s]", "w_y [m/s]"),
              (8.0, 8.0), _cruise_wind, regimes=("CRUISE",), needs=("thor",)),
    Candidate("cruise_lift_curve", "cruise_section", "cruise wing section data off (lift-curve slope, stall angle)",
              "C_l = (1 + k_L) c_l(alpha) (Eq. 36); past the stall c_l, c_d at |alpha| - d_alpha_s (the stall at "
              "alpha_s + d_alpha_s, alpha_s = 9 deg in the NACA 0012 table); Eqs. 33-34, 39-40",
              "lift and drag at the trim angle of attack off, turning with the wings", "wrench",
              # the stall shift is fixed (sub-form k_L only): past the stall a translated section is,
              # at the orbit's nearly constant trim (11.4-12.4 deg), an angle-of-attack offset, the
              # signature of the mocap's roll/pitch misalignment; only the start transient separates
              # them, where the model is least certain (docs/diagnosis.md)
              ("k_L [-]", "d_alpha_s [rad]"), (0.5, math.radians(4.0)), _cruise_lift_curve, subforms=(1,),
              regimes=("CRUISE",), needs=("thor",)),
)

#: THOR's model switches as candidates (kind ``switch``): name -> (family, label, formula, signature, params, bounds).
SWITCHES: dict[str, tuple] = {
    "ground_effect_cheeseman_bennett": ("ground_effect", "ground effect (Cheeseman-Bennett form)",
                                        "L = L_inf / (1 - (R / 4z)^2), capped (Eq. 25 variant); strength s",
                                        "extra lift growing as the craft nears the ground", ("s [-]",), (2.0,)),
    "ground_effect_printed": ("ground_effect", "ground effect (Eq. 25 as printed)",
                              "L = L_inf / (1 - R^2 / (4 z^2)) for z/R >= 0.5, c_ge L_inf below (Eq. 25); strength s",
                              "extra lift growing steeply near z = R/2", ("s [-]", "c_ge [-]"), (2.0, 2.0)),
    "disc_drag": ("disc_drag", "disc drag", "F_z,body = -k_dd v_z |v_z| (Eq. 24)",
                  "vertical force opposing vertical speed, quadratic", ("k_dd [N s^2/m^2]",), (20.0,)),
    "climb_inflow": ("climb_inflow", "climb-inflow lift loss (blade elements see v)",
                     "alpha_i = atan2(-u_n, u_c) with u = v + omega x r per element (Eqs. 18-20); strength s",
                     "lift lost in climb, gained in descent; roll/pitch damping", ("s [-]",), (2.0,)),
    "freestream_thrust_loss": ("freestream_thrust_loss", "freestream thrust loss of the motors",
                               "F = K_mf(V) u + c_mf(V), V the axial freestream (Eqs. 12-13, Fig. 6); strength s",
                               "motor thrust varies with the motor airspeed", ("s [-]",), (2.0,)),
    "precession": ("precession", "rotor precession (gyroscopic torque)",
                   "tau = -omega x sum h_m, h_m = I_m Omega_m c_m (Eqs. 16-17); strength s",
                   "roll/pitch torque proportional to body rates and motor speed", ("s [-]",), (2.0,)),
    "flaps": ("flaps", "flap lift and drag", "L_f = k_fl C_ld u w_z^2, D_f = k_fd C_dd u w_z^2 (Eqs. 26-27)",
              "vertical force and yaw torque following the flap command", ("k_fl", "k_fd"), (1e-3, 1e-3)),
}


def switch_candidate(name: str) -> Candidate:
    fam, label, formula, sig, params, bounds = SWITCHES[name]
    return Candidate(name, fam, label, formula, sig, "switch", params, bounds, switch=name, needs=("force_z_world",))


def by_name(name: str) -> Candidate:
    for c in LIBRARY:
        if c.name == name:
            return c
    if name in SWITCHES:
        return switch_candidate(name)
    raise KeyError(name)
