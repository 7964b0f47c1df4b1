"""Equation error against the Cramér-Rao bound: how close the diagnosis's estimator comes to
what output-error and filter-error estimators can reach.

    python -m thor_dynamics.diagnosis.method_study [--seeds 1000] [--flights 12] [--force-mn 50] [--no-flights]

Two parts, both printed as tables (docs/diagnosis.md, "Equation error against the Cramér-Rao
bound").

**Known answer.** A 1-D double integrator, the translational channel of a hovering vehicle,

    m x'' = u(t) + f + m w(t),     y_k = x(t_k) + e_k,

with a known excitation u (three sinusoids), an unknown constant force f, white position noise
e (sd ``sigma``, at the mocap rate) and, optionally, white acceleration noise w (power spectral
density ``q``: the process noise). The unknown initial position and velocity are nuisance
parameters. Monte Carlo over seeds of:

* **equation error (EE)**, the diagnosis's own estimator: the position differentiated twice
  by the diagnosis's Savitzky-Golay kernel (:class:`.flight.Smoother`), the excitation
  smoothed by its matched kernel, the samples within the kernel's and the model-input
  smoother's reach of the ends dropped as :func:`.flight.from_streams` drops them, the
  residual's AR(p) noise model fitted and the problem whitened and solved by
  :mod:`.estimation` (two passes, as :meth:`.selection.Selector.recalibrate`). Its reported
  standard error is the larger of the Cramér-Rao one of the AR model and the 2 s block
  jackknife, as the selection reports it;
* **output error (OE)**: the model simulated (RK4 at the sample interval) from the
  parameters (x0, v0, f), Gauss-Newton on the measured positions with finite-difference
  output sensitivities, the standard error from the Fisher information with the residual's
  variance. The problem is linear in its parameters, so one Gauss-Newton step reaches the
  linear least-squares solution: a check of the machinery, asserted in the tests;
* **filter error (FEM)**: the maximum-likelihood estimate with both noises, Gauss-Newton on
  the innovations of a Kalman filter (known q and sigma; time-varying Riccati gains, which do
  not depend on the parameters in a linear model, so the innovations are affine in them).

and the Cramér-Rao bounds (CRLB): of the measurement-noise problem (q = 0) from the output
sensitivity matrix S = [1, t, t^2 / 2m] (CRLB^2 = sigma^2 [(S'S)^-1]_ff, for large n
720 m^2 sigma^2 / (n T^4)), and of the process-noise problem from the filter's Fisher
information. Efficiency = CRLB^2 / empirical variance.

**The project's own flights.** Spartan's position-hold hover (``hover_box``, 20 s) with a
constant horizontal world force (:class:`ConstantWorldForce`: the ``constant_wind`` candidate's
f with no velocity dependence, so its value is known), the blind benchmark's imperfections and
mocap misalignment drawn per seed (:func:`.blind_benchmark.imperfections`), diagnosed with the
full model; the named ``constant_wind.f_x``/``f_y`` against the force. The truth is the force as
the simulator applies it: a plug-in is evaluated at the start of each 1 ms step and held in the
spinning body frame, so its mean world direction is turned by spin x step / 2 (0.89 deg at
31 rad/s, 0.8 mN of 50 mN, :func:`held_force`); against the plug-in's own force the estimate
looks biased by that much. The empirical spread over seeds is compared with the reported
standard error and with the Cramér-Rao one of the final fit (before the jackknife and the
refitted noise model can raise it). A steady wind (:class:`.truth_effects.SteadyWind`) would
add the drag's velocity dependence, which the candidate's D term only approximates to first
order: the known answer would no longer be exact.

The output-error bound of a closed-loop flight is not the double integrator's: the
controller feeds the measurements back, and an output-error model driven by the recorded
commands would have to integrate the attitude, whose open-loop model diverges. The bounds
printed for the flights are therefore of the translational channel along the flight's valid
sample runs, with the thrust direction taken as an input, two ways:

* *OE, position noise only*: the double integrator's CRLB over multiple-shooting segments of
  1 s (free initial position and velocity on each), thrust direction known exactly: the
  bound of an output-error fit that restarts its open-loop model every second, as a model
  that diverges in open loop must. Longer segments would lower it (single shooting over a
  whole run: to ~0.3 % of it), but the model does not hold that long without feedback;
* *FEM, attitude as input*: the measured attitude's noise (sd ``sigma_att`` per axis) tilts
  the thrust m g of a hover, a white horizontal force of sd m g sigma_att per sample: as
  process noise q = (g sigma_att)^2 dt, the filter-error CRLB of the double integrator over
  each valid run. This is the floor of any estimator that takes the thrust direction from
  the mocap attitude sample by sample, as the equation error does. An output-error model that
  integrates the rotational dynamics could go below it.

Both bounds are for f alone (with the initial states); the diagnosis fits f jointly with the
recalibration, the nuisance biases and (where named) the drag term D, which can only raise
its bound. The
flights' spread also holds the per-seed imperfections, which the bound does not.
"""
from __future__ import annotations

