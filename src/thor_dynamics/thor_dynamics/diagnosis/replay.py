"""Output error: the model driven by the recorded commands, as the paper compared it.

* :func:`short_horizon` — 1 s predictions from *measured* states on the held-out blocks,
  so that drift does not hide where the mismatch is; RMSE per channel. The initial state:
  mocap position, gyro rates, the mocap attitude averaged through the gyro
  (:func:`initial_attitude`) and the SG velocity made consistent with the model's own
  acceleration (:func:`initial_velocity`), the same rule for every model compared.
* :func:`open_loop` — the whole recording from its first measured state (Figs. 10-11).
* :func:`open_loop_scan` — the paper's way of fitting one parameter: the value with the
  lowest open-loop RMSE of a channel (Sec. 2.4.2 fitted k_wl this way on vel_z), here on
  5 s windows from measured states.
* :func:`whole_flight_scan` — the same as the paper did it: one open loop of the whole
  flight from its first measured state ("the lowest RMSE across the flight time",
  Sec. 2.4.2), the simulated craft resting on the floor where the model's ground contact
  holds it.

Rollouts run on the compiled model with the fitted parameters as run-time inputs
(``theta``: no recompiling). Extra-force candidates enter as an extra wrench evaluated on
the measured states (exact for the short horizons up to the state error; an approximation
in the open loop, said so in the report).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ..model import ModelOptions
from .analysis import Diagnoser, Fit
from .candidates import Candidate
from .data import _sg, quat_conj, quat_mul, rotation_vector, slerp, smooth
from .predictor import ThorPredictor, rotations

ROLLOUT_CHANNELS = ("omega_z", "vel_z", "pos_z", "horizontal_position", "attitude")
UNITS = {"omega_z": "rad/s", "vel_z": "m/s", "pos_z": "m", "horizontal_position": "m", "attitude": "rad"}
DT = 1e-3


def model_parameters(fit: Fit) -> tuple[tuple[str, ...], np.ndarray]:
    """The model's own fitted parameters (not nuisance, not candidate terms)."""
    names, vals = [], []
    for n, v in zip(fit.names, fit.values):
        g = n.partition(".")[0]
        if g in ("hover_aero", "motor", "rigid_body", "section", "geometry", "environment"):
            names.append(n)
            vals.append(float(v))
    return tuple(names), np.array(vals)


def extra_body_wrench(diag: Diagnoser, opts: ModelOptions, extras: list[tuple[Candidate, float | None]],
                      fit: Fit, actuated: bool = False) -> np.ndarray:
    """Body wrench (N, 6) of the fitted extra candidates on the measured states.

    ``actuated``: include the wrench offset of the actuator candidates (lag, delay; their
    command-Jacobian form on the grid). The rollouts leave it out (they apply the
    transformed command itself, :func:`actuated_command`); the initial-state estimate
    (:func:`initial_velocity`) needs it.
    """
    ctx = diag.problem(diag.opts).ctx  # as in the fit (Diagnoser.candidate_columns)
    total = np.zeros((ctx.n, 6))
    for cand, nl in extras:
        assert cand.columns is not None
        offset, cols = cand.columns(ctx, nl if nl is not None else 0.0)
        if offset is not None and (actuated or cand.command_transform is None):
            total += offset  # an actuator candidate acts on the command instead (actuated_command)
        if cols.shape[2]:
            idx = [fit.names.index(f"{cand.name}.{pn}") for pn in cand.params[: cols.shape[2]]]
            total += np.einsum("nik,k->ni", cols, fit.values[idx])
    return total


def actuated_command(diag: Diagnoser, opts: ModelOptions,
                     extras: list[tuple[Candidate, float | None]] | tuple = ()) -> tuple[np.ndarray, np.ndarray]:
    """The 1 ms command the rollouts apply: the recorded one through the actuator
    candidates among ``extras`` (lag, delay), (t (M,), u (M, 6))."""
    ctx = diag.problem(opts).ctx
    t_fine, u_fine = ctx.fine_command()
    for cand, nl in extras:
        if cand.command_transform is not None:
            u_fine = cand.command_transform(u_fine, float(nl if nl is not None else 0.0), float(t_fine[1] - t_fine[0]))
    return t_fine, u_fine


