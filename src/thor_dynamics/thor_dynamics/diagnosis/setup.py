"""The equation-error problem of one flight segment under one model (the selection's input).

:class:`Setup` holds, for the samples of a segment: the command averaged over each grid
interval, the model's states and linearisation, the measured wrench and the observation map
(world force and body torque, smoothed like the measurements), the recalibration columns,
the nuisance gyro-bias columns and the attitude-kinematics rows that pin the gyro bias.

Gyro bias. A gyro bias b enters the gyroscopic term of Eq. (3): with omega = gyro - b,
-omega x I omega gains b x I omega + omega x I b, a body-fixed roll/pitch torque at constant
spin, the same signature as a CoM offset or a rotor-speed mismatch. What separates them is
the attitude kinematics: integrated, the biased gyro drifts away from the mocap attitude,
e(t) = rotvec(q_mocap(t) q_gyro(t)^-1) = c - A(t) b + noise with A(t) = int R(s) ds (world
frame), a circle of radius |b| / omega_z for the x/y components of a spinning craft. These
rows (per 2 s window, its mean removed: the integrated gyro noise is a random walk) are
fitted jointly with the dynamics, with the sensor's bias spec as a prior, so the bias gets
the weight the data give it and a body-fixed torque keeps what the kinematics deny the bias.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..monocopter import MonocopterDescription
from .estimation import Problem, runs
from .flight import CHANNELS, Flight, assessable_channels, exp_quat, quat_conj, quat_mul, rotation_vector, smooth, \
    slerp
from .predictors import Linearisation, ParamSpec, body_to_world

GYRO_BIAS = ("nuisance.gyro_bias_x", "nuisance.gyro_bias_y", "nuisance.gyro_bias_z")
MOCAP_ALIGN = ("nuisance.mocap_align_x", "nuisance.mocap_align_y")


@dataclass(frozen=True)
class SetupOptions:
    #: Window (s) of the attitude-kinematics rows (their mean is removed per window).
    kinematic_window_s: float = 2.0
    #: Use the attitude kinematics and the bias prior for the gyro bias (else: no bias terms).
    gyro_bias: bool = True
    #: Prior sd (rad) of the misalignment between the mocap rigid body and the IMU's axes
    #: (roll/pitch). A misalignment delta puts R(t) delta into the attitude kinematics, which at
    #: constant spin is the very circle a gyro bias of |delta| omega_z draws there, so it must be
    #: a nuisance of its own; 5 mrad: a rigid body defined by hand on the markers.
    mocap_alignment_sigma_rad: float = 0.005


class Setup:
    """One segment of one flight under one predictor (see the module docstring)."""

    def __init__(self, flight: Flight, vehicle: MonocopterDescription, predictor: Any, regime: str,
                 segment: np.ndarray | None = None, options: SetupOptions = SetupOptions()) -> None:
        self.flight = flight
        self.vehicle = vehicle
        self.pred = predictor
        self.regime = regime
        self.options = options
        self.n = flight.n
        self.mask = flight.valid & (np.ones(flight.n, dtype=bool) if segment is None else segment)
        self._fine: tuple[np.ndarray, np.ndarray] | None = None
        # the command averaged over each grid interval, not sampled at the stamps: the 250 Hz
        # command (gyro noise through the rate gains, the once-per-revolution cyclic) changes
        # within an 8 ms interval, the measured motion integrates it, and a point sample
        # aliases the fast part into a residual that a lag or a delay then "explains"
        self.u = self.grid_average(self.fine_command()[1])
        # the model's Jacobians (the columns) at the states with the velocity smoothed further
        # (their noise would otherwise correlate with the residual's: errors in the variables);
        # its wrench at the smoothed climb velocity in the hover, where that is of the size of
        # its own noise, and at the measured velocity otherwise (the horizontal velocity in the
        # hover, the airspeed in transition and cruise, where the smoothing would distort its
        # transients; see model_inputs)
        self.x = predictor.states(model_inputs(flight), self.u)
        self.x_measured = predictor.states(
            model_inputs(flight, smooth_velocity="vertical" if regime == "HOVER" else False), self.u)
        self.rot = body_to_world(flight)
        self.rates = np.nan_to_num(flight.rates)
        self.rates_dot = np.nan_to_num(flight.rates_dot)
        self.calib: tuple[ParamSpec, ...] = tuple(predictor.calibration(regime))
        self.calib_names = tuple(c.name for c in self.calib)
        self.theta0 = np.array([c.nominal for c in self.calib])
        self.lin: Linearisation = predictor.linearise(flight, self.u, self.calib_names, self.theta0,
                                                      command_jacobians=True, x=self.x)
        self.lin.wrench = predictor.linearise(flight, self.u, self.calib_names, self.theta0,
                                              command_jacobians=False, x=self.x_measured).wrench
        why = assessable_channels(flight)
        self.not_assessable = {c: w for c, w in why.items() if w is not None}
        self.channels = [i for i, c in enumerate(CHANNELS) if why[c] is None]
        self.opts_precession = bool(getattr(getattr(predictor, "opts", None), "precession", False))
        self.lift_part = self._lift_part()
        self._kin: np.ndarray | None = None
        self._kin_sample = np.zeros(0, dtype=int)

    # -- commands
    def fine_command(self) -> tuple[np.ndarray, np.ndarray]:
        """The (clamped) command as a zero-order hold on a 1 ms grid: (t (M,), u (M, nu))."""
        if self._fine is None:
            f = self.flight
            tf = np.arange(min(f.raw_command_t[0], 0.0), f.t[-1] + 1e-3, 1e-3)
            k = np.clip(np.searchsorted(f.raw_command_t, tf, side="right") - 1, 0, f.raw_command_t.size - 1)
            u = f.raw_command[k]
            clamp = getattr(self.pred, "clamp_commands", None)
            self._fine = (tf, clamp(u) if clamp is not None else u)
        return self._fine

    def grid_average(self, fine: np.ndarray) -> np.ndarray:
        """Mean of a 1 ms-grid signal (M, k) over each grid interval centred on the samples."""
        tf, _u = self.fine_command()
        cs = np.vstack([np.zeros((1, fine.shape[1])), np.cumsum(fine, axis=0)])
        half = 0.5 * self.flight.dt
        lo = np.clip(np.searchsorted(tf, self.flight.t - half - 1e-9), 0, tf.size - 1)
        hi = np.clip(np.searchsorted(tf, self.flight.t + half - 1e-9), 1, tf.size)
        hi = np.maximum(hi, lo + 1)
        return (cs[hi] - cs[lo]) / (hi - lo)[:, None]

    # -- observation space
    def observe(self, w_body: np.ndarray) -> np.ndarray:
        """Body wrench(es) (N, 6[, k]) -> world force and body torque, smoothed like the data."""
        flat = w_body if w_body.ndim == 3 else w_body[:, :, None]
        f = np.einsum("nij,njk->nik", self.rot, flat[:, 0:3, :])
        sm = self.flight.smoother
        out = np.concatenate([smooth(f, sm.force), smooth(flat[:, 3:6, :], sm.torque)], axis=1)
        return out if w_body.ndim == 3 else out[:, :, 0]

    def measured(self) -> np.ndarray:
        """The wrench the measured motion needs: world m (a + g e_z), body I w_dot (N, 6)."""
        v = self.vehicle
        y = np.zeros((self.n, 6))
        y[:, 0:3] = v.mass_kg * self.flight.acceleration
        y[:, 2] += v.mass_kg * v.gravity_m_s2
        y[:, 3:6] = self.rates_dot @ v.inertia.T
        return y

    def gyro_term(self) -> np.ndarray:
        """-omega x I omega (body), on the model's side of Eq. (3)."""
        g = np.zeros((self.n, 6))
        g[:, 3:6] = -np.cross(self.rates, self.rates @ self.vehicle.inertia.T)
        return g

    def _lift_part(self) -> np.ndarray:
        if "lumped.lift_scale" in self.calib_names:
            return self.lin.d_theta[:, :, self.calib_names.index("lumped.lift_scale")]
        if "hover_aero.k_wl" in self.calib_names:
            j = self.calib_names.index("hover_aero.k_wl")
            return self.lin.d_theta[:, :, j] * self.theta0[j]
        return np.zeros((self.n, 6))

    @property
    def has_bias_terms(self) -> bool:
        f = self.flight
        return bool(self.options.gyro_bias and f.has_attitude and all(f.gyro_axes) and f.rates_source.startswith("gyro")
                    and 3 in self.channels and 4 in self.channels)

    def base_problem(self) -> Problem:
        """Recalibration columns (+ gyro-bias columns and kinematic rows) around the nominal."""
        y = self.measured()
        # parameters are changes from the nominal: a parameter held fixed keeps the vehicle's value
        fixed = self.observe(self.lin.wrench) + self.observe(self.gyro_term())
        cols = self.observe(self.lin.d_theta) if self.calib_names else np.zeros((self.n, 6, 0))
        names = [f"{c}" for c in self.calib_names]
        prior: list[tuple[int, float, float]] = []
        extra = None
        extra_sample = None
        if self.has_bias_terms:
            nuis = np.zeros((self.n, 6, 3))
            iw = self.rates @ self.vehicle.inertia.T
            for j in range(3):
                e = np.zeros(3)
                e[j] = 1.0
                nuis[:, 3:6, j] = np.cross(e, iw) + np.cross(self.rates, self.vehicle.inertia @ e)
            if self.lin.d_rates is not None:
                # the model's wrench at the true rates gyro - b: its rate damping by -b
                nuis -= self.lin.d_rates
            # the mocap attitude R_m = R R_delta rotates the model's body force into the world
            # with the misalignment: the true world force is R_m (F - delta x F)
            # and the model sees the airspeed in the misaligned body axes: v_b,true = v_b + delta x
            # v_b, through the wrench's airspeed Jacobian J_vb = -d_wind R (in cruise the angle
            # of attack moves with it: a 2 mrad misalignment is ~0.1 N of lift at 8 m/s)
            align = np.zeros((self.n, 6, 2))
            f_b = self.lin.wrench[:, 0:3]
            v_b = np.einsum("nji,nj->ni", self.rot, self.x[:, 3:6])
            j_vb = -np.einsum("nik,nkj->nij", self.lin.d_wind, self.rot)
            for j in range(2):
                e = np.zeros(3)
                e[j] = 1.0
                align[:, 0:3, j] = -np.cross(e, f_b)
                align[:, :, j] += np.einsum("nij,nj->ni", j_vb, np.cross(e, v_b))
            cols = np.concatenate([cols, self.observe(nuis), self.observe(align)], axis=2)
            k0 = len(names)
            names += list(GYRO_BIAS) + list(MOCAP_ALIGN)
            spec = max(self.vehicle.sensors.gyro_bias_sigma_rad_s, 1e-4)
            prior = [(k0 + j, 0.0, spec) for j in range(3)]
            prior += [(k0 + 3 + j, 0.0, self.options.mocap_alignment_sigma_rad) for j in range(2)]
            kin = self.kinematic_rows()
            if kin is not None and kin.shape[0]:
                extra = np.zeros((kin.shape[0], len(names) + 1))
                extra[:, k0:k0 + 5] = kin[:, :5]
                extra[:, -1] = kin[:, 5]
                extra_sample = self._kin_sample
        return Problem(y - fixed, cols, names, list(self.channels), self.mask, extra, prior,
                       extra_sample if extra is not None else None)

    # -- the attitude kinematics of the gyro bias
    def kinematic_rows(self) -> np.ndarray | None:
        """Rows [d e / d b (3 columns), d e / d delta (2), e] (3 per sample, in units of their
        noise) of the attitude kinematics: e(t) = rotvec(q_mocap q_gyro^-1) = c_w - A(t) b +
        R(t) delta, per window w (delta: the mocap's roll/pitch misalignment, body frame)."""
        if self._kin is not None:
            return self._kin
        f = self.flight
        if f.quaternion is None or f.imu_t.size < 10:
            return None
        # linear in b only while the drift within a window is small: the spin-axis bias drifts
        # the heading linearly (0.1 rad/s: 0.2 rad in a 2 s window), so one beyond its spec is
        # taken out first and the rows refitted. (The roll/pitch components of a spinning craft
        # only draw a circle of radius |b| / omega_z, small even for a faulty gyro; and from the
        # kinematics alone they are confounded with the mocap's misalignment at constant spin,
        # so they are not pre-estimated here.)
        rows0 = self._kinematic_rows(np.zeros(3))
        if rows0 is None:
            return None
        b0 = np.zeros(3)
        b0[2] = np.linalg.lstsq(rows0[0][:, :5], rows0[0][:, 5], rcond=None)[0][2]
        if abs(float(b0[2])) > 5.0 * max(self.vehicle.sensors.gyro_bias_sigma_rad_s, 1e-3):
            r, samples = self._kinematic_rows(b0)  # type: ignore[misc]
            r[:, 5] = r[:, 5] + r[:, :3] @ b0  # e' = -A (b - b0): the rows stay in b itself
        else:
            r, samples = rows0
        # noise level: the attitude-noise spec, or the scatter of the rows (whichever is larger)
        b_ls = np.linalg.lstsq(r[:, :5], r[:, 5], rcond=None)[0]
        res = r[:, 5] - r[:, :5] @ b_ls
        sig = max(float(1.4826 * np.median(np.abs(res - np.median(res)))), self.vehicle.sensors.attitude_noise_rad * 0.5,
                  1e-6)
        self._kin = r / sig
        self._kin_sample = samples
        return self._kin

    def _kinematic_rows(self, bias: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        f = self.flight
        ti = f.imu_t
        g = f.imu_gyro - bias
        ok = np.all(np.isfinite(g), axis=1)
        qg = integrate_gyro(ti[ok], g[ok], f.t)
        rows = []
        samples = []
        win = max(int(round(self.options.kinematic_window_s / f.dt)), 10)
        rot = self.rot
        quat = f.quaternion
        assert quat is not None
        for a, b in runs(self.mask):
            for w0 in range(a, b, win):
                w1 = min(w0 + win, b)
                if w1 - w0 < win // 2:
                    continue
                # align the gyro attitude with the mocap at the window start
                o = quat_mul(quat[w0:w1], quat_conj(qg[w0:w1]))
                o = np.where(np.sum(o * o[:1], axis=1, keepdims=True) < 0, -o, o)
                e = rotation_vector(quat_mul(o, quat_conj(np.repeat(o[:1], o.shape[0], axis=0))))
                am = np.concatenate([np.zeros((1, 3, 3)), np.cumsum(0.5 * (rot[w0 + 1:w1] + rot[w0:w1 - 1]) * f.dt,
                                                                    axis=0)], axis=0)
                rw = rot[w0:w1, :, 0:2] - rot[w0:w1, :, 0:2].mean(axis=0)
                e = e - e.mean(axis=0)
                am = am - am.mean(axis=0)
                rows.append(np.concatenate([-am.reshape(-1, 3), rw.reshape(-1, 2), e.reshape(-1, 1)], axis=1))
                samples.append(np.repeat(np.arange(w0, w1), 3))
        if not rows:
            return None
        return np.concatenate(rows, axis=0), np.concatenate(samples)


def model_inputs(flight: Flight, smooth_velocity: bool | str = True) -> Flight:
    """The flight with the states the model is evaluated at denoised where that does no harm.

    Errors in the variables: the model's wrench at a *measured* state carries that state's
    noise through the model's nonlinear terms, and the recalibration columns carry the same
    noise (the lift column is L(z, v, omega_z) / k_wl): the fit then "explains" noise with a
    combination of columns. The velocity is the worst: it is the derivative of the same
    position noise as the measured acceleration, and it enters the lift through the climb
    inflow (Eqs. 18-20). Measured on null flights (tuning seeds 1-4), LR of a vertical force
    on top of the recalibrated model, hover_box / lift_test: raw states 12-14 / 4-9; the
    velocity through a further cubic Savitzky-Golay of 0.5 s (flat to ~1.5 Hz) 0.1-4 / 2-3;
    omega_z also smoothed (0.25 s) 0.1-4 / 16-26 (the smoothing lags the spin-rate steps).
    So: the position smoothed by the force kernel (a slow signal), the velocity as above,
    the body rates raw. The smoothed velocity distorts fast transients (25 mm/s rms in the
    first 2 s of a cruise that starts in one, enough to name a wind), so in transition and
    cruise it serves the columns (Jacobians) only and the model's wrench is evaluated at the
    measured velocity. In the hover the wrench is evaluated at the smoothed velocity too: the
    climb velocity is of the size of its noise there, and that noise, the derivative of the
    acceleration's own position noise, passes through the disc drag (-k_dd v_z |v_z|) and the
    climb inflow into the wrench; on null lift tests of a perfect Spartan it made a vertical
    force of -0.02 to -0.05 N (LR 2-16 against a bar of 15; seeds 102, 105, 109, 201), which
    halves with the smoothed velocity (seeds 102, 105: LR 7.8 -> 2.1, 16.0 -> 5.8). Only the
    climb velocity, though (``smooth_velocity="vertical"``): the horizontal drag is all but linear
    in the velocity (the sections' omega r dwarfs it), so its noise is noise, not a bias, while the smoothing (flat to ~1.5 Hz) takes
    out the once-per-revolution velocity of a spinning craft's small circle, whose drag the
    craft feels; the model then lacked a once-per-revolution world force proportional to the
    velocity, which a wind's linear drag fitted (a lift test with a 0.5 mm CoM offset, seed 31:
    "steady horizontal force" named beside the offset at LR 23.7, 18.5 with the measured
    horizontal velocity)."""
    import dataclasses

    from scipy.signal import savgol_coeffs

    pos = smooth(flight.position, flight.smoother.force)
    k = max(int(round(0.5 / flight.dt)) | 1, 7)
    vel = smooth(flight.velocity, savgol_coeffs(k, 3, use="conv")) if smooth_velocity else flight.velocity
    if smooth_velocity == "vertical":
        vel = np.column_stack([flight.velocity[:, 0:2], vel[:, 2]])
    q = flight.quaternion
    if q is not None and flight.imu_gyro.size and np.isfinite(flight.imu_gyro).all():
        q = gyro_aided_attitude(flight, window=2 * flight.smoother.half_width + 1)
    return dataclasses.replace(flight, position=pos, velocity=vel, quaternion=q)


def gyro_attitude(flight: Flight, bias: np.ndarray | None = None) -> np.ndarray:
    """Attitude (N, 4) on the grid from the (bias-corrected) gyro alone, arbitrary start."""
    ti = flight.imu_t
    w = flight.imu_gyro - (np.zeros(3) if bias is None else bias)
    return integrate_gyro(ti, w, flight.t)


def integrate_gyro(ti: np.ndarray, w: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Attitude (len(t), 4) from body rates ``w`` (M, 3) at stamps ``ti`` (M,), integrated
    from the identity (trapezoidal rate per interval), interpolated onto ``t``."""
    inc = exp_quat(0.5 * (w[1:] + w[:-1]) * np.diff(ti)[:, None])
    q = np.empty((ti.size, 4))
    q[0] = (1.0, 0.0, 0.0, 0.0)
    for k in range(inc.shape[0]):
        a, b = q[k], inc[k]
        q[k + 1] = (a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
                    a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
                    a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
                    a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0])
        if k % 256 == 255:
            q[k + 1] /= np.linalg.norm(q[k + 1])
    k1 = np.clip(np.searchsorted(ti, t, side="right"), 1, ti.size - 1)
    s = np.clip((t - ti[k1 - 1]) / (ti[k1] - ti[k1 - 1]), 0.0, 1.0)
    return slerp(q[k1 - 1], q[k1], s)


def gyro_aided_attitude(flight: Flight, window: int, bias: np.ndarray | None = None) -> np.ndarray:
    """The mocap attitude averaged over ``window`` samples after the gyro has carried each
    neighbour to the sample (N, 4): o(t) = q_mocap(t) q_gyro(t)^-1 is constant but for the mocap
    noise (a residual gyro bias makes it drift linearly, which the centred mean cancels), and
    q(t) = mean(o) q_gyro(t). One mocap attitude has ~2 mrad of noise; the gyro's rotation over
    a fraction of a second is far better. In cruise, where the lift turns with the angle of
    attack (past the stall steeply), the mocap noise through the model's lift was the largest
    term of the residual (measured on the full flight: an innovation sd of 0.36-0.47 N in the
    world force channels against 0.02 N in hover)."""
    assert flight.quaternion is not None
    qg = gyro_attitude(flight, bias)
    o = quat_mul(flight.quaternion, quat_conj(qg))
    o = np.where(np.sum(o * o[len(o) // 2], axis=1, keepdims=True) < 0, -o, o)
    om = smooth(o, np.ones(window) / window)
    om /= np.linalg.norm(om, axis=1, keepdims=True)
    q = quat_mul(om, qg)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return np.where(np.sum(q * flight.quaternion, axis=1, keepdims=True) < 0, -q, q)


def heading(flight: Flight) -> np.ndarray:
    """Body heading (rad, ENU, of body x) on the grid, unwrapped; zeros without attitude."""
    if flight.quaternion is None:
        return np.zeros(flight.n)
    w, x, y, z = flight.quaternion.T
    bx = np.column_stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z)])
    return np.unwrap(np.arctan2(bx[:, 1], bx[:, 0]))