import argparse
import math
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .estimation import ArNoise, Problem, block_rows, runs, solve, whiten_problem
from .flight import Smoother, smooth

# ----------------------------------------------------------------------------- the known-answer channel


@dataclass(frozen=True)
class Channel:
    """The known-answer problem: m x'' = u(t) + f + m w, y_k = x(t_k) + e_k."""

    mass_kg: float = 0.504
    rate_hz: float = 120.0
    duration_s: float = 20.0
    #: Position measurement noise sd (m).
    sigma_m: float = 5e-4
    #: Power spectral density of the white acceleration disturbance w (m^2/s^3); 0: none.
    q_m2_s3: float = 0.0
    force_n: float = 0.02
    x0_m: float = 0.0
    v0_m_s: float = 0.02
    #: (amplitude N, frequency Hz, phase rad) of each sinusoid of the known excitation u.
    excitation: tuple[tuple[float, float, float], ...] = ((0.05, 0.3, 0.0), (0.03, 0.7, 1.0), (0.02, 1.3, 2.0))
    #: Savitzky-Golay window (s) of the equation error's derivative kernels (the diagnosis's).
    window_s: float = 0.25
    #: Block length (s) of the equation error's jackknife (the selection's).
    block_s: float = 2.0
    ar_order_max: int = 60

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def n(self) -> int:
        return int(round(self.duration_s * self.rate_hz)) + 1

    def t(self) -> np.ndarray:
        return np.arange(self.n) * self.dt

    def truth(self) -> np.ndarray:
        return np.array([self.x0_m, self.v0_m_s, self.force_n])


PARAMS = ("x0 [m]", "v0 [m/s]", "f [N]")


def excitation(ch: Channel, t: np.ndarray) -> np.ndarray:
    """The known input u(t) (N)."""
    u = np.zeros_like(t, dtype=float)
    for a, fr, ph in ch.excitation:
        u += a * np.sin(2 * math.pi * fr * t + ph)
    return u


def excitation_response(ch: Channel, t: np.ndarray) -> np.ndarray:
    """The displacement (m) that u alone drives from rest: the double integral of u / m."""
    d = np.zeros_like(t, dtype=float)
    for a, fr, ph in ch.excitation:
        w = 2 * math.pi * fr
        d += a / w * (t * math.cos(ph) - (np.sin(w * t + ph) - math.sin(ph)) / w)
    return d / ch.mass_kg


def sensitivity(ch: Channel, t: np.ndarray) -> np.ndarray:
    """Output sensitivities dy/d(x0, v0, f) (n, 3)."""
    return np.column_stack([np.ones_like(t), t, t * t / (2 * ch.mass_kg)])


def crlb_oe(ch: Channel) -> float:
    """Cramér-Rao bound (sd) of f with measurement noise only, from the sensitivity matrix."""
    s = sensitivity(ch, ch.t())
    return float(ch.sigma_m * math.sqrt(np.linalg.inv(s.T @ s)[2, 2]))


def crlb_oe_asymptotic(ch: Channel) -> float:
    """The same for many samples: sqrt(720) m sigma / (sqrt(n) T^2)."""
    t_len = (ch.n - 1) * ch.dt
    return math.sqrt(720.0) * ch.mass_kg * ch.sigma_m / (math.sqrt(ch.n) * t_len**2)


def process_noise_cov(q: float, dt: float) -> np.ndarray:
    """Exact discrete covariance of (position, velocity) over dt of white acceleration noise."""
    return q * np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])


