"""Measure, in the simulator, how the spin axis answers the cyclic (the swashplate's phase lag).

:func:`cyclic_response` settles the craft in hover with the omega_z PI of Eq. (22), then
applies a constant cyclic command ``c = A exp(i phi)`` through :class:`Swashplate` timing
(true azimuth at the middle of each 4 ms command hold, as the controller does with its
estimate) for a short burst, and fits the revolution-averaged tilt rate

    d tilt / dt = b c + lambda tilt

over the burst, for several phi. ``arg b`` is the response phase (a gyroscope with an
instant actuator: -pi/2), ``|b|`` the authority. :func:`free_tilt_mode` fits lambda alone
from a released small tilt: Re(lambda) > 0 is the slow spiral of Sec. 2.4.3.

The simulator is the same model as everywhere (thor_dynamics); this module only drives it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from thor_dynamics.model import ModelOptions, initial_state, rotation_matrix
from thor_dynamics.params import VehicleParams
from thor_dynamics.scenarios import trim_throttle
from thor_dynamics.simulator import SimConfig, Simulator, heading_from_quaternion

from .yaw_rate import YawRateGains, YawRatePI


@dataclass(frozen=True)
class CyclicResponse:
    """Fitted response of the tilt to one cyclic channel (revolution averages).

    Attributes
    ----------
    gain : float
        |b|, tilt rate (rad/s) per unit cyclic amplitude.
    phase_rad : float
        arg b, rad.
    tilt_mode : complex
        lambda, 1/s (real part: growth rate of the free spiral; imaginary: its precession).
    height_m : float
        Height of the settled hover where it was measured.
    """

    gain: float
    phase_rad: float
    tilt_mode: complex
    height_m: float


def _settled(p: VehicleParams, height_m: float, opts: ModelOptions, control_dt: float,
             settle_s: float) -> tuple[Simulator, YawRatePI]:
    w0 = p.control.omega_z_target_rad_s
    th = p.actuators.hover_wing_angle_rad
    sim = Simulator(p, opts, SimConfig(), x0=initial_state(p, position=(0.0, 0.0, height_m), omega_z_rad_s=w0))
    pi = YawRatePI(YawRateGains(p.control.yaw_rate_kp, p.control.yaw_rate_ki))
    pi.reset(trim_throttle(p, w0, height_m, opts))
    n = max(1, int(round(control_dt / sim.config.dt_s)))
    for _ in range(int(settle_s / control_dt)):
        u = pi.update(float(sim.x[12]), w0, control_dt)
        sim.step([u, u, 0.0, 0.0, th, th], n)
    return sim, pi


def _burst(sim: Simulator, pi: YawRatePI, p: VehicleParams, c: complex, channel: str, duration_s: float,
           control_dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Tilt (complex) per control tick, and the tick times."""
    w0 = p.control.omega_z_target_rad_s
    th = p.actuators.hover_wing_angle_rad
    n = max(1, int(round(control_dt / sim.config.dt_s)))
    amp, phi = abs(c), math.atan2(c.imag, c.real)
    tilts, times = [], []
    for _ in range(int(round(duration_s / control_dt))):
        x = sim.x
        psi = heading_from_quaternion(x[6:10]) + x[12] * 0.5 * control_dt
        a = amp * math.cos(psi - phi)
        u = pi.update(float(x[12]), w0, control_dt)
        if channel == "flaps":
            cmd = [u, u, -a, a, th, th]
        else:
            cmd = [u - a, u + a, 0.0, 0.0, th, th]
        sim.step(cmd, n)
        r = rotation_matrix(sim.x[6:10])
        tilts.append(complex(r[0][2], r[1][2]))
        times.append(sim.t)
    return np.array(tilts), np.array(times)


def _revolution_means(z: np.ndarray, t: np.ndarray, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    k = max(1, int(round(period_s / (t[1] - t[0]))))
    m = len(z) // k
    return z[: m * k].reshape(m, k).mean(axis=1), t[: m * k].reshape(m, k).mean(axis=1)


def cyclic_response(p: VehicleParams, channel: str = "flaps", amplitude: float | None = None,
                    height_m: float | None = None, burst_s: float = 1.2, n_phases: int = 4,
                    options: ModelOptions = ModelOptions(), control_dt_s: float = 0.004,
                    settle_s: float = 3.0) -> CyclicResponse:
    """Measure b (and lambda) for the ``"flaps"`` or ``"motors"`` (differential throttle) channel.

    Parameters
    ----------
    amplitude : cyclic amplitude (rad for flaps, default pi/16; throttle for motors, default 0.01).
    height_m : start height, m (default: 0.31 m Spartan ground-effect equilibrium, 1.0 m otherwise).
    burst_s : length of each constant-cyclic burst, s (short: the tilt must stay small).
    n_phases : bursts at phi = 2 pi k / n_phases, each from the same settled hover.
    """
    if channel not in ("flaps", "motors"):
        raise ValueError(f"channel must be 'flaps' or 'motors', got {channel!r}")
    if amplitude is None:
        amplitude = math.pi / 16 if channel == "flaps" else 0.01
    if height_m is None:
        height_m = 0.31 if not p.actuators.has_collective_servo else 1.0
    period = 2.0 * math.pi / p.control.omega_z_target_rad_s
    rows, rhs = [], []
    h_settled = height_m
    for k in range(n_phases):
        sim, pi = _settled(p, height_m, options, control_dt_s, settle_s)
        h_settled = float(sim.x[2])
        c = amplitude * complex(math.cos(2 * math.pi * k / n_phases), math.sin(2 * math.pi * k / n_phases))
        z, t = _burst(sim, pi, p, c, channel, burst_s, control_dt_s)
        za, ta = _revolution_means(z, t, period)
        dz = np.diff(za) / np.diff(ta)
        zm = 0.5 * (za[1:] + za[:-1])
        for a, b in zip(zm, dz):
            rows.append([c, a])
            rhs.append(b)
    coef, *_ = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)
    b, lam = complex(coef[0]), complex(coef[1])
    return CyclicResponse(abs(b), math.atan2(b.imag, b.real), lam, h_settled)


def free_tilt_mode(p: VehicleParams, tilt_rad: float = 0.005, height_m: float | None = None,
                   duration_s: float = 4.0, options: ModelOptions = ModelOptions()) -> complex:
    """lambda (1/s) of the released tilt: d tilt/dt = lambda tilt (revolution averages)."""
    if height_m is None:
        height_m = 0.31 if not p.actuators.has_collective_servo else 1.0
    sim, pi = _settled(p, height_m, options, 0.004, 3.0)
    x = sim.x.copy()
    half = 0.5 * tilt_rad
    qt = np.array([math.cos(half), math.sin(half), 0.0, 0.0])
    q = x[6:10]
    # world-frame tilt about world x applied on top of the settled attitude
    x[6:10] = [qt[0] * q[0] - qt[1] * q[1], qt[0] * q[1] + qt[1] * q[0], qt[0] * q[2] - qt[1] * q[3],
               qt[0] * q[3] + qt[1] * q[2]]
    sim.x = x
    z, t = _burst(sim, pi, p, 0j, "flaps", duration_s, 0.004)
    za, ta = _revolution_means(z, t, 2.0 * math.pi / p.control.omega_z_target_rad_s)
    dz = np.diff(za) / np.diff(ta)
    zm = 0.5 * (za[1:] + za[:-1])
    lam = np.vdot(zm, dz) / np.vdot(zm, zm)
    return complex(lam)