def _command_window(t_fine: np.ndarray, u_fine: np.ndarray, t0: float, steps: int) -> np.ndarray:
    """``steps`` rows of the 1 ms command from time ``t0`` (s), the last row held past its end."""
    j0 = int(round((t0 - t_fine[0]) / DT))
    seg = u_fine[j0:j0 + steps]
    if seg.shape[0] < steps:
        seg = np.vstack([seg, np.repeat(seg[-1:], steps - seg.shape[0], axis=0)])
    return seg


def _fine_extra(diag: Diagnoser, extra: np.ndarray | None, t_fine: np.ndarray) -> np.ndarray | None:
    if extra is None:
        return None
    d = diag.data
    k = np.clip(np.floor((t_fine - d.t[0]) / d.dt).astype(int), 0, d.n - 1)
    return extra[k]


def model_acceleration(diag: Diagnoser, opts: ModelOptions, fit: Fit,
                       extras: list[tuple[Candidate, float | None]] | tuple = ()) -> np.ndarray:
    """World acceleration (N, 3) that the model (``opts``, the fitted values of ``fit``, the
    fitted ``extras``) predicts at the measured states and the grid-averaged command:
    a = R F_body / m - g e_z (Eq. 3), F_body the model's force (its linearisation in the
    free parameters is exact: each scales one term) plus the extra candidates' force."""
    ctx = diag.problem(opts).ctx
    lin = ctx.lin
    th = ctx.pred.theta0.copy()
    for j, name in enumerate(ctx.pred.free):
        if name in fit.names:
            th[j] = float(fit.values[fit.names.index(name)])
    force = lin.wrench[:, 0:3] + np.einsum("nik,k->ni", lin.d_theta[:, 0:3, :], th - ctx.pred.theta0)
    if extras:
        force = force + extra_body_wrench(diag, opts, list(extras), fit, actuated=True)[:, 0:3]
    acc = np.einsum("nij,nj->ni", ctx.rot, force) / diag.p.rigid_body.mass_kg
    acc[:, 2] -= diag.p.environment.gravity_m_s2
    return acc


def initial_velocity(diag: Diagnoser, starts: list[int] | np.ndarray, acceleration: np.ndarray,
                     window: int | None = None, order: int = 3) -> np.ndarray:
    """Rollout initial velocities (b, 3) at the grid samples ``starts``, consistent with the
    Savitzky-Golay velocity of the mocap and with the model's own acceleration.

    The SG velocity is a weighted sum of positions over a window (0.26 s on THOR) that is
    longer than one revolution: v_SG(t0) = sum_j c_j p(t0 + j dt). It averages out any
    velocity that changes within the window, e.g. the once-per-revolution circle of a
    body-fixed in-plane force turning at the spin rate. If the model's acceleration a(t) is
    right, p(t0 + s) = p(t0) + s v(t0) + D(s), D(s) = int_0^s (s - r) a(t0 + r) dr, and since
    sum c_j = 0 and sum c_j j dt = 1 (the SG derivative is exact on a straight line),

        v(t0) = v_SG(t0) - sum_j c_j D(j dt),

    i.e. the measured SG velocity plus the part of the model's own velocity that the same
    smoothing removes. The same estimate serves every model compared: a model whose
    acceleration is right gets the right start, one with a spurious force a wrong one.
    """
    d = diag.data
    w = d.sg_window if window is None else window
    h = (w - 1) // 2
    c = _sg(w, order, 1, d.dt)[::-1]  # dot form: v_SG[i] = sum_j c[h + j] p[i + j], as data.flight_from_topics
    lags = np.arange(-h, h + 1)
    out = np.empty((len(starts), 3))
    for b, i in enumerate(starts):
        idx = np.clip(i + lags, 0, d.n - 1)
        a = acceleration[idx]
        # velocity and displacement relative to t0 (trapezoid outward from the centre)
        dv = np.zeros_like(a)
        dd = np.zeros_like(a)
        for sgn in (1, -1):
            for k in range(1, h + 1):
                j, jp = h + sgn * k, h + sgn * (k - 1)
                dv[j] = dv[jp] + sgn * 0.5 * d.dt * (a[j] + a[jp])
                dd[j] = dd[jp] + sgn * 0.5 * d.dt * (dv[j] + dv[jp])
        out[b] = c @ (d.position[idx] - dd)
    return out


def _exp_quat(rv: np.ndarray) -> np.ndarray:
    """Unit quaternions (N, 4) of rotation vectors (N, 3)."""
    ang = np.linalg.norm(rv, axis=1)
    k = np.where(ang > 1e-12, np.sin(0.5 * ang) / np.maximum(ang, 1e-12), 0.5)
    return np.column_stack([np.cos(0.5 * ang), rv * k[:, None]])