def measurements(ch: Channel, rng: np.random.Generator, count: int = 1) -> np.ndarray:
    """Simulated measured positions (n, count): exact sampling of the continuous system."""
    t = ch.t()
    clean = sensitivity(ch, t) @ ch.truth() + excitation_response(ch, t)
    y = np.repeat(clean[:, None], count, axis=1)
    if ch.q_m2_s3 > 0:
        lq = np.linalg.cholesky(process_noise_cov(ch.q_m2_s3, ch.dt))
        fm = np.array([[1.0, ch.dt], [0.0, 1.0]])
        s = np.zeros((2, count))
        for k in range(1, ch.n):
            s = fm @ s + lq @ rng.standard_normal((2, count))
            y[k] += s[0]
    return y + ch.sigma_m * rng.standard_normal(y.shape)


# ----------------------------------------------------------------------------- output error


def simulate(ch: Channel, theta: np.ndarray) -> np.ndarray:
    """Model positions (n, b) for parameter rows ``theta`` (b, 3): RK4 at the sample interval."""
    th = np.atleast_2d(theta)
    h = ch.dt
    t = ch.t()
    u0, um, u1 = excitation(ch, t), excitation(ch, t + 0.5 * h), excitation(ch, t + h)
    x = th[:, 0].astype(float).copy()
    v = th[:, 1].astype(float).copy()
    f = th[:, 2]
    out = np.empty((ch.n, th.shape[0]))
    out[0] = x
    m = ch.mass_kg
    for k in range(ch.n - 1):
        a0, am, a1 = (u0[k] + f) / m, (um[k] + f) / m, (u1[k] + f) / m
        # x' = v, v' = a(t): the RK4 stages of this system in closed form
        k1x, k1v = v, a0
        k2x, k2v = v + 0.5 * h * k1v, am
        k3x, k3v = v + 0.5 * h * k2v, am
        k4x, k4v = v + h * k3v, a1
        x = x + h / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x)
        v = v + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
        out[k + 1] = x
    return out


@dataclass
class OeResult:
    theta: np.ndarray       # (b, 3)
    se: np.ndarray          # (b, 3) from the Fisher information with the residual variance
    steps: list[float]      # largest step of each iteration, in CRLB units of f
    iterations: int


def output_error(ch: Channel, y: np.ndarray, theta0: np.ndarray | None = None, max_iter: int = 5,
                 tol: float = 1e-6) -> OeResult:
    """Gauss-Newton on the measured positions ``y`` (n, b), finite-difference sensitivities."""
    b = y.shape[1]
    th = np.tile(np.array([0.0, 0.0, 0.0]) if theta0 is None else theta0, (b, 1)).astype(float)
    delta = np.array([1e-3, 1e-3, 1e-3])
    scale = crlb_oe(ch) if ch.sigma_m > 0 else 1.0
    steps: list[float] = []
    info = np.eye(3)
    res = y.copy()
    for _it in range(max_iter):
        # the nominal and the +/- perturbed simulations of every seed in one batch
        batch = [th] + [th + s * delta[j] * np.eye(3)[j] for j in range(3) for s in (1.0, -1.0)]
        sim = simulate(ch, np.vstack(batch)).reshape(ch.n, 7, b)
        yhat = sim[:, 0, :]
        sens = np.stack([(sim[:, 1 + 2 * j, :] - sim[:, 2 + 2 * j, :]) / (2 * delta[j]) for j in range(3)], axis=2)
        # the sensitivities of a linear model are the same for every seed: one information matrix
        s0 = sens[:, 0, :]
        info = s0.T @ s0
        res = y - yhat
        step = np.linalg.solve(info, s0.T @ res).T
        th = th + step
        steps.append(float(np.max(np.abs(step[:, 2]))) / scale)
        if steps[-1] < tol:
            break
    res = y - simulate(ch, th)
    s2 = np.sum(res**2, axis=0) / (ch.n - 3)
    se = np.sqrt(np.outer(s2, np.diag(np.linalg.inv(info))))
    return OeResult(th, se, steps, len(steps))


def linear_least_squares(ch: Channel, y: np.ndarray) -> np.ndarray:
    """The closed-form least-squares parameters (b, 3) of the same problem."""
    t = ch.t()
    s = sensitivity(ch, t)
    sol, *_ = np.linalg.lstsq(s, y - excitation_response(ch, t)[:, None], rcond=None)
    return np.asarray(sol.T)


# ----------------------------------------------------------------------------- filter error


