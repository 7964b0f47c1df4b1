"""Output error: the fitted model driven by the recorded commands, as the paper compared it.

:func:`short_horizon` predicts 1 s from measured states on every held-out block (so that
drift does not hide where the mismatch is) with THOR's compiled model, before (the
recalibrated model) and after (with what was named), and gives the RMSE per flight channel:
the fit shown improving. The initial state of each rollout:

* position: the mocap; body rates: the gyro (bias-corrected);
* attitude: the mocap attitude averaged over 0.52 s about the start after the gyro has
  carried each neighbour to it (one mocap attitude has ~2 mrad of noise, enough to tilt the
  lift and move a 1 s rollout by ~5 mm; the gyro's rotation over a fraction of a second is
  far better);
* velocity: the smoothed velocity made consistent with the model's own acceleration over the
  smoothing window (v0 = v_s - sum_j c_j D(j dt), D the model's displacement from its
  acceleration, c the derivative kernel): the window is longer than a revolution and averages
  out the once-per-revolution velocity that a body-fixed in-plane force drives.

Named terms enter as an extra body wrench evaluated on the measured states (exact up to the
state error over 1 s), actuator terms as the transformed command itself.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from .flight import rotations
from .setup import GYRO_BIAS, Setup, gyro_aided_attitude

CHANNELS = ("omega_z", "vel_z", "pos_z", "horizontal_position", "attitude")
UNITS = {"omega_z": "rad/s", "vel_z": "m/s", "pos_z": "m", "horizontal_position": "m", "attitude": "rad"}
DT = 1e-3


def initial_attitude(setup: Setup, bias: np.ndarray, window: int | None = None) -> np.ndarray:
    """The mocap attitude averaged through the gyro (N, 4) (see the module docstring)."""
    f = setup.flight
    return gyro_aided_attitude(f, (4 * f.smoother.half_width + 1) if window is None else window, bias)


def initial_velocity(setup: Setup, starts: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
    """Initial velocities (b, 3) consistent with the smoothed velocity and the model's own
    acceleration (N, 3, world)."""
    f = setup.flight
    c = f.smoother.vel[::-1]
    h = (c.size - 1) // 2
    lags = np.arange(-h, h + 1)
    out = np.empty((len(starts), 3))
    for b, i in enumerate(starts):
        idx = np.clip(i + lags, 0, f.n - 1)
        a = acceleration[idx]
        dv = np.zeros_like(a)
        dd = np.zeros_like(a)
        for sgn in (1, -1):
            for k in range(1, h + 1):
                j, jp = h + sgn * k, h + sgn * (k - 1)
                dv[j] = dv[jp] + sgn * 0.5 * f.dt * (a[j] + a[jp])
                dd[j] = dd[jp] + sgn * 0.5 * f.dt * (dv[j] + dv[jp])
        out[b] = c @ (f.position[idx] - dd)
    return out


class ModelView:
    """One fitted model for the rollouts: options, calibration values, extra body wrench on the
    grid (N, 6), the command the actuators apply (1 ms grid), the gyro bias."""

    def __init__(self, opts: Any, names: tuple[str, ...], values: np.ndarray, extra: np.ndarray | None,
                 command: tuple[np.ndarray, np.ndarray], bias: np.ndarray) -> None:
        self.opts, self.names, self.values, self.extra, self.command, self.bias = opts, names, values, extra, command, bias


def calibration_values(setup: Setup, fit: Any) -> np.ndarray:
    """The calibration parameters' values of a fit (the vehicle's plus the fitted changes)."""
    return np.array([setup.theta0[j] + fit.params[j] for j in range(len(setup.calib_names))])


def applied_terms(setup: Setup, terms: Any, opts: Any) -> tuple[Any, tuple[np.ndarray, np.ndarray]]:
    """The model options and the 1 ms command a model with ``terms`` (selection terms) flies:
    a switch term's option changes, an actuator term's transformed command. Wrench terms are
    not here (they are an extra wrench, which needs the fit's values)."""
    from dataclasses import replace

    tf, uf = setup.fine_command()
    dt = float(tf[1] - tf[0])
    for t in terms:
        c = t.cand
        if c.kind == "switch":
            sw = next(x for x in setup.pred.switches() if x.name == c.switch)
            opts = replace(opts, **dict(sw.changes))
        elif c.kind == "actuator" and c.command_transform is not None:
            uf = c.command_transform(uf, float(t.nl or 0.0), dt, setup)
    return opts, (tf, uf)


def short_horizon(setup: Setup, model: ModelView, mask: np.ndarray, horizon_s: float = 1.0) -> dict[str, Any]:
    """RMSE per channel of ``horizon_s`` predictions from measured states within ``mask``."""
    from ..compiled import compiled_model
    from .predictors import ThorPredictor

    f = setup.flight
    p = setup.vehicle.thor
    assert p is not None
    per = int(round(horizon_s / f.dt))
    starts = []
    i = 0
    while i + per < f.n:
        if np.all(mask[i:i + per + 1]):
            starts.append(i)
            i += per
        else:
            i += 1
    if not starts or f.quaternion is None:
        return {"segments": 0}
    st = np.array(starts)
    steps = int(round(horizon_s / DT))
    pred = ThorPredictor(setup.vehicle, model.opts)
    wings = pred.wing_angles(f.t, f.command)
    rates = np.nan_to_num(f.rates) - model.bias
    q0 = initial_attitude(setup, model.bias)
    x0 = np.hstack([f.position[st], f.velocity[st], q0[st], rates[st], wings[st]])
    # the model's own world acceleration at the measured states: R F / m - g e_z
    lin = setup.lin
    force = lin.wrench[:, 0:3].copy()
    for j, nm in enumerate(setup.calib_names):
        if nm in model.names:
            force += lin.d_theta[:, 0:3, j] * (model.values[model.names.index(nm)] - setup.theta0[j])
    if model.extra is not None:
        force = force + model.extra[:, 0:3]
    acc = np.einsum("nij,nj->ni", setup.rot, force) / setup.vehicle.mass_kg
    acc[:, 2] -= setup.vehicle.gravity_m_s2
    x0[:, 3:6] = initial_velocity(setup, st, acc)
    tf, uf = model.command
    u = np.empty((len(starts), steps, uf.shape[1]))
    ex = None if model.extra is None else np.empty((len(starts), steps, 6))
    for b, i in enumerate(starts):
        j0 = int(round((f.t[i] - tf[0]) / DT))
        seg = uf[j0:j0 + steps]
        if seg.shape[0] < steps:
            seg = np.vstack([seg, np.repeat(seg[-1:], steps - seg.shape[0], axis=0)])
        u[b] = seg
        if ex is not None and model.extra is not None:
            k = np.clip(np.floor((f.t[i] + DT * np.arange(steps) - f.t[0]) / f.dt).astype(int), 0, f.n - 1)
            ex[b] = model.extra[k]
    cm = compiled_model(p, model.opts, free=model.names)
    th = np.tile(model.values, (len(starts), 1)) if model.names else None
    xs, _sf, _rc = cm.rollout_batch(x0, u, DT, extra=ex, integrator="rk4-mid", theta=th)
    errs: dict[str, list] = {c: [] for c in CHANNELS}
    seg_err: dict[str, list] = {c: [] for c in CHANNELS}
    for b, i in enumerate(starts):
        idx = np.arange(i + 1, i + per + 1)
        k = np.clip(np.round((f.t[idx] - f.t[i]) / DT).astype(int) - 1, 0, steps - 1)
        x = xs[b, k]
        e = {"omega_z": x[:, 12] - rates[idx, 2], "vel_z": x[:, 5] - f.velocity[idx, 2],
             "pos_z": x[:, 2] - f.position[idx, 2],
             "horizontal_position": np.linalg.norm(x[:, 0:2] - f.position[idx, 0:2], axis=1)}
        zp = rotations(x[:, 6:10])[:, :, 2]
        zm = rotations(q0[idx])[:, :, 2]
        e["attitude"] = np.arccos(np.clip(np.sum(zp * zm, axis=1), -1.0, 1.0))
        for c in CHANNELS:
            errs[c].append(e[c])
            seg_err[c].append(float(np.sqrt(np.mean(e[c] ** 2))))
    out: dict[str, Any] = {"segments": len(starts), "horizon_s": horizon_s, "segment_t0_s": [float(f.t[i]) for i in starts]}
    for c in CHANNELS:
        out[c] = float(np.sqrt(np.mean(np.concatenate(errs[c]) ** 2)))
    out["per_segment"] = seg_err
    return out


def bias_of(names: list[str], values: np.ndarray) -> np.ndarray:
    return np.array([float(values[names.index(n)]) if n in names else 0.0 for n in GYRO_BIAS])
