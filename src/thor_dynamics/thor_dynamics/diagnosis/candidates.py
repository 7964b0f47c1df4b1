"""The library of physics candidates: what a model may have left out.

Each candidate is a formula with parameters and the signature it leaves. Three kinds:

* ``options`` — an effect the model already implements behind a :class:`ModelOptions`
  switch (disc drag, the two ground-effect forms, climb inflow, freestream thrust loss,
  precession, flaps). Offered only when the model under test has the switch off; the
  fit then uses the model variant with the switch on, its own parameters free.
* ``extra`` — a force/torque the model lacks, written here as columns of a body wrench
  linear in its parameters (constant wind, thrust asymmetry, CoM offset, products of
  inertia, precession from a motor-speed mismatch), optionally with one nonlinear
  parameter (motor lag, servo lag, topic time offset: the command is filtered or shifted and
  the wrench change follows from the model's own command Jacobian).
* ``measurement`` — not physics: IMU bias (checked against the mocap, see
  :mod:`.analysis`).

Wrench columns are body-frame [F (3), tau (3)], (N, 6, k), in N and N m per unit of the
parameter. ``ctx`` is :class:`.analysis.Context`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from scipy.signal import lfilter

from ..model import ModelOptions


@dataclass(frozen=True)
class Candidate:
    """One labelled physics candidate.

    Attributes
    ----------
    name : str
        Identifier (used in the JSON findings and the benchmark's confusion matrix).
    family : str
        Candidates of one family are alternative forms of one effect (ground effect).
    label, formula, signature : str
        What it is, the formula (paper equation where there is one), where it shows.
    kind : str
        ``options``, ``extra`` or ``measurement``.
    params : tuple of str
        Reported parameter names with units.
    options : dict
        ModelOptions changes (``options`` kind).
    new_free : tuple of str
        Model parameters the variant adds to the fit (``options`` kind).
    columns : callable
        ``columns(ctx, nl) -> (offset (N, 6) or None, cols (N, 6, k))`` (``extra`` kind).
    nonlinear : tuple or None
        (name, low, high) of one nonlinear parameter searched on a bounded interval.
    applicable : callable, optional
        ``applicable(opts, ctx) -> None or why not``.
    command_transform : callable, optional
        ``command_transform(u_fine (M, 6), nl, dt) -> u_fine'``: what the actuators apply,
        on the 1 ms grid of the rollouts (actuator-dynamics candidates). The rollouts drive
        the model with it instead of adding the candidate's wrench offset, which is only
        a first-order (command-Jacobian) form on the mocap grid.
    """

    name: str
    family: str
    label: str
    formula: str
    signature: str
    kind: str
    params: tuple[str, ...] = ()
    options: dict = field(default_factory=dict)
    new_free: tuple[str, ...] = ()
    columns: Callable[[Any, float], tuple[np.ndarray | None, np.ndarray]] | None = None
    nonlinear: tuple[str, float, float] | None = None
    applicable: Callable[[ModelOptions, Any], str | None] | None = None
    command_transform: Callable[[np.ndarray, float, float], np.ndarray] | None = None
    #: Leading parameters kept when the candidate is tried over a brief window only (None: all).
    window_params: int | None = None

    def reason_not_applicable(self, opts: ModelOptions, ctx: Any) -> str | None:
        """None when the candidate can be tested, else why not."""
        if self.kind == "options":
            for k, v in self.options.items():
                cur = getattr(opts, k)
                if cur == v or (isinstance(v, str) and cur != "off"):
                    return f"already in the model ({k} = {cur})"
        if self.applicable is not None:
            return self.applicable(opts, ctx)
        return None


# ------------------------------------------------------------------ helpers on the context

def _zero_cols(n: int, k: int) -> np.ndarray:
    return np.zeros((n, 6, k))


def lag_fine(u_fine: np.ndarray, channels: list[int], tau_s: float, dt: float) -> np.ndarray:
    """First-order lag (time constant ``tau_s``, s) of ``channels`` of a command on a fine grid.

    Exact for a zero-order-held command at the fine step ``dt`` (s); the other channels are
    returned unchanged. Starts at rest on the first command (no transient).
    """
    a = np.exp(-dt / max(tau_s, 1e-6))
    out = np.array(u_fine, dtype=float, copy=True)
    for c in channels:
        out[:, c] = lfilter([1 - a], [1, -a], u_fine[:, c], zi=[a * u_fine[0, c]])[0]
    return out


def shift_fine(u_fine: np.ndarray, channels: list[int], delta_s: float, dt: float) -> np.ndarray:
    """``channels`` of a fine-grid command delayed by ``delta_s`` (s; negative: advanced)."""
    idx = np.clip(np.arange(u_fine.shape[0]) - int(round(delta_s / dt)), 0, u_fine.shape[0] - 1)
    out = np.array(u_fine, dtype=float, copy=True)
    out[:, channels] = u_fine[idx][:, channels]
    return out


def lagged_command(ctx: Any, channels: list[int], tau_s: float) -> np.ndarray:
    """First-order lag of the recorded command, averaged over each grid interval as
    ``ctx.u`` is (:meth:`.analysis.Context.grid_average`), (N, len(channels))."""
    t_fine, u_fine = ctx.fine_command()
    return ctx.grid_average(lag_fine(u_fine, channels, tau_s, t_fine[1] - t_fine[0]))[:, channels]


def shifted_command(ctx: Any, delta_s: float) -> np.ndarray:
    """The recorded command delayed by ``delta_s`` (s; negative: advanced), grid-averaged, (N, 6)."""
    t_fine, u_fine = ctx.fine_command()
    return ctx.grid_average(shift_fine(u_fine, list(range(6)), delta_s, t_fine[1] - t_fine[0]))


def _command_change(ctx: Any, channels: list[int], new: np.ndarray) -> np.ndarray:
    du = new - ctx.u[:, channels]
    return np.einsum("nij,nj->ni", ctx.lin.d_u[:, :, channels], du)


def _motor_lag(ctx: Any, tau: float) -> tuple[np.ndarray, np.ndarray]:
    return _command_change(ctx, [0, 1], lagged_command(ctx, [0, 1], tau)), _zero_cols(ctx.n, 0)


def _servo_lag(ctx: Any, tau: float) -> tuple[np.ndarray, np.ndarray]:
    return _command_change(ctx, [2, 3], lagged_command(ctx, [2, 3], tau)), _zero_cols(ctx.n, 0)


def _time_offset(ctx: Any, delta: float) -> tuple[np.ndarray, np.ndarray]:
    chans = [0, 1, 2, 3]
    return _command_change(ctx, chans, shifted_command(ctx, delta)[:, chans]), _zero_cols(ctx.n, 0)


def _motor_lag_command(u_fine: np.ndarray, tau: float, dt: float) -> np.ndarray:
    return lag_fine(u_fine, [0, 1], tau, dt)


def _servo_lag_command(u_fine: np.ndarray, tau: float, dt: float) -> np.ndarray:
    return lag_fine(u_fine, [2, 3], tau, dt)


def _time_offset_command(u_fine: np.ndarray, delta: float, dt: float) -> np.ndarray:
    return shift_fine(u_fine, [0, 1, 2, 3], delta, dt)


def _thrust_asymmetry(ctx: Any, _nl: float) -> tuple[None, np.ndarray]:
    # propeller/motor coefficients (thrust and torque, Eqs. 12-15) scaled by (1 - eps) on the
    # port side and (1 + eps) on the starboard side at the same rotor speed: the model's
    # command Jacobian without its precession part (Eqs. 16-17 depend on speed, not thrust)
    m = ctx.p.motor
    col = np.zeros((ctx.n, 6))
    for k, sign, side, spin in ((0, -1.0, -1.0, m.spin_port), (1, 1.0, 1.0, m.spin_starboard)):
        th = ctx.x[:, 13 + k]
        chord = np.column_stack([np.zeros(ctx.n), side * ctx.p.geometry.spin_direction * np.cos(th), np.sin(th)])
        dh = m.rotor_inertia_kg_m2 * 2.0 * np.pi * m.rps_gain * spin * chord
        prec = np.zeros((ctx.n, 6))
        prec[:, 3:6] = -np.cross(ctx.rates, dh)
        col += sign * ctx.u[:, k:k + 1] * (ctx.lin.d_u[:, :, k] - prec)
    return None, col[:, :, None]


def _wind(ctx: Any, _nl: float) -> tuple[None, np.ndarray]:
    # F_world = (f_x, f_y) - D v_h - E |v_h| v_h: a steady wind's drag to second order in the
    # craft's horizontal speed (the quadratic drag of Eq. 24 in the horizontal). The linear
    # form alone fails once the wind has blown the craft to ~2 m/s: fitted to the fast part it
    # spoils the slow part (blind benchmark, effect12: F_x 3x worse on one held-out block)
    cols = _zero_cols(ctx.n, 4)
    rt = np.transpose(ctx.rot, (0, 2, 1))  # world -> body
    cols[:, 0:3, 0] = rt[:, :, 0]
    cols[:, 0:3, 1] = rt[:, :, 1]
    vh = ctx.x[:, 3:6] * np.array([1.0, 1.0, 0.0])
    cols[:, 0:3, 2] = -np.einsum("nij,nj->ni", rt, vh)
    cols[:, 0:3, 3] = -np.einsum("nij,nj->ni", rt, vh * np.linalg.norm(vh, axis=1, keepdims=True))
    return None, cols


def _com_offset(ctx: Any, _nl: float) -> tuple[None, np.ndarray]:
    f = ctx.lin.wrench[:, 0:3]
    cols = _zero_cols(ctx.n, 2)
    cols[:, 3:6, 0] = np.column_stack([np.zeros(ctx.n), -f[:, 2], f[:, 1]])  # e_x x F
    cols[:, 3:6, 1] = np.column_stack([f[:, 2], np.zeros(ctx.n), -f[:, 0]])  # e_y x F
    return None, cols


def _products_of_inertia(ctx: Any, _nl: float) -> tuple[None, np.ndarray]:
    w, wd = ctx.rates, ctx.rates_dot
    cols = _zero_cols(ctx.n, 2)
    for k, (i, j) in enumerate(((0, 2), (1, 2))):
        pm = np.zeros((3, 3))
        pm[i, j] = pm[j, i] = 1.0
        pw = w @ pm.T
        # a product of inertia missing from I needs this extra torque: P w_dot + w x P w (Eq. 3)
        cols[:, 3:6, k] = -(wd @ pm.T + np.cross(w, pw))
    return None, cols


def _precession_mismatch(ctx: Any, _nl: float) -> tuple[None, np.ndarray]:
    cols = _zero_cols(ctx.n, 1)
    im = ctx.p.motor.rotor_inertia_kg_m2
    cols[:, 3, 0] = im * np.cos(ctx.x[:, 13]) * ctx.rates[:, 2]  # Eq. (17), per rad/s of Omega_S - Omega_P
    return None, cols


def _needs_flap_motion(_opts: ModelOptions, ctx: Any) -> str | None:
    if not _opts.flaps:
        return "flaps are not in the model"
    if float(np.std(ctx.u[ctx.valid, 2:4])) < 0.01:
        return "flap command not excited"
    return None


LIBRARY: tuple[Candidate, ...] = (
    Candidate("ground_effect_cheeseman_bennett", "ground_effect", "ground effect (Cheeseman-Bennett form)",
              "L = L_inf / (1 - (R / 4z)^2), capped (docs/model.md; Eq. 25 variant)",
              "extra lift that grows as the craft nears the ground: F_z residual correlated with 1/z^2",
              "options", (), {"ground_effect": "cheeseman_bennett"}),
    Candidate("ground_effect_printed", "ground_effect", "ground effect (Eq. 25 as printed)",
              "L = L_inf / (1 - R^2 / (4 z^2)) for z/R >= 0.5, c_ge L_inf below (Eq. 25)",
              "extra lift growing steeply near z = R/2: F_z residual correlated with altitude",
              "options", ("c_ge [-]",), {"ground_effect": "printed"}, ("hover_aero.c_ge",)),
    Candidate("disc_drag", "disc_drag", "disc drag", "F_z,body = -k_dd v_z |v_z| (Eq. 24)",
              "vertical force opposing vertical speed, quadratic: F_z residual odd in vel_z",
              "options", ("k_dd [N s^2/m^2]",), {"disc_drag": True}, ("hover_aero.k_dd",)),
    Candidate("climb_inflow", "climb_inflow", "climb-inflow lift loss (blade elements see v)",
              "alpha_i = atan2(-u_n, u_c) with u = v + omega x r per element (Eqs. 18-20, blade_inflow)",
              "lift lost in climb, gained in descent, linear in vel_z x omega_z; roll/pitch damping",
              "options", (), {"blade_inflow": True}),
    Candidate("freestream_thrust_loss", "freestream_thrust_loss", "freestream thrust loss of the motors",
              "F = K_mf(V) u + c_mf(V), V the axial freestream (Eqs. 12-13, Fig. 6)",
              "motor thrust varies with omega_z (motor airspeed): omega_z residual vs spin rate",
              "options", (), {"freestream_effect": True}),
    Candidate("precession", "precession", "rotor precession (gyroscopic torque)",
              "tau = -omega x sum h_m, h_m = I_m Omega_m c_m (Eqs. 16-17)",
              "roll/pitch torque proportional to body rates and motor speed", "options", (), {"precession": True}),
    Candidate("flaps", "flaps", "flap lift and drag", "L_f = k_fl C_ld u w_z^2, D_f = k_fd C_dd u w_z^2 (Eqs. 26-27)",
              "vertical force and yaw torque following the flap command", "options", ("k_fl", "k_fd"),
              {"flaps": True}, ("hover_aero.k_fl", "hover_aero.k_fd")),
    Candidate("precession_mismatch", "precession_mismatch", "precession from a motor-speed mismatch",
              "tau_x = I_m cos(theta) (Omega_S - Omega_P) omega_z (Eq. 17, configuration A)",
              "body-x torque proportional to omega_z: attitude drifts (coning)",
              "extra", ("dOmega [rad/s]",), columns=_precession_mismatch),
    Candidate("thrust_asymmetry", "thrust_asymmetry", "thrust asymmetry between the motors",
              "thrust and torque of the port motor x (1 - eps), starboard x (1 + eps), same speed (Eqs. 12-15)",
              "body-y torque and in-plane force growing with throttle: attitude coning",
              "extra", ("eps [-]",), columns=_thrust_asymmetry),
    Candidate("com_offset", "body_fixed_torque", "centre-of-mass offset", "tau = d x F_body, d = (d_x, d_y, 0)",
              "body-fixed roll/pitch torque proportional to lift", "extra", ("d_x [m]", "d_y [m]"), columns=_com_offset),
    Candidate("products_of_inertia", "body_fixed_torque", "products of inertia",
              "I_xz, I_yz in Eq. (3): extra torque P w_dot + w x P w",
              "body-fixed roll/pitch torque proportional to omega_z^2", "extra", ("I_xz [kg m^2]", "I_yz [kg m^2]"),
              columns=_products_of_inertia),
    Candidate("constant_wind", "constant_wind", "constant wind (horizontal drag toward the wind)",
              "F_world = (f_x, f_y, 0) - D v_h - E |v_h| v_h: the drag of a steady wind, to second order in the "
              "craft's horizontal speed v_h",
              "horizontal drift in the world frame that slows as the craft approaches the wind speed",
              "extra", ("f_x [N]", "f_y [N]", "D [N s/m]", "E [N s^2/m^2]"), columns=_wind, window_params=2),
    Candidate("motor_lag", "actuator_dynamics", "motor (ESC) lag", "u_eff' = (u - u_eff) / tau",
              "omega_z responds late to throttle steps", "extra", ("tau_motor [s]",), columns=_motor_lag,
              nonlinear=("tau_motor [s]", 0.003, 0.4), command_transform=_motor_lag_command),
    Candidate("servo_lag", "actuator_dynamics", "flap servo lag", "delta_eff' = (delta - delta_eff) / tau",
              "flap effects late after flap steps", "extra", ("tau_servo [s]",), columns=_servo_lag,
              nonlinear=("tau_servo [s]", 0.003, 0.4), applicable=_needs_flap_motion,
              command_transform=_servo_lag_command),
    # its own family: a log clock offset and an ESC lag are different physics that a flight can
    # have both of (blind benchmark seed 11 effect26); the selection tests the second on top of
    # the first and reports them "ambiguous between ..." when it does not pass there
    Candidate("time_offset", "time_offset", "actuator topic time offset", "u_true(t) = u_recorded(t - delta)",
              "responses early or late by a constant delay", "extra", ("delta [s]",), columns=_time_offset,
              nonlinear=("delta [s]", -0.2, 0.2), command_transform=_time_offset_command),
)

#: Not physics: checked against the mocap before the fit (analysis.imu_consistency).
IMU_BIAS = Candidate("imu_bias", "imu_bias", "IMU bias", "gyro = omega + b_g, accel = f + b_a",
                     "constant body-frame offset between the IMU and the mocap-derived rates/specific force",
                     "measurement", ("b_g [rad/s] (3)", "b_a [m/s^2] (3)"))


def by_name(name: str) -> Candidate:
    for c in LIBRARY + (IMU_BIAS,):
        if c.name == name:
            return c
    raise KeyError(name)