@dataclass
class KalmanWhitener:
    """The innovations of the Kalman filter of the noise part of the double integrator (state
    (position, velocity) starting known, white acceleration noise of density q, position noise
    sd sigma), each divided by its sd: the whitening operator of the filter-error likelihood."""

    dt: float
    sigma_m: float
    q_m2_s3: float
    n: int
    gains: np.ndarray = field(init=False)      # (n, 2)
    sd: np.ndarray = field(init=False)         # (n,)

    def __post_init__(self) -> None:
        fm = np.array([[1.0, self.dt], [0.0, 1.0]])
        qd = process_noise_cov(self.q_m2_s3, self.dt)
        p = np.zeros((2, 2))
        self.gains = np.zeros((self.n, 2))
        self.sd = np.zeros(self.n)
        for k in range(self.n):
            if k:
                p = fm @ p @ fm.T + qd
            v = p[0, 0] + self.sigma_m**2
            g = p[:, 0] / v
            self.gains[k] = g
            self.sd[k] = math.sqrt(v)
            p = p - np.outer(g, p[0, :])

    def apply(self, r: np.ndarray) -> np.ndarray:
        """Normalised innovations (n, k) of residual signals ``r`` (n, k)."""
        fm = np.array([[1.0, self.dt], [0.0, 1.0]])
        s = np.zeros((2, r.shape[1]))
        out = np.empty_like(r, dtype=float)
        for k in range(self.n):
            if k:
                s = fm @ s
            nu = r[k] - s[0]
            out[k] = nu / self.sd[k]
            s = s + np.outer(self.gains[k], nu)
        return out


