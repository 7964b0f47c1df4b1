"""Body-rate bounds for FT-b from what the actuators can deliver (Sec. 3.3: rates assumed controllable).

FT-b starts where FT-a ends: the craft upright, not rotating, wings at the cruise angle,
hovering on its two motors like a tailsitter (the chords, and so the thrust, along +z).
At that state we evaluate the project's one dynamics model (``thor_dynamics.model.wrench``,
Sec. 3.1 transition model with the propeller slipstream of Eq. 30) to find the torque each
axis can get:

* body y (normal to the wing plane): differential thrust, ``+-share * min(u0, 1 - u0)``
  about the trim throttle ``u0`` (total thrust unchanged);
* body x (the pitch axis of FT-b): opposite flap deflections, whose flap moment (Eq. 38)
  pitches the craft. The same deflections add a large side force (both flaps lift along
  +y); the deflection is limited so that the side force stays below
  ``side_force_fraction`` of the weight, then scaled by ``share``;
* body z (roll axis in cruise): equal flap deflections, ``share`` of the flap limit.

``share`` is the part of the authority the trajectory may use; the rest is kept for the
rate loop's corrections and the trim. From the angular acceleration ``alpha_i = tau_i /
I_ii`` the rate bound is the peak rate of the fastest rest-to-rest rotation through
``rotation_rad`` (default pi/2, the FT-b pitch) with bang-bang acceleration,
``omega_max = sqrt(alpha * rotation_rad)``; ``alpha_i`` also bounds how fast the tabulated
rate may change (rad/s^2).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from thor_dynamics.model import ModelOptions, initial_state, wrench
from thor_dynamics.params import VehicleParams


@dataclass(frozen=True)
class RateBounds:
    """Bounds of the FT-b body rates, body frame.

    Attributes
    ----------
    omega_max_rad_s : tuple of 3 float
        |omega_i| <= omega_max_i, rad/s.
    alpha_max_rad_s2 : tuple of 3 float
        |d omega_i / dt| <= alpha_max_i, rad/s^2.
    torque_nm : tuple of 3 float
        Torque per axis behind alpha (after ``share``), N m.
    trim_throttle : float
        Motor throttle of the tailsitter hover at the start of FT-b.
    """

    omega_max_rad_s: tuple[float, float, float]
    alpha_max_rad_s2: tuple[float, float, float]
    torque_nm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    trim_throttle: float = 0.0

    def as_dict(self) -> dict:
        return {"omega_max_rad_s": list(self.omega_max_rad_s), "alpha_max_rad_s2": list(self.alpha_max_rad_s2),
                "torque_nm": list(self.torque_nm), "trim_throttle": self.trim_throttle}


class NoTransitionError(ValueError):
    """The vehicle cannot transform (no collective servo)."""


def rate_bounds(p: VehicleParams, share: float = 0.5, side_force_fraction: float = 0.5,
                rotation_rad: float = math.pi / 2, opts: ModelOptions = ModelOptions()) -> RateBounds:
    """Estimate the FT-b body-rate bounds of a vehicle (see module docstring).

    Parameters
    ----------
    p : VehicleParams
        Vehicle; must have a collective servo (the Mini).
    share : float
        Part (0..1] of the actuator authority the FT-b trajectory may use.
    side_force_fraction : float
        Largest side force of the pitch flaps, as a fraction of the weight.
    rotation_rad : float
        Rotation for the rest-to-rest bang-bang rate bound, rad.
    opts : ModelOptions
        Model effects used for the evaluation.

    Raises
    ------
    NoTransitionError
        The vehicle has no collective servo (the Spartan's wings are locked).
    """
    if not p.actuators.has_collective_servo:
        raise NoTransitionError(f"vehicle {p.name!r} has no collective servo: its wings cannot reach the cruise angle, "
                                "there is no forward transition to plan")
    if not 0 < share <= 1 or not side_force_fraction > 0 or not rotation_rad > 0:
        raise ValueError("share must be in (0, 1], side_force_fraction and rotation_rad > 0")
    th = p.actuators.cruise_wing_angle_rad
    x = initial_state(p, position=(0.0, 0.0, 10.0))
    x[13:15] = th
    weight = p.rigid_body.mass_kg * p.environment.gravity_m_s2

    def wr(u_p: float, u_s: float, d_p: float, d_s: float) -> tuple[np.ndarray, np.ndarray]:
        w = wrench(x, np.array([u_p, u_s, d_p, d_s, th, th]), p, opts)
        return np.array(w.force_body, dtype=float), np.array(w.torque_body, dtype=float)

    u0 = brentq(lambda u: wr(u, u, 0.0, 0.0)[0][2] - weight, 0.0, 1.0)
    f0, t0 = wr(u0, u0, 0.0, 0.0)
    du = share * min(u0, 1.0 - u0)
    tau_y = abs(wr(u0 + du, u0 - du, 0.0, 0.0)[1][1] - t0[1])
    dlim = p.actuators.flap_limit_rad
    f_full, _ = wr(u0, u0, dlim, -dlim)
    side_full = abs(f_full[1] - f0[1])
    d_x = share * min(dlim, dlim * side_force_fraction * weight / max(side_full, 1e-9))
    tau_x = abs(wr(u0, u0, d_x, -d_x)[1][0] - t0[0])
    d_z = share * dlim
    tau_z = abs(wr(u0, u0, d_z, d_z)[1][2] - t0[2])
    inertia = np.diag(p.inertia)
    torque = np.array([tau_x, tau_y, tau_z])
    alpha = torque / inertia
    omega = np.sqrt(alpha * rotation_rad)
    return RateBounds(tuple(float(v) for v in omega), tuple(float(v) for v in alpha),  # type: ignore[arg-type]
                      tuple(float(v) for v in torque), float(u0))  # type: ignore[arg-type]