def gyro_attitude(diag: Diagnoser) -> np.ndarray:
    """Attitude (N, 4) on the grid from the bias-corrected gyro alone, from an arbitrary start:
    body rotation increments exp(w dt) of each IMU interval (mean rate of its two samples),
    multiplied up, then interpolated (slerp) at the grid stamps. Only its changes over a
    fraction of a second are used (:func:`initial_attitude`)."""
    d = diag.data
    ti = d.imu_t
    w = d.imu_gyro - np.array(diag.imu["gyro_bias_rad_s"]["estimate"])
    inc = _exp_quat(0.5 * (w[1:] + w[:-1]) * np.diff(ti)[:, None])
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
    k1 = np.clip(np.searchsorted(ti, d.t, side="right"), 1, ti.size - 1)
    s = np.clip((d.t - ti[k1 - 1]) / (ti[k1] - ti[k1 - 1]), 0.0, 1.0)
    return slerp(q[k1 - 1], q[k1], s)


def initial_attitude(diag: Diagnoser, window: int | None = None) -> np.ndarray:
    """Rollout initial attitudes (N, 4) on the grid: the mocap attitude averaged over a window
    about each sample after the gyro has carried each neighbour back to that sample.

    One mocap attitude has a noise of ~2 mrad; a tilt error of that size tilts the lift and
    drives the horizontal position of a 1 s rollout by ~5 mm, far above the once-per-revolution
    motion of a small body-fixed force. The gyro measures the rotation between neighbouring
    samples far better (its integrated noise over 0.25 s is ~0.1 mrad, and a residual bias
    drifts linearly, which a centred average cancels): with q_g the gyro attitude
    (:func:`gyro_attitude`), o(t) = q_mocap(t) q_g(t)^-1 is constant but for the mocap noise,
    and q(t0) = mean_window(o) q_g(t0). Independent of the model: the same for every model
    compared. ``window``: samples (odd), default twice the Savitzky-Golay window, + 1.
    """
    d = diag.data
    w = (2 * d.sg_window + 1) if window is None else window
    qg = gyro_attitude(diag)
    o = quat_mul(d.quaternion, quat_conj(qg))
    o = np.where(np.sum(o * o[len(o) // 2], axis=1, keepdims=True) < 0, -o, o)  # one hemisphere
    om = smooth(o, np.ones(w) / w)
    om /= np.linalg.norm(om, axis=1, keepdims=True)
    q = quat_mul(om, qg)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    # the model's sign convention: continuous with the measured quaternion
    return np.where(np.sum(q * d.quaternion, axis=1, keepdims=True) < 0, -q, q)


def _measured_state(diag: Diagnoser, i: int) -> np.ndarray:
    d = diag.data
    ctx = next(iter(diag._ctx.values()))
    return np.concatenate([d.position[i], d.velocity[i], d.quaternion[i], d.rates[i], ctx.x[i, 13:15]])


def _errors(diag: Diagnoser, xs: np.ndarray, idx: np.ndarray,
            attitude_ref: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Rollout errors per channel against the measurements at grid samples ``idx``;
    ``attitude_ref``: the attitude (N, 4) to compare with (default: the mocap's)."""
    d = diag.data
    e: dict[str, np.ndarray] = {
        "omega_z": xs[:, 12] - d.rates[idx, 2],
        "vel_z": xs[:, 5] - d.velocity[idx, 2],
        "pos_z": xs[:, 2] - d.position[idx, 2],
        "horizontal_position": np.linalg.norm(xs[:, 0:2] - d.position[idx, 0:2], axis=1),
    }
    zp = rotations(xs[:, 6:10])[:, :, 2]
    zm = rotations((d.quaternion if attitude_ref is None else attitude_ref)[idx])[:, :, 2]
    e["attitude"] = np.arccos(np.clip(np.sum(zp * zm, axis=1), -1.0, 1.0))
    return e


def short_horizon(diag: Diagnoser, opts: ModelOptions, fit: Fit, extra: np.ndarray | None = None,
                  horizon_s: float = 1.0, mask: np.ndarray | None = None,
                  extras: list[tuple[Candidate, float | None]] | tuple = (),
                  initial: str = "consistent") -> dict[str, Any]:
    """RMSE per channel of ``horizon_s`` predictions from measured states (held-out blocks).

    ``extra``: body wrench (N, 6) of the extra candidates on the grid
    (:func:`extra_body_wrench`); ``extras``: the candidates themselves, whose command
    transforms (actuator lag, delay) are applied to the recorded command.
    ``initial``: the initial state, ``"consistent"`` (attitude from :func:`initial_attitude`,
    velocity from :func:`initial_velocity` with this model's own acceleration; the rollout
    attitude is then compared with :func:`initial_attitude` at each sample) or ``"sg"`` (the
    mocap attitude and the plain Savitzky-Golay velocity of the mocap, compared with the
    mocap attitude).
    """
    if initial not in ("consistent", "sg"):
        raise ValueError(f"initial must be 'consistent' or 'sg', not {initial!r}")
    d = diag.data
    mask = diag.test if mask is None else mask
    names, vals = model_parameters(fit)
    pred = ThorPredictor(diag.p, opts, names)
    t_fine, u_fine = actuated_command(diag, opts, extras)
    steps = int(round(horizon_s / DT))
    per = int(round(horizon_s / d.dt))
    starts = []
    i = 0
    while i + per < d.n:
        if np.all(mask[i:i + per + 1]):
            starts.append(i)
            i += per
        else:
            i += 1
    if not starts:
        return {"segments": 0}
    x0 = np.array([_measured_state(diag, i) for i in starts])
    if initial == "consistent":
        if diag.rollout_attitude is None:
            diag.rollout_attitude = initial_attitude(diag)
        x0[:, 6:10] = diag.rollout_attitude[starts]
        x0[:, 3:6] = initial_velocity(diag, starts, model_acceleration(diag, opts, fit, extras))
    u = np.empty((len(starts), steps, 6))
    ex = None if extra is None else np.empty((len(starts), steps, 6))
    fine_extra = None
    for b, i in enumerate(starts):
        u[b] = _command_window(t_fine, u_fine, d.t[i], steps)
        if ex is not None:
            tf = d.t[i] + DT * np.arange(steps)
            fine_extra = _fine_extra(diag, extra, tf)
            ex[b] = fine_extra
    xs = pred.rollout_batch(x0, u, DT, theta=vals if names else None, extra=ex)
    errs: dict[str, list] = {c: [] for c in ROLLOUT_CHANNELS}
    seg_err: dict[str, list] = {c: [] for c in ROLLOUT_CHANNELS}
    for b, i in enumerate(starts):
        idx = np.arange(i + 1, i + per + 1)
        k = np.clip(np.round((d.t[idx] - d.t[i]) / DT).astype(int) - 1, 0, steps - 1)
        e = _errors(diag, xs[b, k], idx, diag.rollout_attitude if initial == "consistent" else None)
        for c in ROLLOUT_CHANNELS:
            errs[c].append(e[c])
            seg_err[c].append(float(np.sqrt(np.mean(e[c] ** 2))))
    out: dict[str, Any] = {"segments": len(starts), "horizon_s": horizon_s,
                           "segment_t0_s": [float(d.t[i]) for i in starts]}
    for c in ROLLOUT_CHANNELS:
        out[c] = float(np.sqrt(np.mean(np.concatenate(errs[c]) ** 2)))
    out["per_segment"] = seg_err
    return out


def open_loop(diag: Diagnoser, opts: ModelOptions, names: tuple[str, ...], vals: np.ndarray,
              extra: np.ndarray | None = None, batch_theta: np.ndarray | None = None,
              window_s: float = 5.0, extras: list[tuple[Candidate, float | None]] | tuple = ()) -> np.ndarray:
    """Open-loop replay of the recorded commands in windows of ``window_s`` (s), each started
    from the measured state: predicted states on the grid from the first valid sample,
    (b, N', 15). The spinning craft is only neutrally stable in tilt (Sec. 2.4.3: an
    uncorrected spin grows into a spiral within ~10 s), so one 40 s open loop measures the
    spiral, not the model; windows keep the comparison of Fig. 11 meaningful.
    """
    d = diag.data
    i0 = int(np.argmax(d.valid))
    t_fine, u_fine = actuated_command(diag, opts, extras)
    per = max(1, int(round(window_s / d.dt)))
    starts = list(range(i0, d.n - 1, per))
    steps = int(round(window_s / DT))
    pred = ThorPredictor(diag.p, opts, names)
    thetas = np.atleast_2d(vals) if batch_theta is None else batch_theta
    nb = thetas.shape[0]
    nw = len(starts)
    x0 = np.array([_measured_state(diag, i) for i in starts])
    u = np.empty((nw, steps, 6))
    ex = None if extra is None else np.empty((nw, steps, 6))
    for w, i in enumerate(starts):
        u[w] = _command_window(t_fine, u_fine, d.t[i], steps)
        if ex is not None:
            ex[w] = _fine_extra(diag, extra, d.t[i] + DT * np.arange(steps))
    cm = pred.compiled()
    out = np.empty((nb, d.n - i0, 15))
    xs, _sf, _rc = cm.rollout_batch(np.tile(x0, (nb, 1)), np.tile(u, (nb, 1, 1)), DT,
                                    extra=None if ex is None else np.tile(ex, (nb, 1, 1)), integrator="rk4-mid",
                                    theta=np.repeat(thetas, nw, axis=0) if names else None)
    xs = xs.reshape(nb, nw, steps, 15)
    for w, i in enumerate(starts):
        idx = np.arange(i, min(i + per, d.n))
        k = np.clip(np.round((d.t[idx] - d.t[i]) / DT).astype(int) - 1, 0, steps - 1)
        out[:, idx - i0] = xs[:, w, k]
        out[:, i - i0] = x0[w]
    return out


def open_loop_rmse(diag: Diagnoser, xs: np.ndarray) -> dict[str, float]:
    d = diag.data
    i0 = int(np.argmax(d.valid))
    idx = np.arange(i0, d.n)
    ok = d.valid[idx]
    e = _errors(diag, np.nan_to_num(xs, nan=1e3), idx)
    return {c: float(np.sqrt(np.mean(e[c][ok] ** 2))) for c in ROLLOUT_CHANNELS}


def open_loop_scan(diag: Diagnoser, opts: ModelOptions, fit: Fit, parameter: str = "hover_aero.k_wl",
                   channel: str = "vel_z", factors: np.ndarray | None = None) -> dict[str, Any]:
    """The paper's fit of one parameter: lowest open-loop RMSE of ``channel`` over a scan."""
    names, vals = model_parameters(fit)
    if parameter not in names:
        return {}
    j = names.index(parameter)
    f = np.geomspace(0.2, 2.5, 8) if factors is None else factors
    nominal = float(getattr(getattr(diag.p, parameter.split(".")[0]), parameter.split(".")[1]))
    thetas = np.tile(vals, (f.size, 1))
    thetas[:, j] = nominal * f
    xs = open_loop(diag, opts, names, vals, batch_theta=thetas)
    rm = [open_loop_rmse(diag, xs[b])[channel] for b in range(f.size)]
    b = int(np.argmin(rm))
    return {"parameter": parameter, "channel": channel, "best_value": float(thetas[b, j]), "nominal": nominal,
            "best_rmse": float(rm[b]), "scan_values": thetas[:, j].tolist(), "scan_rmse": rm}


def flight_time_mask(diag: Diagnoser) -> np.ndarray:
    """Samples (N,) of bool that count as "the flight time" of :func:`whole_flight_scan`: all
    but the filters' reach at the ends and around gaps and non-finite samples. Unlike
    ``data.valid`` the ground contact counts: there the recorded craft rests on its skids,
    and so does a simulated one that the model's ground contact holds (a floor-bound
    simulation is compared with a floor-bound flight there, as in the paper's Fig. 11)."""
    d = diag.data
    w = d.sg_window
    m = np.ones(d.n, dtype=bool)
    m[:w] = False
    m[-w:] = False
    for a, b, reason in d.dropped:
        if reason != "ground contact":
            m &= ~((d.t >= a - w * d.dt) & (d.t <= b + w * d.dt))
    return m


def whole_flight_scan(diag: Diagnoser, opts: ModelOptions, fit: Fit, parameter: str = "hover_aero.k_wl",
                      channel: str = "vel_z", factors: np.ndarray | None = None, refine: int = 7) -> dict[str, Any]:
    """The paper's fit of k_wl as printed (Sec. 2.4.2): "the coefficient with the lowest RMSE
    across the flight time" of one open-loop simulation of the whole flight.

    One rollout per value from the first sample of :func:`flight_time_mask` to the end, the
    recorded command throughout, the model ``opts`` with its ground contact (``opts.ground_contact``;
    a simulated craft that sinks rests on the floor as the simulator's does), the other
    parameters at ``fit``'s values; RMSE of ``channel`` over the flight-time samples. A
    geometric scan of ``factors`` x nominal (default 0.05-2.5, 12 values: an order of
    magnitude below the nominal and more is inside), then ``refine`` values between the
    best one's neighbours.

    Returns the best value, the range of ratios within 1 % of its RMSE (``plateau_ratio``),
    the scan, and per value the final height and the fraction of the flight spent on the floor (``rest_fraction``, CoM below rest height + 3 cm), which
    tell a floor-bound simulation (bounded error: at most the recorded motion itself) from
    one that climbs away (an error that grows with time).
    """
    names, vals = model_parameters(fit)
    if parameter not in names:
        return {}
    d = diag.data
    j = names.index(parameter)
    nominal = float(getattr(getattr(diag.p, parameter.split(".")[0]), parameter.split(".")[1]))
    mask = flight_time_mask(diag)
    i0 = int(np.argmax(mask))
    i1 = int(d.n - 1 - np.argmax(mask[::-1]))
    idx = np.arange(i0, i1 + 1)
    ok = mask[idx]
    t_fine, u_fine = actuated_command(diag, opts)
    steps = int(round((d.t[i1] - d.t[i0]) / DT)) + 1
    seg = _command_window(t_fine, u_fine, d.t[i0], steps)
    x0 = _measured_state(diag, i0)
    pred = ThorPredictor(diag.p, opts, names)
    cm = pred.compiled()
    k = np.clip(np.round((d.t[idx] - d.t[i0]) / DT).astype(int) - 1, 0, steps - 1)
    rest = diag.p.geometry.rest_height_m + 0.03

    def run(f: np.ndarray) -> list[dict[str, float]]:
        thetas = np.tile(vals, (f.size, 1))
        thetas[:, j] = nominal * f
        xs, _sf, _rc = cm.rollout_batch(np.tile(x0, (f.size, 1)), np.tile(seg[None], (f.size, 1, 1)), DT,
                                        integrator="rk4-mid", theta=thetas)
        out = []
        for b in range(f.size):
            x = np.nan_to_num(xs[b, k], nan=1e3)
            e = _errors(diag, x, idx)
            out.append({"factor": float(f[b]), "value": float(thetas[b, j]),
                        "rmse": float(np.sqrt(np.mean(e[channel][ok] ** 2))),
                        "final_height_m": float(x[-1, 2]), "rest_fraction": float(np.mean(x[ok, 2] < rest))})
        return out

    f = np.geomspace(0.05, 2.5, 12) if factors is None else np.asarray(factors, dtype=float)
    scan = run(f)
    b = int(np.argmin([r["rmse"] for r in scan]))
    if refine > 0:
        lo, hi = f[max(b - 1, 0)], f[min(b + 1, f.size - 1)]
        scan += run(np.linspace(lo, hi, refine + 2)[1:-1])
        scan.sort(key=lambda r: r["factor"])
    best = min(scan, key=lambda r: r["rmse"])
    # the values that fit as well as the best (within 1 %): a floor-bound simulation has the
    # same error, that of the recorded motion itself, for every value that keeps it down,
    # so the minimum is a plateau and its argmin is decided by the last digits
    plateau = [r["factor"] for r in scan if r["rmse"] <= 1.01 * best["rmse"]]
    rec = d.velocity[idx, 2] if channel == "vel_z" else None
    return {"parameter": parameter, "channel": channel, "best_value": best["value"], "nominal": nominal,
            "best_ratio": best["value"] / nominal, "best_rmse": best["rmse"],
            "plateau_ratio": [min(plateau), max(plateau)],
            "best_rest_fraction": best["rest_fraction"], "recorded_rest_fraction": float(np.mean(d.position[idx, 2][ok] < rest)),
            "recorded_rms": None if rec is None else float(np.sqrt(np.mean(rec[ok] ** 2))),
            "t0_s": float(d.t[i0]), "t1_s": float(d.t[i1]), "ground_contact": bool(opts.ground_contact), "scan": scan}


def attitude_error(q_pred: np.ndarray, q_meas: np.ndarray) -> np.ndarray:
    """Full rotation angle between two attitude series (rad)."""
    return np.linalg.norm(rotation_vector(quat_mul(quat_conj(q_meas), q_pred)), axis=1)