def filter_error(ch: Channel, y: np.ndarray, kf: KalmanWhitener | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Filter-error ML parameters (b, 3) and their Cramér-Rao sd (3,): one Gauss-Newton step on
    the innovations (exact: they are affine in the parameters)."""
    t = ch.t()
    kf = KalmanWhitener(ch.dt, ch.sigma_m, ch.q_m2_s3, ch.n) if kf is None else kf
    sw = kf.apply(sensitivity(ch, t))
    nu0 = kf.apply(y - excitation_response(ch, t)[:, None])
    info = sw.T @ sw
    th = np.linalg.solve(info, sw.T @ nu0).T
    return th, np.sqrt(np.diag(np.linalg.inv(info)))


def crlb_fem(ch: Channel) -> float:
    """Cramér-Rao bound (sd) of f with both noises (the filter-error likelihood's)."""
    return float(filter_error(ch, np.zeros((ch.n, 1)))[1][2])


def crlb_fem_runs(lengths: list[int], dt: float, mass_kg: float, sigma_m: float, q_m2_s3: float,
                  segment_s: float | None = None) -> float:
    """The filter-error CRLB (sd) of one constant force over several runs of samples (each its
    own initial state), or over multiple-shooting segments of ``segment_s`` within them."""
    info = 0.0
    for n in lengths:
        parts = [n] if segment_s is None else _split(n, max(int(round(segment_s / dt)) + 1, 3))
        for m in parts:
            if m < 3:
                continue
            ch = Channel(mass_kg=mass_kg, rate_hz=1.0 / dt, duration_s=(m - 1) * dt, sigma_m=sigma_m, q_m2_s3=q_m2_s3)
            info += crlb_fem(ch) ** -2
    return math.inf if info <= 0 else 1.0 / math.sqrt(info)


def _split(n: int, m: int) -> list[int]:
    return [m] * (n // m) + ([n % m] if n % m >= 3 else [])


# ----------------------------------------------------------------------------- equation error


@dataclass
class EeSetup:
    """What the equation error of the channel needs that does not depend on the noise."""

    smoother: Smoother
    mask: np.ndarray
    u_smoothed: np.ndarray
    block: np.ndarray


def ee_setup(ch: Channel) -> EeSetup:
    dt = ch.dt
    window = max(int(round(ch.window_s / dt)) | 1, 7)
    sm = Smoother.savgol(window, dt)
    n = ch.n
    # as flight.from_streams: the kernel's half width and the model inputs' 0.25 s are invalid
    reach = sm.half_width + int(round(0.25 / dt))
    mask = np.ones(n, dtype=bool)
    mask[:reach] = False
    mask[-reach:] = False
    t = ch.t()
    u_s = smooth(excitation(ch, t)[:, None], sm.force)[:, 0]
    return EeSetup(sm, mask, u_s, np.floor(t / ch.block_s).astype(int))


@dataclass
class EeResult:
    value: float
    se_crlb: float       # Cramér-Rao sd under the fitted AR noise model
    se_reported: float   # the larger of it and the block jackknife (as the selection reports)
    ar_order: int


def equation_error(ch: Channel, y: np.ndarray, es: EeSetup | None = None) -> EeResult:
    """The diagnosis's estimator on one record ``y`` (n,)."""
    es = ee_setup(ch) if es is None else es
    acc = smooth(y[:, None], es.smoother.acc[::-1])[:, 0]
    target = ch.mass_kg * acc - es.u_smoothed
    pr = Problem(target[:, None], np.ones((ch.n, 1, 1)), ["f [N]"], [0], es.mask)
    # ordinary least squares, then the AR noise model of its residual, twice (as recalibrate)
    fit = solve(whiten_problem(pr, {0: ArNoise(np.zeros(0), 1.0)}), pr.names)
    noise = ArNoise(np.zeros(0), 1.0)
    w = whiten_problem(pr, {0: noise})
    for _ in range(2):
        res = pr.target[:, 0] - pr.columns[:, 0, :] @ fit.params
        noise = ArNoise.fit(res, pr.mask, ch.ar_order_max)
        w = whiten_problem(pr, {0: noise})
        fit = solve(w, pr.names)
    blk = block_rows(w, es.block, {0: noise.order}, clean=False)
    blocks = [b for b in np.unique(blk) if b >= 0]
    se_rep = float(fit.bse[0])
    if len(blocks) >= 4:
        est = np.array([solve(w, pr.names, rows=blk != b).params[0] for b in blocks])
        nb = len(blocks)
        se_rep = max(se_rep, float(math.sqrt((nb - 1) / nb * np.sum((est - est.mean()) ** 2))))
    return EeResult(float(fit.params[0]), float(fit.bse[0]), se_rep, noise.order)


def ee_exact_gls_sd(ch: Channel, es: EeSetup | None = None) -> float:
    """The sd of the best linear unbiased estimate of f from the equation-error rows alone, with
    their exact noise covariance (what the AR whitening approximates): m^2 L Sigma L', L the
    second-derivative kernel on the valid rows, Sigma the positions' noise covariance."""
    es = ee_setup(ch) if es is None else es
    n = ch.n
    idx = np.flatnonzero(es.mask)
    # L: the rows of smooth(., acc[::-1]) at the valid samples (all inside: no edge padding)
    c = es.smoother.acc
    h = c.size // 2
    lm = np.zeros((idx.size, n))
    for r, i in enumerate(idx):
        lm[r, i - h:i + h + 1] = c
    cov = ch.sigma_m**2 * np.eye(n)
    if ch.q_m2_s3 > 0:
        t = ch.t()
        tm = np.minimum.outer(t, t)
        # position of integrated white acceleration noise: cov = q (s^2 t / 2 - s^3 / 6), s = min
        tx = np.maximum.outer(t, t)
        cov = cov + ch.q_m2_s3 * (tm**2 * tx / 2.0 - tm**3 / 6.0)
    ce = ch.mass_kg**2 * (lm @ cov @ lm.T)
    ones = np.ones(idx.size)
    return float(1.0 / math.sqrt(ones @ np.linalg.solve(ce, ones)))


# ----------------------------------------------------------------------------- Monte Carlo


@dataclass
class MethodStats:
    method: str
    bias: float
    std: float
    mean_se: float
    crlb: float
    n: int

    @property
    def efficiency(self) -> float:
        return self.crlb**2 / self.std**2 if self.std > 0 else math.nan

    @property
    def bias_se(self) -> float:
        return self.std / math.sqrt(self.n)


def stats(method: str, est: np.ndarray, se: np.ndarray, truth: float, crlb: float) -> MethodStats:
    return MethodStats(method, float(np.mean(est) - truth), float(np.std(est, ddof=1)), float(np.mean(se)), crlb,
                       int(est.size))


def monte_carlo(ch: Channel, seeds: int, seed0: int = 0, methods: tuple[str, ...] = ("EE", "OE", "FEM"),
                progress: Callable[[str], None] | None = None) -> list[MethodStats]:
    """Each method's bias, spread and mean reported SE of f over ``seeds`` records."""
    rng = np.random.default_rng(seed0)
    y = measurements(ch, rng, seeds)
    bound = crlb_fem(ch)
    out = []
    if "EE" in methods:
        es = ee_setup(ch)
        rr = [equation_error(ch, y[:, i], es) for i in range(seeds)]
        out.append(stats("equation error (AR-whitened GLS), CRLB se", np.array([r.value for r in rr]),
                         np.array([r.se_crlb for r in rr]), ch.force_n, bound))
        out.append(stats("equation error, reported se (max with jackknife)", np.array([r.value for r in rr]),
                         np.array([r.se_reported for r in rr]), ch.force_n, bound))
        if progress:
            progress("EE done")
    if "OE" in methods:
        oe = output_error(ch, y)
        out.append(stats("output error (Gauss-Newton)", oe.theta[:, 2], oe.se[:, 2], ch.force_n, bound))
    if "FEM" in methods:
        th, sd = filter_error(ch, y)
        out.append(stats("filter error (Kalman, Gauss-Newton)", th[:, 2], np.full(seeds, sd[2]), ch.force_n, bound))
    return out


def hover_q(g: float, sigma_att_rad: float, dt: float) -> float:
    """Process-noise density (m^2/s^3) of the hover thrust m g tilted by white attitude noise."""
    return (g * sigma_att_rad) ** 2 * dt


# ----------------------------------------------------------------------------- the flights


class ConstantWorldForce:
    """A constant horizontal force in the world frame (N): the constant_wind candidate's f with
    no dependence on the craft's velocity, so that its value is known exactly."""

    def __init__(self, force_n: tuple[float, float]) -> None:
        self.force = np.array([force_n[0], force_n[1], 0.0])

    def __call__(self, t: float, state: Any, command: dict) -> tuple[np.ndarray, np.ndarray]:
        from .truth_effects import _body_from_world

        return _body_from_world(np.array(state.quaternion), self.force), np.zeros(3)


def held_force(force_n: tuple[float, float], spin_rad_s: float, step_s: float) -> tuple[float, float]:
    """The mean world force a plug-in applies: the simulator evaluates it at the start of each
    step and holds it in the body frame, which turns by spin x step over the step, so the mean
    is the force turned by spin x step / 2 and scaled by sinc (at 31 rad/s and 1 ms: 0.89 deg)."""
    a = 0.5 * spin_rad_s * step_s
    k = math.sin(a) / a if a else 1.0
    c, s = math.cos(a), math.sin(a)
    return (k * (c * force_n[0] - s * force_n[1]), k * (s * force_n[0] + c * force_n[1]))


@dataclass
class FlightRow:
    seed: int
    truth: tuple[float, float]      # the force held as the simulator applies it
    nominal: tuple[float, float]    # the plug-in's force
    named: bool
    form: list[str]
    value: tuple[float, float]
    se_reported: tuple[float, float]
    se_crlb: tuple[float, float]
    oe_floor: float
    fem_floor: float
    usable_s: float
    error: str | None = None


def fly(seed: int, force_n: float, workdir: Path, duration_s: float = 20.0) -> FlightRow:
    """One hover_box flight with a constant world force of ``force_n`` along :data:`DIRECTION`
    (and the benchmark's imperfections and mocap misalignment of ``seed``), diagnosed."""
    from ..model import ModelOptions
    from ..params import load_vehicle
    from ..simulator import SimConfig
    from . import blind_benchmark as bb
    from .flight import DiagnosisInputError
    from .tool import diagnose

    p0 = load_vehicle("spartan")
    truth_p, plugs, imp = bb.imperfections(p0, np.random.default_rng(seed))
    nominal = (DIRECTION[0] * force_n, DIRECTION[1] * force_n)
    nan2 = (math.nan, math.nan)
    row = FlightRow(seed, nan2, nominal, False, [], nan2, nan2, nan2, math.nan, math.nan, 0.0)
    rec, err = bb._fly(truth_p, "hover_box", seed, workdir / f"s{seed}", plugs + [ConstantWorldForce(nominal)],
                       ModelOptions(), {"mocap_misalignment": tuple(imp["mocap_misalignment_rad"])}, duration_s)
    if err:
        row.error = err
        return row
    try:
        res = diagnose(rec, p0, "full", rollouts=False)
    except DiagnosisInputError as exc:
        row.error = str(exc)
        return row
    finally:
        shutil.rmtree(rec, ignore_errors=True)
    seg = next((s for s in res.segments if s.selector is not None), None)
    if seg is None or seg.selector is None:
        row.error = "no analysed segment"
        return row
    sel = seg.selector
    fl = res.flight
    mask = sel.base.mask
    row.truth = held_force(nominal, float(np.mean(fl.rates[mask, 2])), SimConfig().dt_s)
    keys = ("constant_wind.f_x [N]", "constant_wind.f_y [N]")
    e = next((e for e in seg.findings["named"] if e["candidate"] == "constant_wind"), None)
    if e is not None:
        row.named = True
        row.form = list(e["form"])
        row.value = (float(e["values"][keys[0]]), float(e["values"][keys[1]]))
        row.se_reported = (float(e["se"][keys[0]]), float(e["se"][keys[1]]))
        fit = sel.fit(sel.terms)[0]
        row.se_crlb = (fit.se(keys[0]), fit.se(keys[1]))
    lengths = [b - a for a, b in runs(mask)]
    row.usable_s = float(np.count_nonzero(mask) * fl.dt)
    sn = p0.sensors
    m = p0.rigid_body.mass_kg
    row.oe_floor = crlb_fem_runs(lengths, fl.dt, m, sn.mocap_position_noise_m, 0.0, segment_s=1.0)
    row.fem_floor = crlb_fem_runs(lengths, fl.dt, m, sn.mocap_position_noise_m,
                                  hover_q(p0.environment.gravity_m_s2, sn.mocap_attitude_noise_rad, fl.dt))
    return row


DIRECTION = (0.8, 0.6)


# ----------------------------------------------------------------------------- printing


def _fmt(x: float) -> str:
    return f"{x:.3g}"


def known_answer_table(ch: Channel, seeds: int, label: str) -> list[str]:
    lines = [f"{label}: m = {ch.mass_kg} kg, {ch.rate_hz:g} Hz, {ch.duration_s:g} s, sigma = {ch.sigma_m * 1e3:g} mm, "
             f"q = {ch.q_m2_s3:.3g} m^2/s^3, f = {ch.force_n:g} N, {seeds} seeds"]
    bound = crlb_fem(ch)
    lines.append(f"  CRLB of f: {_fmt(bound)} N"
                 + (f" (sensitivity matrix; large-n formula {_fmt(crlb_oe_asymptotic(ch))} N)" if ch.q_m2_s3 == 0 else
                    f" (filter error; measurement noise alone {_fmt(crlb_oe(ch))} N)")
                 + f"; equation error with its exact noise covariance: {_fmt(ee_exact_gls_sd(ch))} N")
    lines.append(f"  {'method':<50} {'bias':>10} {'emp. std':>10} {'mean se':>10} {'std/CRLB':>9} {'effic.':>8}")
    for s in monte_carlo(ch, seeds):
        lines.append(f"  {s.method:<50} {_fmt(s.bias):>10} {_fmt(s.std):>10} {_fmt(s.mean_se):>10} "
                     f"{s.std / s.crlb:>9.2f} {s.efficiency:>8.2g}")
    return lines


def q_sweep_table(ch: Channel, qs: tuple[float, ...], seeds: int) -> list[str]:
    """Equation error against the bound as the process noise grows from none to the hover's."""
    lines = [f"equation error as the process noise grows ({seeds} seeds each; sigma = {ch.sigma_m * 1e3:g} mm, "
             f"{ch.duration_s:g} s)",
             f"  {'q (m^2/s^3)':>12} {'CRLB (N)':>10} {'EE exact cov':>13} {'EE emp. std':>12} {'EE mean se':>11} "
             f"{'std/CRLB':>9} {'se/std':>7}"]
    for i, q in enumerate(qs):
        c = replace(ch, q_m2_s3=q)
        y = measurements(c, np.random.default_rng(1000 + i), seeds)
        es = ee_setup(c)
        rr = [equation_error(c, y[:, k], es) for k in range(seeds)]
        est = np.array([r.value for r in rr])
        se = float(np.mean([r.se_reported for r in rr]))
        sd = float(np.std(est, ddof=1))
        bound = crlb_fem(c)
        lines.append(f"  {q:>12.3g} {_fmt(bound):>10} {_fmt(ee_exact_gls_sd(c, es)):>13} {_fmt(sd):>12} {_fmt(se):>11} "
                     f"{sd / bound:>9.2f} {se / sd:>7.2f}")
    return lines


def flights_table(rows: list[FlightRow], force_n: float) -> list[str]:
    ok = [r for r in rows if r.error is None and r.named]
    lines = [f"hover_box, Spartan, constant world force {1e3 * force_n:g} mN along (0.8, 0.6): {len(rows)} flights, "
             f"{len(ok)} named constant_wind"]
    lines.append(f"  {'seed':>5} {'truth held (mN)':>17} {'estimate (mN)':>17} {'reported se':>13} {'CRLB se':>13} "
                 f"{'form':>5}")
    for r in rows:
        if r.error is not None:
            lines.append(f"  {r.seed:>5} flight failed: {r.error}")
            continue
        if not r.named:
            lines.append(f"  {r.seed:>5} constant_wind not named")
            continue
        lines.append(f"  {r.seed:>5} {1e3 * r.truth[0]:>8.3f},{1e3 * r.truth[1]:>8.3f} {1e3 * r.value[0]:>8.3f},"
                     f"{1e3 * r.value[1]:>8.3f} {1e3 * r.se_reported[0]:>6.3f},{1e3 * r.se_reported[1]:>6.3f} "
                     f"{1e3 * r.se_crlb[0]:>6.3f},{1e3 * r.se_crlb[1]:>6.3f} {len(r.form):>5}")
    if len(ok) >= 3:
        err = np.array([[r.value[j] - r.truth[j] for j in range(2)] for r in ok])
        nom = np.array([[r.value[j] - r.nominal[j] for j in range(2)] for r in ok])
        rep = np.array([r.se_reported for r in ok])
        cr = np.array([r.se_crlb for r in ok])
        fem = float(np.mean([r.fem_floor for r in ok]))
        oe = float(np.mean([r.oe_floor for r in ok]))
        for j, ax in enumerate(("f_x", "f_y")):
            z = err[:, j] / rep[:, j]
            sd = float(err[:, j].std(ddof=1))
            lines.append(f"  {ax}: bias {1e3 * err[:, j].mean():+.3f} mN (against the plug-in's force "
                         f"{1e3 * nom[:, j].mean():+.3f}), empirical std {1e3 * sd:.3f} mN, mean reported se "
                         f"{1e3 * rep[:, j].mean():.3f} mN, mean CRLB se {1e3 * cr[:, j].mean():.3f} mN, "
                         f"std/FEM floor {sd / fem:.2f}, |error| <= 2 reported se {int(np.sum(np.abs(z) <= 2))} "
                         f"of {len(ok)}")
        lines.append(f"  bounds of f (one axis, f alone), mean over flights: FEM with the attitude as input "
                     f"{1e3 * fem:.3f} mN; OE position noise only, 1 s multiple shooting {1e3 * oe:.3f} mN; "
                     f"mean usable {np.mean([r.usable_s for r in ok]):.1f} s")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m thor_dynamics.diagnosis.method_study",
                                 description=__doc__.split("\n\n")[0] if __doc__ else None)
    ap.add_argument("--seeds", type=int, default=1000, help="Monte Carlo seeds of the known-answer part (default 1000)")
    ap.add_argument("--flights", type=int, default=12, help="hover_box flights (default 12: seeds 101-112)")
    ap.add_argument("--force-mn", type=float, default=50.0, help="the flights' constant force, mN (default 50)")
    ap.add_argument("--no-flights", action="store_true", help="only the known-answer part")
    a = ap.parse_args(argv)
    if not 3 <= a.seeds <= 5000:
        print(f"--seeds {a.seeds}: give 3 to 5000 Monte Carlo seeds", file=sys.stderr)
        return 2
    if not a.no_flights and not 3 <= a.flights <= 100:
        print(f"--flights {a.flights}: give 3 to 100 flights (or --no-flights)", file=sys.stderr)
        return 2
    if not (math.isfinite(a.force_mn) and 0 < a.force_mn <= 200):
        print(f"--force-mn {a.force_mn}: give a force in (0, 200] mN", file=sys.stderr)
        return 2
    base = Channel()
    for line in known_answer_table(base, a.seeds, "measurement noise only"):
        print(line, flush=True)
    q = hover_q(9.81, 0.002, base.dt)
    for line in known_answer_table(replace(base, q_m2_s3=q), a.seeds,
                                   "with process noise (the hover thrust tilted by 2 mrad of attitude noise)"):
        print(line, flush=True)
    for line in q_sweep_table(base, (0.0, 3.2e-10, 3.2e-9, 3.2e-8, 3.2e-7, q), min(a.seeds, 200)):
        print(line, flush=True)
    if a.no_flights:
        return 0
    rows = []
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(a.flights):
            rows.append(fly(101 + i, 1e-3 * a.force_mn, Path(tmp)))
    for line in flights_table(rows, 1e-3 * a.force_mn):
        print(line)
    print(f"  ({time.perf_counter() - t0:.0f} s of flights)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
