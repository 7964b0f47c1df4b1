"""Model-mismatch diagnosis: recalibrate, locate, name, fit, and show the fit improve.

Equation error is the fast path. At every measured sample the model's wrench (its forces
and torques at the *measured* state and the recorded command) is compared with the wrench
the measured motion needs:

    world force  m (a + g e_z)          (a: mocap, Savitzky-Golay second derivative)
    body torque  I w_dot + w x I w      (w: gyro; Eq. 3)

Both sides carry the same linear smoothing (:func:`.data.matched_kernels`). The model is
linear in the parameters that are refitted (k_wd, k_wl, k_dd, c_ge, k_fl, k_fd all scale
one term of Eqs. 21-27) and each candidate adds columns linear in its own parameters (one
nonlinear parameter at most, searched on an interval), so every fit is a weighted linear
least-squares problem: a candidate costs milliseconds, not rollouts.

Selection (forward, one candidate per round):

* the samples are split into alternating blocks (train / held out);
* a candidate passes when, fitted on the train blocks together with the recalibrated
  parameters, it lowers an information criterion computed with the *effective* sample
  size of autocorrelated residuals, n_eff = n (1 - rho) / (1 + rho), rho the lag-1
  autocorrelation, by more than ``bic_margin``, and improves the held-out blocks
  consistently (t statistic of the per-block improvements > ``t_min``) by a relative
  amount > ``min_gain``;
* a candidate that passes is confirmed by output error (:meth:`Diagnoser.output_error_check`:
  its 1 s held-out rollouts must improve in its own flight channels), or not named;
* the best passing candidate is named; another one from a different family whose held-out
  gain is within ``ambiguity_ratio`` of it and which no longer passes once the best is in
  is reported as "ambiguous between ...";
* when nothing passes, the remaining residual of each channel is tested against measured
  variables (correlation ratio in quantile bins): the generic fallback.

Output error then shows the result: short-horizon rollouts from measured states (1 s,
held-out blocks) and an open-loop replay of the recorded commands (:mod:`.replay`).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import minimize_scalar

from ..model import ModelOptions, ground_effect_ratio
from ..params import VehicleParams
from .candidates import IMU_BIAS, LIBRARY, Candidate
from .data import FlightData, _sg, matched_kernels, quat_conj, quat_mul, rotation_vector, smooth
from .predictor import ThorPredictor, rotations

CHANNELS = ("force_x_world", "force_y_world", "force_z_world", "torque_x_body", "torque_y_body", "torque_z_body")
#: The flight channels (short-horizon rollouts) that each wrench channel drives.
FLIGHT_CHANNELS = {
    "force_x_world": ("horizontal_position",), "force_y_world": ("horizontal_position",),
    "force_z_world": ("vel_z", "pos_z"), "torque_x_body": ("attitude",), "torque_y_body": ("attitude",),
    "torque_z_body": ("omega_z",),
}
#: Which flight channel each wrench channel drives (for the report).
CHANNEL_EFFECT = {
    "force_x_world": "horizontal position", "force_y_world": "horizontal position", "force_z_world": "vel_z, pos_z",
    "torque_x_body": "attitude", "torque_y_body": "attitude", "torque_z_body": "omega_z",
}


@dataclass(frozen=True)
class Settings:
    """Selection thresholds (chosen on null recordings, docs/diagnosis.md)."""

    block_s: float = 2.0
    bic_margin: float = 10.0
    t_min: float = 1.0
    #: ... or so many held-out blocks better that chance (each block better with p = 1/2 under
    #: no effect) gives it with at most this probability (see passes)
    blocks_chance: float = 0.25
    min_gain: float = 0.02
    ambiguity_ratio: float = 0.8
    max_terms: int = 4
    implausible_ratio: float = 2.5
    imu_bias_sigmas: float = 4.0
    #: Fit what is left of the gyro bias (after the mocap check) as nuisance parameters.
    gyro_nuisance: bool = True
    #: ... bounded to this many standard errors of the mocap check (see Diagnoser.fit).
    gyro_nuisance_bound_se: float = 4.0
    #: Name a candidate only if its 1 s held-out rollouts (output error, compiled model)
    #: improve in every flight channel its wrench channels drive (see output_error_check).
    output_error_gate: bool = True
    #: Own channels: wrench channels with at least this share of the best channel's gain.
    own_channel_share: float = 0.5
    #: Side channels may get this much worse in the rollouts (relative RMSE).
    side_channel_tolerance: float = 0.10
    #: ... and counts as worse only if the per-segment differences say so beyond the noise:
    #: mean worse by more than this many standard errors of the paired differences.
    side_channel_se: float = 2.0
    #: Slow (1 s) residual, weighted units, above which a channel that no measured variable
    #: explains but which lives in one stretch of time is unexplained ("brief").
    brief_slow_rms: float = 1.0
    #: Margin (s) on each side of a brief residual's half-peak run for the windowed search:
    #: none, since the centred 1 s mean of a step crosses half its height at the step itself
    #: (docs/diagnosis.md: 1 s of margin made the window wider than the effect).
    window_pad_s: float = 0.0
    #: The windowed search also tries the run holding the peak of the slow residual above this
    #: fraction of the peak (besides the half-peak runs; see Diagnoser.hot_spans).
    window_low_fraction: float = 0.25


class Context:
    """One model variant at the measured samples: linearisation and observation maps."""

    def __init__(self, data: FlightData, predictor: ThorPredictor, command_jacobians: bool = True) -> None:
        self.data = data
        self.pred = predictor
        self.p: VehicleParams = predictor.p
        self.t = data.t
        self.n = data.n
        self.valid = data.valid
        self._fine: tuple[np.ndarray, np.ndarray] | None = None
        # the command is averaged over each mocap interval, not sampled at the grid stamps:
        # the 250 Hz command (gyro noise through the PI gains, the once-per-revolution
        # cyclic) changes within an 8.3 ms interval, the measured motion integrates it, and
        # a point sample aliases the fast part into a spurious residual that a lag or a delay
        # of the command then "explains" (issue 6: motor lag named on a steady hover)
        self.u = self.grid_average(self.fine_command()[1])
        self.x = data.state(predictor.wing_angles(data.t, data.command))
        self.rates = data.rates
        self.rates_dot = data.rates_dot
        self.rot = rotations(data.quaternion)
        self.lin = predictor.linearise(self.x, self.u, command_jacobians=command_jacobians)
        self.k_force, self.k_torque = matched_kernels(data.sg_window, data.dt)

    def fine_command(self) -> tuple[np.ndarray, np.ndarray]:
        """The clamped command, zero-order hold on a 1 ms grid (t, (M, 6))."""
        if self._fine is None:
            d = self.data
            tf = np.arange(min(d.raw_command_t[0], 0.0), d.t[-1] + 1e-3, 1e-3)
            k = np.clip(np.searchsorted(d.raw_command_t, tf, side="right") - 1, 0, d.raw_command_t.size - 1)
            self._fine = (tf, self.pred.clamp_commands(d.raw_command[k]))
        return self._fine

    def grid_average(self, fine: np.ndarray) -> np.ndarray:
        """Mean of a 1 ms-grid signal (M, k) (:meth:`fine_command`'s grid) over each analysis
        interval [t - dt/2, t + dt/2) centred on the samples, (N, k)."""
        tf, _u = self.fine_command()
        cs = np.vstack([np.zeros((1, fine.shape[1])), np.cumsum(fine, axis=0)])
        half = 0.5 * self.data.dt
        lo = np.clip(np.searchsorted(tf, self.t - half - 1e-9), 0, tf.size - 1)
        hi = np.clip(np.searchsorted(tf, self.t + half - 1e-9), 1, tf.size)
        hi = np.maximum(hi, lo + 1)
        return (cs[hi] - cs[lo]) / (hi - lo)[:, None]

    def observe(self, w_body: np.ndarray) -> np.ndarray:
        """Body wrench(es) (N, 6[, k]) -> observation space: world force, body torque, smoothed."""
        flat = w_body if w_body.ndim == 3 else w_body[:, :, None]
        f = np.einsum("nij,njk->nik", self.rot, flat[:, 0:3, :])
        out = np.concatenate([smooth(f, self.k_force), smooth(flat[:, 3:6, :], self.k_torque)], axis=1)
        return out if w_body.ndim == 3 else out[:, :, 0]


@dataclass
class Fit:
    names: list[str]
    values: np.ndarray
    sigma: np.ndarray
    sse_train: float
    sse_test: float
    block_sse: np.ndarray
    n_eff: float
    rho: float
    residual: np.ndarray  # weighted, (N, 6)
    nonlinear: dict = field(default_factory=dict)
    bic: float = 0.0
    chan_test: np.ndarray = field(default_factory=lambda: np.zeros(6))


@dataclass
class Problem:
    """Weighted target and fixed part for one variant."""

    ctx: Context
    free: tuple[str, ...]
    theta0: np.ndarray
    y: np.ndarray
    fixed: np.ndarray
    cols: np.ndarray  # (N, 6, k) recal columns, observation space


class Diagnoser:
    """Runs the diagnosis of one flight against one model.

    Parameters
    ----------
    data : FlightData
    p : VehicleParams
    opts : ModelOptions
        The model under test (e.g. ``BASE_HOVER_OPTIONS``).
    settings : Settings
    library : tuple of Candidate
    """

    def __init__(self, data: FlightData, p: VehicleParams, opts: ModelOptions, settings: Settings = Settings(),
                 library: tuple[Candidate, ...] = LIBRARY) -> None:
        self.p = p
        self.s = settings
        self.data = data
        # the gyro is corrected by its bias against the mocap before anything else: a gyro
        # bias enters the gyroscopic term w x I w as a body-fixed torque (Eq. 3)
        self.imu = self.imu_consistency()
        self.data = dataclasses.replace(data, rates=data.rates - np.array(self.imu["gyro_bias_rad_s"]["estimate"]))
        data = self.data
        self.opts = opts
        self.library = library
        self._ctx: dict[Any, Context] = {}
        self._prob: dict[Any, Problem] = {}
        b = np.floor(data.t / settings.block_s).astype(int)
        self.block = b
        self.train = data.valid & (b % 2 == 0)
        self.test = data.valid & (b % 2 == 1)
        self.notes: list[str] = []
        self.weights: np.ndarray | None = None
        self.tau_int: float | None = None
        self._cols: dict[Any, tuple[np.ndarray | None, np.ndarray]] = {}
        self._sh_cache: dict[int, tuple[Fit, dict]] = {}
        #: The gate's rollouts of each candidate fit, by id (the fit is kept so the id stays its own).
        self._sh_after: dict[int, tuple[Fit, dict]] = {}
        #: Rollout initial attitudes on the grid (:func:`.replay.initial_attitude`), once computed.
        self.rollout_attitude: np.ndarray | None = None
        #: The candidates of the last :meth:`_select` that passed the equation error, not the gate.
        self._gated_out: list[tuple] = []

    # ------------------------------------------------------------------ variants
    def recal_free(self, opts: ModelOptions, ctx: Context | None = None) -> tuple[str, ...]:
        """Existing parameters refitted for a model variant (recalibrate first)."""
        free = ["hover_aero.k_wd", "hover_aero.k_wl"]
        if opts.disc_drag:
            free.append("hover_aero.k_dd")
        if opts.ground_effect == "printed":
            r = self.p.geometry.wing_tip_radius_m
            below = int(np.count_nonzero(self.data.valid & (self.data.position[:, 2] < 0.5 * r)))
            if below >= 50:
                free.append("hover_aero.c_ge")
            else:
                note = (f"c_ge not identifiable: {below} usable samples below z = R/2 = {0.5 * r:.3f} m "
                        f"(Eq. 25 applies c_ge only there); kept at {self.p.hover_aero.c_ge}")
                if note not in self.notes:
                    self.notes.append(note)
        if opts.flaps and float(np.std(self.data.command[self.data.valid, 2:4])) > 0.01:
            free += ["hover_aero.k_fl", "hover_aero.k_fd"]
        return tuple(free)

    def problem(self, opts: ModelOptions) -> Problem:
        key = opts
        if key in self._prob:
            return self._prob[key]
        free = self.recal_free(opts)
        pred = ThorPredictor(self.p, opts, free)
        # the model under test carries the command Jacobians the extra candidates use;
        # its variants (options candidates) need only the parameter Jacobians
        ctx = Context(self.data, pred, command_jacobians=(opts == self.opts))
        self._ctx[key] = ctx
        lin = ctx.lin
        m = self.p.rigid_body.mass_kg
        g = self.p.environment.gravity_m_s2
        inertia = self.p.inertia
        y = np.zeros((ctx.n, 6))
        y[:, 0:3] = m * self.data.acceleration
        y[:, 2] += m * g
        y[:, 3:6] = self.data.rates_dot @ inertia.T
        base = lin.wrench - np.einsum("nik,k->ni", lin.d_theta, pred.theta0)
        gyro = np.zeros((ctx.n, 6))
        gyro[:, 3:6] = -np.cross(ctx.rates, ctx.rates @ inertia.T)
        fixed = ctx.observe(base) + ctx.observe(gyro)
        cols = ctx.observe(lin.d_theta) if len(free) else np.zeros((ctx.n, 6, 0))
        # nuisance: what is left of the gyro bias after the mocap correction, through w x I w
        nuis = np.zeros((ctx.n, 6, 2))
        iw = ctx.rates @ inertia.T
        for j in range(2):
            e = np.zeros(3)
            e[j] = 1.0
            nuis[:, 3:6, j] = np.cross(e, iw) + np.cross(ctx.rates, inertia @ e)
        if self.s.gyro_nuisance:
            cols = np.concatenate([cols, ctx.observe(nuis)], axis=2)
            free = tuple(free) + ("nuisance.gyro_bias_x", "nuisance.gyro_bias_y")
            theta0 = np.concatenate([pred.theta0, [0.0, 0.0]])
        else:
            theta0 = pred.theta0
        pr = Problem(ctx, tuple(free), theta0, y, fixed, cols)
        self._prob[key] = pr
        if self.weights is None:
            self.weights = self._noise_weights(pr)
        return pr

    def _correlation_length(self, res: np.ndarray) -> float:
        """Integrated autocorrelation time (samples) of the noise part of the residual.

        The residual minus its 1 s running mean is the measurement noise as the filters
        shaped it; n_eff = n / tau_int (tau_int = 1 + 2 sum of its autocorrelation up to the
        filter width) then counts the independent samples of autocorrelated residuals.
        """
        k = max(3, int(round(1.0 / self.data.dt)))
        hf = res - smooth(res, np.ones(k) / k)
        m = self.data.valid
        tau = []
        for c in range(hf.shape[1]):
            x = np.where(m, hf[:, c], 0.0)
            den = float(np.sum(x * x))
            if den == 0:
                continue
            acc = 1.0
            for lag in range(1, 2 * self.data.sg_window):
                rho = float(np.sum(x[lag:] * x[:-lag]) / den)
                if rho <= 0:
                    break
                acc += 2 * rho
            tau.append(acc)
        return float(max(np.median(tau), 1.0)) if tau else 1.0

    def _noise_weights(self, pr: Problem) -> np.ndarray:
        """1 / noise level per channel: the robust spread of the residual about its 1 s mean."""
        r = pr.y - pr.fixed - pr.cols @ pr.theta0
        k = max(3, int(round(1.0 / self.data.dt)))
        slow = smooth(r, np.ones(k) / k)
        hf = (r - slow)[self.data.valid]
        sig = 1.4826 * np.median(np.abs(hf - np.median(hf, axis=0)), axis=0)
        floor = np.array([1e-3] * 3 + [1e-5] * 3)
        return 1.0 / np.maximum(sig, floor)

    # ------------------------------------------------------------------ fitting
    def fit(self, opts: ModelOptions, extras: list[tuple[Candidate, float | None]] | tuple = ()) -> Fit:
        """Weighted least squares on the train blocks; scores on the held-out blocks."""
        if self.tau_int is None:
            # the noise correlation length, from a first fit of the model under test, before
            # anything (prior weight, criterion) depends on it
            self.tau_int = 1.0
            self.tau_int = self._correlation_length(self.fit(self.opts).residual)
        pr = self.problem(opts)
        wgt = self.weights
        assert wgt is not None  # set by the first problem()
        target = pr.y - pr.fixed
        cols = [pr.cols]
        names = list(pr.free)
        nonlin: dict[str, float] = {}
        # two or more command transforms (a lag and a delay) act as their composition, not as
        # the sum of their separate first-order changes: for a step command the delay's change
        # is a pulse as long as the delay, which the lag changes by as much again
        act = [(c, nl) for c, nl in extras if c.command_transform is not None and nl is not None]
        if len(act) >= 2:
            target = target - self.composed_offset(act)
        for cand, nl in extras:
            offset, c = self.candidate_columns(cand, nl)
            if offset is not None and not (len(act) >= 2 and (cand, nl) in act):
                target = target - offset
            if c.shape[2]:
                cols.append(c)
                names += [f"{cand.name}.{pn}" for pn in cand.params[: c.shape[2]]]
            if cand.nonlinear is not None and nl is not None:
                nonlin[f"{cand.name}.{cand.nonlinear[0]}"] = float(nl)
        a = np.concatenate(cols, axis=2) * wgt[None, :, None]
        b = target * wgt[None, :]
        tr = self.train
        at = a[tr].reshape(-1, a.shape[2])
        bt = b[tr].reshape(-1)
        # fix parameters that the data do not excite at all (the column is below the noise)
        keep = np.ones(a.shape[2], dtype=bool)
        theta0 = np.concatenate([pr.theta0, np.zeros(a.shape[2] - pr.theta0.size)])
        for j in range(pr.theta0.size):
            if theta0[j] != 0 and np.linalg.norm(at[:, j]) * abs(theta0[j]) < 2.0:
                keep[j] = False
        # prior on the nuisance gyro bias: zero within the standard error of the mocap check
        prior_rows = []
        for j, nm in enumerate(names):
            if nm.startswith("nuisance.gyro_bias_"):
                se = self.imu["gyro_bias_rad_s"]["se"]["xyz".index(nm[-1])]
                row = np.zeros(a.shape[2])
                # sqrt(tau_int): the data rows are autocorrelated, the prior is one fact
                row[j] = math.sqrt(self.tau_int or 1.0) / max(se, 1e-5)
                prior_rows.append(row)
        values = theta0.copy()
        # the nuisance gyro bias is bounded to what the mocap check allows (|b| <= k se): a
        # roll/pitch torque proportional to omega_z (a precession mismatch, a CoM offset at
        # near-constant spin) is otherwise taken by the nuisance, which the prior cannot stop
        # against hundreds of samples, and a candidate for it then improves nothing held out
        bounds = {j: self.s.gyro_nuisance_bound_se * max(self.imu["gyro_bias_rad_s"]["se"]["xyz".index(nm[-1])], 1e-5)
                  for j, nm in enumerate(names) if nm.startswith("nuisance.gyro_bias_")}
        clamped: set[int] = set()
        for _it in range(3):
            use = keep.copy()
            for j in clamped:
                use[j] = False
            bp = bt - at[:, ~use] @ values[~use]
            ap = at[:, use]
            if prior_rows:
                pr_full = np.array(prior_rows)
                ap = np.vstack([ap, pr_full[:, use]])
                bp = np.concatenate([bp, -pr_full[:, ~use] @ values[~use]])
            scale = np.linalg.norm(ap, axis=0)
            scale[scale == 0] = 1.0
            sol, *_ = np.linalg.lstsq(ap / scale, bp, rcond=None)
            values[use] = sol / scale
            over = {j for j, bnd in bounds.items() if use[j] and abs(values[j]) > bnd}
            if not over:
                break
            for j in over:
                values[j] = math.copysign(bounds[j], values[j])
            clamped |= over
        keep = use
        res = (b - a @ values)
        rt = res[tr]
        sse_train = float(np.sum(rt**2))
        if prior_rows:
            sse_train += float(np.sum((np.array(prior_rows) @ values) ** 2))
        n = int(rt.size)
        rho = (self.tau_int - 1.0) / (self.tau_int + 1.0)
        n_eff = max(n / self.tau_int, 10.0)
        # parameter covariance, inflated for the autocorrelation (n / n_eff)
        sigma = np.zeros_like(values)
        try:
            ak = ap / scale
            cov = np.linalg.inv(ak.T @ ak) * (sse_train / max(n - keep.sum(), 1)) * (n / n_eff)
            sigma[keep] = np.sqrt(np.maximum(np.diag(cov), 0.0)) / scale
        except np.linalg.LinAlgError:
            sigma[keep] = np.inf
        sigma[~keep] = np.nan
        te = self.test
        sse_test = float(np.sum(res[te] ** 2))
        chan_test = np.sum(res[te] ** 2, axis=0)
        blocks = np.unique(self.block[te])
        block_sse = np.array([np.sum(res[te & (self.block == k)] ** 2) for k in blocks])
        k_par = int(keep.sum()) + len(clamped) + len(nonlin)
        bic = n_eff * math.log(sse_train / n) + k_par * math.log(n_eff)
        return Fit(names, values, sigma, sse_train, sse_test, block_sse, n_eff, rho, res, nonlin, bic, chan_test)

    def candidate_columns(self, cand: Candidate, nl: float | None) -> tuple[np.ndarray | None, np.ndarray]:
        """A candidate's offset and columns in observation space, on the model under test.

        Computed once per (candidate, nonlinear value) on the model under test: the
        variants differ from it by small terms, and the extra candidates are small terms.
        """
        key = (cand.name, cand.label, None if nl is None else round(float(nl), 9))
        if key not in self._cols:
            ctx = self.problem(self.opts).ctx
            assert cand.columns is not None, f"{cand.name} has no columns"
            offset, c = cand.columns(ctx, nl if nl is not None else 0.0)
            self._cols[key] = (None if offset is None else ctx.observe(offset), ctx.observe(c) if c.shape[2] else c)
        return self._cols[key]

    def composed_offset(self, act: list[tuple[Candidate, float | None]]) -> np.ndarray:
        """Observation-space wrench change of the recorded command put through all the command
        transforms of ``act`` in turn (lag and delay commute), grid-averaged like ``ctx.u``,
        through the command Jacobian of the model under test, (N, 6)."""
        key = ("composed",) + tuple((c.name, round(float(nl or 0.0), 9)) for c, nl in act)
        if key not in self._cols:
            ctx = self.problem(self.opts).ctx
            t_fine, u_fine = ctx.fine_command()
            dt = float(t_fine[1] - t_fine[0])
            for c, nl in act:
                assert c.command_transform is not None
                u_fine = c.command_transform(u_fine, float(nl or 0.0), dt)
            du = ctx.grid_average(u_fine) - ctx.u
            self._cols[key] = (ctx.observe(np.einsum("nij,nj->ni", ctx.lin.d_u, du)), np.zeros((ctx.n, 6, 0)))
        off = self._cols[key][0]
        assert off is not None
        return off

    def fit_candidate(self, opts: ModelOptions, extras: list[tuple[Candidate, float | None]],
                      cand: Candidate | None = None) -> tuple[ModelOptions, list, Fit]:
        """Add ``cand`` (searching its nonlinear parameter) to (opts, extras) and fit."""
        if cand is None:
            return opts, list(extras), self.fit(opts, extras)
        if cand.kind == "options":
            o2 = ModelOptions(**{**opts.__dict__, **cand.options})
            return o2, list(extras), self.fit(o2, extras)
        if cand.nonlinear is None:
            ex = list(extras) + [(cand, None)]
            return opts, ex, self.fit(opts, ex)
        ex = list(extras) + [(cand, 0.0)]
        last = len(ex) - 1
        others = [j for j, (c, _v) in enumerate(ex[:-1]) if c.nonlinear is not None]
        if not others:
            ex[last] = (cand, self._search_nonlinear(opts, ex, last))
            return opts, ex, self.fit(opts, ex)
        # another nonlinear candidate already in (a lag with a delay): its value was found
        # without this one, and the two trade against each other along a ridge (a delay and a
        # lag both shift the response: a delay of -37 ms with a 26 ms lag looks like a delay
        # of -12 ms alone, blind-benchmark seed 11 effect26), where a coordinate search from
        # the first value stalls. Profile: on a grid of this one's values, the others
        # searched again; then one coordinate sweep from the best grid point.
        _, lo, hi = cand.nonlinear
        best: tuple[float, list] | None = None
        for g in np.linspace(lo, hi, 9):
            trial = list(ex)
            trial[last] = (cand, float(g))
            for j in others:
                trial[j] = (trial[j][0], self._search_nonlinear(opts, trial, j))
            sse = self.fit(opts, trial).sse_train
            if best is None or sse < best[0]:
                best = (sse, trial)
        assert best is not None
        ex = best[1]
        for j in [last] + others:
            ex[j] = (ex[j][0], self._search_nonlinear(opts, ex, j))
        return opts, ex, self.fit(opts, ex)

    def _search_nonlinear(self, opts: ModelOptions, extras: list, j: int) -> float:
        """The train-SSE-minimising value of the nonlinear parameter of ``extras[j]`` on its
        interval (grid of 9, then bounded refinement), the other extras held."""
        cand = extras[j][0]
        assert cand.nonlinear is not None
        _, lo, hi = cand.nonlinear

        def sse(v: float) -> float:
            ex = list(extras)
            ex[j] = (cand, float(v))
            return self.fit(opts, ex).sse_train

        grid = np.linspace(lo, hi, 9)
        vals = [sse(g) for g in grid]
        i = int(np.argmin(vals))
        a, b = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
        r = minimize_scalar(sse, bounds=(a, b), method="bounded", options={"xatol": 1e-3 * (hi - lo)})
        return float(r.x)

    # ------------------------------------------------------------------ selection
    def passes(self, before: Fit, after: Fit) -> tuple[bool, dict]:
        d_bic = (before.n_eff * math.log(after.sse_train / before.sse_train)
                 + (len(after.names) + len(after.nonlinear) - len(before.names) - len(before.nonlinear))
                 * math.log(before.n_eff))
        d = before.block_sse - after.block_sse
        t_stat = float(np.mean(d) / (np.std(d, ddof=1) / math.sqrt(d.size) + 1e-300)) if d.size > 2 else 0.0
        gain = 1.0 - after.sse_test / before.sse_test
        # the best channel's held-out gain: an effect on one channel is not diluted by five
        chan_gain = float(np.max(1.0 - after.chan_test / np.maximum(before.chan_test, 1e-300)))
        improved = float(np.mean(d > 0)) if d.size else 0.0
        # consistency: the mean block improvement is positive beyond its spread (t) or most
        # held-out blocks improve (an effect concentrated in a few blocks fails the first)
        # (the share of blocks is judged by its chance level: 3 of 5 better, which the old 60 %
        # rule let through, is what a spurious term gives half the time; 4 of 5 has chance
        # 0.19, near that of t > 1 with 4 blocks' dof, 0.19; 2 of 2, 0.25, still counts)
        n_better = int(np.sum(d > 0))
        consistent = t_stat > self.s.t_min or (d.size > 0 and _chance_at_least(n_better, d.size) <= self.s.blocks_chance)
        ok = d_bic < -self.s.bic_margin and consistent and chan_gain > self.s.min_gain and gain > 0.0
        return ok, {"delta_bic_eff": d_bic, "heldout_t": t_stat, "heldout_gain": gain, "heldout_channel_gain": chan_gain,
                    "heldout_blocks_improved": improved}

    def output_error_check(self, before: tuple, after: tuple) -> dict:
        """Output error on the held-out blocks: does the candidate improve the rollouts?

        ``before`` and ``after`` are (opts, extras, fit). The candidate's own channels are
        the flight channels (:data:`FLIGHT_CHANNELS`) of the wrench channels whose held-out
        equation error it lowers the most (by more than ``min_gain`` and at least
        ``own_channel_share`` of its best channel's gain); its side channels those of the
        other wrench channels it lowers by more than ``min_gain``. It passes when the RMSE
        of 1 s predictions from measured states (:func:`.replay.short_horizon`, the
        compiled model with the fitted values, the recorded command through the
        candidate's actuator transform) is lower in every own channel and not more than
        ``side_channel_tolerance`` higher in a side channel (a small force seen in the
        equation error hides in the 1 s rollouts behind the initial-state noise: a 17 %
        F_z equation-error gain of a true 30 ms delay came with a 3 % worse vel_z). The equation error can be fooled where
        the output error is not: a command-derived regressor correlates with the
        measurement noise that the closed loop feeds into the command (gyro noise through
        the rate gains into the throttle), so a lag of the command "explains" that noise
        consistently on every held-out block while it predicts the motion worse.
        """
        from .replay import extra_body_wrench, short_horizon  # replay builds on this module

        f0, f1 = before[2], after[2]
        gain = 1.0 - f1.chan_test / np.maximum(f0.chan_test, 1e-300)
        top = float(np.max(gain))
        chans = [c for c, g in zip(CHANNELS, gain) if g > self.s.min_gain and g >= self.s.own_channel_share * top] or [
            CHANNELS[int(np.argmax(gain))]]
        own = sorted({fc for c in chans for fc in FLIGHT_CHANNELS[c]})
        side = sorted({fc for c, g in zip(CHANNELS, gain) if g > self.s.min_gain for fc in FLIGHT_CHANNELS[c]} - set(own))
        key = id(f0)
        if key not in self._sh_cache:
            ex0 = extra_body_wrench(self, before[0], before[1], f0) if before[1] else None
            self._sh_cache[key] = (f0, short_horizon(self, before[0], f0, ex0, extras=before[1]))
        sh0 = self._sh_cache[key][1]
        ex1 = extra_body_wrench(self, after[0], after[1], f1) if after[1] else None
        sh1 = short_horizon(self, after[0], f1, ex1, extras=after[1])
        self._sh_after[id(f1)] = (f1, sh1)
        if not sh0.get("segments"):
            return {"own_channels": own, "ok": False, "why": "no held-out segment for the rollouts"}
        b = {c: float(sh0[c]) for c in own + side}
        a = {c: float(sh1[c]) for c in own + side}
        worse_own = [c for c in own if a[c] >= b[c]]
        worse_side = [c for c in side if a[c] > (1.0 + self.s.side_channel_tolerance) * b[c]
                      and self._segments_worse(sh0, sh1, c)]
        ok = not worse_own and not worse_side
        why = []
        if worse_own:
            why.append("held-out rollout RMSE does not improve in " + ", ".join(worse_own))
        if worse_side:
            why.append(f"held-out rollout RMSE worse by more than {100 * self.s.side_channel_tolerance:.0f} % in "
                       + ", ".join(worse_side))
        return {"own_channels": own, "side_channels": side,
                "wrench_gain": {c: round(float(g), 4) for c, g in zip(CHANNELS, gain)},
                "heldout_rmse_before": b, "heldout_rmse_after": a, "ok": ok, **({"why": "; ".join(why)} if why else {})}

    def _segments_worse(self, sh0: dict, sh1: dict, channel: str) -> bool:
        """Whether the rollouts of ``channel`` are worse after than before beyond the noise of
        the segments: the mean of the paired per-segment RMSE differences exceeds
        ``side_channel_se`` standard errors. With fewer than 3 segments there is no spread to
        judge by: worse (the plain relative rule stands alone)."""
        a, b = sh1.get("per_segment", {}).get(channel), sh0.get("per_segment", {}).get(channel)
        if a is None or b is None or len(a) != len(b) or len(a) < 3:
            return True
        diff = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
        se = float(np.std(diff, ddof=1)) / math.sqrt(diff.size)
        return float(np.mean(diff)) > self.s.side_channel_se * se

    def _gate(self, before: tuple, after: tuple) -> dict:
        if not self.s.output_error_gate:
            return {"ok": True, "own_channels": [], "why": "gate off"}
        return self.output_error_check(before, after)

    def _select(self, opts: ModelOptions, extras: list, cur: Fit, used_families: set[str],
                tested: list[dict] | None, pool: tuple[Candidate, ...] | None = None
                ) -> tuple[tuple, dict, list[str]] | None:
        """One round of the forward selection on top of (opts, extras, cur): the best candidate
        of ``pool`` (default: the library), of a family not in ``used_families``, that passes
        the equation-error tests and the gate, its findings entry and its ambiguous rivals;
        None when nothing passes. ``tested`` (the first round only) collects every
        candidate's scores."""
        results = []
        for cand in (self.library if pool is None else pool):
            if cand.family in used_families:
                continue
            why = cand.reason_not_applicable(opts, self._ctx_for(opts))
            if why is not None:
                if tested is not None:
                    tested.append({"candidate": cand.name, "status": "not tested", "why": why})
                continue
            o2, ex2, f2 = self.fit_candidate(opts, extras, cand)
            ok, score = self.passes(cur, f2)
            if cand.nonlinear is not None and abs(ex2[-1][1]) < self.data.dt:
                ok = False  # below the time resolution of the mocap grid: not distinguishable
            results.append((cand, o2, ex2, f2, ok, score))
            if tested is not None:
                tested.append({"candidate": cand.name, "status": "passes" if ok else "rejected",
                               **{k: round(v, 4) for k, v in score.items()}})
        passing = [r for r in results if r[4]]
        passing.sort(key=lambda r: -r[5]["heldout_gain"])
        # the output-error gate: equation error proposes, the held-out rollouts confirm
        gated = []
        for r in passing:
            chk = self._gate((opts, extras, cur), (r[1], r[2], r[3]))
            r[5]["output_error"] = chk
            if chk["ok"]:
                gated.append(r)
            else:
                self._note_gated(r[0].name, chk)
            if tested is not None:
                for t in tested:
                    if t["candidate"] == r[0].name:
                        t["status"] = "passes" if chk["ok"] else "rejected by output error"
                        t["output_error"] = chk
        eq_passing = passing
        passing = gated
        # what passed the equation error but not the gate, for a joint step (_select_pair)
        self._gated_out = [r for r in eq_passing if not any(r is g for g in gated)]
        if not passing:
            return None
        best = passing[0]
        entry = {"candidate": best[0].name, "family": best[0].family, "label": best[0].label,
                 "formula": best[0].formula, "signature": best[0].signature,
                 **{k: (round(v, 4) if isinstance(v, float) else v) for k, v in best[5].items()}}
        rivals = [r for r in eq_passing if r is not best and r[5]["heldout_gain"] >= self.s.ambiguity_ratio
                  * best[5]["heldout_gain"] and (r[5]["output_error"]["ok"] or self._rollouts_alike(best[3], r[3],
                                                                                                best[5]["output_error"]))]
        # told apart: a rival whose own fit the data reject against the winner's as firmly as any
        # candidate must beat the model without it (BIC_eff worse by more than bic_margin)
        apart = {r[0].name: round(r[5]["delta_bic_eff"] - best[5]["delta_bic_eff"], 1) for r in rivals
                 if self._told_apart(best[5], r[5], len(best[0].params), len(r[0].params))}
        if apart:
            entry["told_apart_delta_bic_eff"] = apart
        rivals = [r for r in rivals if r[0].name not in apart]
        ambiguous = []
        for r in rivals:
            _o3, _e3, f3 = self.fit_candidate(best[1], best[2], r[0]) if r[0].family != best[0].family else (
                None, None, None)
            if f3 is None or not self.passes(best[3], f3)[0]:
                ambiguous.append(r[0].name)
        if ambiguous:
            same = all(self._family(a) == best[0].family for a in ambiguous)
            entry["ambiguous_with"] = ambiguous
            entry["ambiguity"] = ("form ambiguous between " if same else "ambiguous between ") + ", ".join(
                [best[0].name] + ambiguous)
        return best, entry, ambiguous

    def _select_pair(self, opts: ModelOptions, extras: list, cur: Fit,
                     used_families: set[str]) -> tuple[ModelOptions, Fit, list[dict]] | None:
        """A joint step of two model switches, after a round in which nothing passed.

        Forward selection needs each term to improve the rollouts on its own; two effects of
        the model (switches: ground effect, climb inflow, disc drag) can need each other for
        that. On a lift test from the ground (``ground_lift_test``, truth: Eq. 25 as printed,
        disc drag, climb inflow) climb inflow lowers the held-out equation error by half but
        its rollouts predict omega_z worse (without the ground effect the lift is wrong, the
        rollout climbs wrongly and through the inflow the wrong v_z spins the wings wrongly),
        while the printed ground effect alone does not pass the equation error (the climb
        inflow's residual in the lift-offs dominates it): docs/diagnosis.md. So: each switch
        candidate that passed the equation error but missed the gate (``self._gated_out`` of
        the last :meth:`_select`) is fitted together with each other switch candidate of an
        unused family. A pair is named when it passes the equation-error tests and the gate
        against ``cur`` and each of the two passes the equation-error tests on top of the
        other (neither rides on its partner). The pair with the larger held-out gain wins.
        Returns (options, fit, two findings entries) or None.
        """
        gated_out = [r for r in self._gated_out if r[0].kind == "options"]
        best: tuple | None = None
        alone: dict[str, tuple[ModelOptions, Fit]] = {}  # each partner fitted once, not once per a
        for ra in gated_out:
            a = ra[0]
            for b in self.library:
                if b.kind != "options" or b.family in used_families or b.family == a.family:
                    continue
                if b.reason_not_applicable(opts, self._ctx_for(opts)) is not None:
                    continue
                if b.name not in alone:
                    o_b, _e, f_b = self.fit_candidate(opts, extras, b)
                    alone[b.name] = (o_b, f_b)
                o_b, f_b = alone[b.name]
                o_ab = ModelOptions(**{**o_b.__dict__, **a.options})
                f_ab = self.fit(o_ab, extras)
                ok, score = self.passes(cur, f_ab)
                if not (ok and self.passes(ra[3], f_ab)[0] and self.passes(f_b, f_ab)[0]):
                    continue
                if best is not None and score["heldout_gain"] <= best[4]["heldout_gain"]:
                    continue
                chk = self._gate((opts, extras, cur), (o_ab, extras, f_ab))
                if not chk["ok"]:
                    self._note_gated(f"{a.name} with {b.name}", chk)
                    continue
                score["output_error"] = chk
                best = (a, b, o_ab, f_ab, score)
        if best is None:
            return None
        a, b, o_ab, f_ab, score = best
        entries = []
        for c, partner in ((b, a), (a, b)):
            entries.append({"candidate": c.name, "family": c.family, "label": c.label, "formula": c.formula,
                            "signature": c.signature, "joint_with": partner.name,
                            **{k: (round(v, 4) if isinstance(v, float) else v) for k, v in score.items()}})
        self.notes.append(f"{b.name} and {a.name} named together: each passes the equation-error tests on top of "
                          f"the other, and {a.name} alone improved the equation error but not the rollouts")
        return o_ab, f_ab, entries

    def _exchange(self, named: list[dict], opts: ModelOptions, extras: list,
                  cur: Fit) -> tuple[list[dict], list, Fit, set[str]]:
        """After the forward selection: each named extra candidate is taken out and its place
        searched again with the later ones in (one round of :meth:`_select`); a different
        winner replaces it when the whole fit's BIC_eff is lower by more than ``bic_margin``.

        Forward selection is greedy: a two-parameter body-fixed torque (products of inertia)
        takes a precession mismatch's roll torque *and* part of a thrust asymmetry's pitch
        torque first; once the asymmetry is in, the precession mismatch fits the roll torque
        better (blind-benchmark seed 11 effect37), which only a second look at the first slot
        can see."""
        def families(entries: list[dict]) -> set[str]:
            return {self._family(n) for e in entries for n in [e["candidate"], *e.get("ambiguous_with", [])]}

        # the exchange is among the wrench terms linear in their parameters (the body-fixed
        # torques, the asymmetry, the wind): an actuator candidate's rivals are its own
        # alternatives, already weighed by the ambiguity rule, and its nonlinear search is
        # what would make a second pass costly
        pool = tuple(c for c in self.library if c.kind == "extra" and c.nonlinear is None)
        for i in range(len(named)):
            e = named[i]
            if "window_s" in e:
                continue
            j = next((k for k, (c, _v) in enumerate(extras) if c.name == e["candidate"]), None)
            if j is None or extras[j][0].nonlinear is not None:
                continue  # an options candidate (its switch changed the model) or an actuator one
            others = extras[:j] + extras[j + 1:]
            f_wo = self.fit(opts, others)
            sel = self._select(opts, others, f_wo, families(named[:i] + named[i + 1:]), None, pool)
            if sel is None or sel[0][0].name == e["candidate"]:
                continue
            best = sel[0]
            d_bic = (cur.n_eff * math.log(best[3].sse_train / cur.sse_train)
                     + (len(best[3].names) + len(best[3].nonlinear) - len(cur.names) - len(cur.nonlinear))
                     * math.log(cur.n_eff))
            if d_bic < -self.s.bic_margin:
                entry = dict(sel[1])
                entry["replaces"] = e["candidate"]
                entry["exchange_delta_bic_eff"] = round(d_bic, 4)
                note = (f"{best[0].name} replaces {e['candidate']} once the later terms are in "
                        f"(delta BIC_eff {d_bic:.1f})")
                self.notes.append(note)
                named = named[:i] + [entry] + named[i + 1:]
                extras, cur = best[2], best[3]
        return named, extras, cur, families(named)

    def run(self) -> dict:
        """The whole diagnosis; returns the findings (JSON-ready)."""
        out: dict[str, Any] = {"model": _opts_str(self.opts)}
        out["imu"] = self.imu
        recal = self.fit(self.opts)
        out["recalibration"] = self._params_report(recal, self.opts)
        out["plausibility"] = self._plausibility(recal)
        opts, cur = self.opts, recal
        extras: list = []
        named: list[dict] = []
        tested: list[dict] = []
        used_families: set[str] = set()
        while len(named) < self.s.max_terms:
            sel = self._select(opts, extras, cur, used_families, tested if not named else None)
            if sel is None:
                pair = self._select_pair(opts, extras, cur, used_families) if len(named) + 2 <= self.s.max_terms else None
                if pair is None:
                    break
                opts, cur, entries = pair
                named += entries
                used_families |= {e["family"] for e in entries}
                continue
            best, entry, ambiguous = sel
            named.append(entry)
            used_families.add(best[0].family)
            for a in ambiguous:
                used_families.add(self._family(a))
            opts, extras, cur = best[1], best[2], best[3]
        named, extras, cur, used_families = self._exchange(named, opts, extras, cur)
        out["tested"] = tested
        out["named"] = named
        # an effect active only for a while: where the fallback finds a structured residual,
        # try the extra candidates restricted to the time span where it lives
        unexplained = self.fallback(cur)
        if unexplained and len(named) < self.s.max_terms:
            found = self._windowed(opts, extras, cur, unexplained, used_families)
            if found is not None:
                entry, extras, cur = found
                named.append(entry)
                unexplained = self.fallback(cur)
        out["final_model"] = _opts_str(opts)
        out["final_parameters"] = self._params_report(cur, opts)
        out["eqn_error_gain_heldout"] = 1.0 - cur.sse_test / recal.sse_test
        out["unexplained"] = unexplained
        out["location"] = self.locate(recal)
        self.final = (opts, extras, cur)
        self.recal_fit = recal
        if not named and not out["unexplained"] and not out["imu"]["named"]:
            out["verdict"] = "nothing missing: no candidate improves the held-out fit beyond the noise"
        else:
            parts = []
            for e in named:
                parts.append(e.get("ambiguity", e["label"]))
            if out["imu"]["named"]:
                parts.append("IMU bias")
            for u in out["unexplained"]:
                parts.append(f"unexplained {u['channel']} residual correlated with {u['variable']}")
            out["verdict"] = "missing: " + "; ".join(parts)
        if any(e["family"] == "ground_effect" for e in named):
            radius = self.p.geometry.wing_tip_radius_m
            below = int(np.count_nonzero(self.data.valid & (self.data.position[:, 2] < 0.5 * radius)))
            self.notes.append(
                f"c_ge (Eq. 25) acts only below z = R/2 = {0.5 * radius:.3f} m: {below} usable samples there; "
                + ("it does not enter the Cheeseman-Bennett form named here" if any(
                    e["candidate"] == "ground_effect_cheeseman_bennett" for e in named) else
                   "fitted with the printed form" if below >= 50 else "kept at its table value"))
        note = self._ground_effect_excitation(named, recal)
        out["not_identifiable"] = []
        if note:
            self.notes.append(note)
            out["not_identifiable"].append("ground effect (constant height: absorbed into k_wl)")
            out["verdict"] += "; not identifiable from this flight: " + ", ".join(out["not_identifiable"])
        out["notes"] = list(self.notes)
        return out

    def _ground_effect_excitation(self, named: list[dict], recal: Fit) -> str | None:
        """Why a ground effect left out of the model cannot be named from a flight at one height.

        At near-constant height the ground-effect ratio (Eq. 25 / Cheeseman-Bennett) is a
        constant factor on the lift, the same column as k_wl: recalibration absorbs it
        (k_wl comes out high by that factor) and no residual is left to name. Said when the
        model under test has no ground effect, none was named, the craft flew where the
        effect is not negligible (ratio > 1.02 at the median height) and the ratio varied by
        less than 5 % over the flight (5-95 % of the heights).
        """
        if self.opts.ground_effect != "off" or any(e["family"] == "ground_effect" for e in named):
            return None
        z = self.data.position[self.data.valid, 2]
        if z.size == 0:
            return None
        z5, z50, z95 = (float(v) for v in np.quantile(z, [0.05, 0.5, 0.95]))
        ratio = [float(ground_effect_ratio(v, self.p, "cheeseman_bennett")) for v in (z5, z50, z95)]
        if ratio[1] < 1.02 or ratio[0] / ratio[2] - 1.0 > 0.05:
            return None
        kwl = {n: v for n, v in zip(recal.names, recal.values)}.get("hover_aero.k_wl")
        absorbed = (f"; the recalibrated k_wl is {kwl / self.p.hover_aero.k_wl:.3f}x the vehicle's"
                    if kwl is not None and self.p.hover_aero.k_wl else "")
        return (f"ground effect not identifiable from this flight: the height stayed within {z5:.3f}-{z95:.3f} m, "
                f"where the Cheeseman-Bennett lift ratio is {ratio[1]:.3f} (Eq. 25 variant) and varies by "
                f"{100 * (ratio[0] / ratio[2] - 1):.1f} %{absorbed}: a constant factor on the lift is the k_wl column, "
                "so the two cannot be separated; climbs and descents near the ground (lift_test) would separate them")

    def _windowed(self, opts: ModelOptions, extras: list, cur: Fit, unexplained: list[dict],
                  used: set[str]) -> tuple[dict, list, Fit] | None:
        """The best extra candidate active only over the span of an unexplained residual."""
        results: list = []
        k = max(3, int(round(1.0 / self.data.dt)))
        ok = self.data.valid
        for u in unexplained:
            c = CHANNELS.index(u["channel"])
            for t0, t1 in self.hot_spans(smooth(np.where(ok, cur.residual[:, c], 0.0)[:, None], np.ones(k) / k)[:, 0]):
                self._windowed_span(opts, extras, cur, used, t0, t1, results)
        results.sort(key=lambda r: -r[3]["heldout_gain"])
        eq_results = list(results)
        gated = []
        for r in results:
            chk = self._gate((opts, extras, cur), (opts, r[1], r[2]))
            r[3]["output_error"] = chk
            if chk["ok"]:
                gated.append(r)
            else:
                self._note_gated(r[0].name + " (windowed)", chk)
        results = gated
        if not results:
            return None
        wc, ex2, f2, score, (t0, t1) = results[0]
        entry = {"candidate": wc.name, "family": wc.family, "label": wc.label, "formula": wc.formula,
                 "signature": wc.signature, "window_s": [round(t0, 2), round(t1, 2)],
                 **{k: (round(v, 4) if isinstance(v, float) else v) for k, v in score.items()}}
        rivals = [r[0].name for r in eq_results if r[0].family != wc.family and r[0].name != wc.name
                  and r[3]["heldout_gain"] >= self.s.ambiguity_ratio * score["heldout_gain"]
                  and (r[3]["output_error"]["ok"] or self._rollouts_alike(f2, r[2], score["output_error"]))
                  and not self._told_apart(score, r[3], len(wc.params), len(r[0].params))]
        rivals = list(dict.fromkeys(rivals))  # one name per rival (two spans may give it twice)
        if rivals:
            entry["ambiguous_with"] = rivals
            entry["ambiguity"] = "ambiguous between " + ", ".join([wc.name] + rivals) + f" (active {t0:.1f}-{t1:.1f} s)"
        return entry, ex2, f2

    def _windowed_span(self, opts: ModelOptions, extras: list, cur: Fit, used: set[str], t0: float, t1: float,
                       results: list) -> None:
        """Each extra candidate (no nonlinear parameter) active only from t0 to t1 (s): the forms
        that pass the equation-error tests are appended to ``results``."""
        mask = ((self.data.t >= t0) & (self.data.t <= t1)).astype(float)
        for cand in self.library:
            if cand.kind != "extra" or cand.family in used or cand.nonlinear is not None:
                continue
            if cand.reason_not_applicable(opts, self._ctx_for(opts)) is not None:
                continue
            # with its leading terms only and, where that is fewer, with all of them (a
            # brief wind that has blown the craft to m/s needs its drag terms)
            forms = [window_candidate(cand, mask, t0, t1)]
            if cand.window_params is not None and cand.window_params < len(cand.params):
                forms.append(window_candidate(dataclasses.replace(cand, window_params=None), mask, t0, t1))
            for wc in forms:
                _o, ex2, f2 = self.fit_candidate(opts, extras, wc)
                passed, score = self.passes(cur, f2)
                if passed:
                    results.append((wc, ex2, f2, score, (t0, t1)))

    def _told_apart(self, best_score: dict, rival_score: dict, k_best: int, k_rival: int) -> bool:
        """Whether the data prefer the named candidate to a rival, both fitted on the same
        model: the rival's BIC_eff exceeds the winner's by more than ``bic_margin`` (the two
        ``delta_bic_eff`` are against the same fit), and the winner has no more parameters
        (``k_best`` <= ``k_rival``). A winner with more parameters can hold the rival in its
        span together with another effect: products of inertia (two body-fixed torques) beat a
        precession mismatch (one) by far on seed 11 effect05, whose truth is a precession
        mismatch *with* a CoM offset; the precession mismatch is then still a possible part of
        it, not told apart. Measured on seed 11 single effects
        (round 1, BIC_eff of the rival minus that of the truth): a 44 ms motor lag against the
        time offset +113, a 36 ms time offset against the motor lag +85, a thrust asymmetry
        against the CoM offset +40 and products of inertia +50, a precession mismatch against
        products of inertia +15 and the CoM offset +22: not one signature, though each rival
        explains 92-95 % of what the truth explains."""
        worse = float(rival_score["delta_bic_eff"]) - float(best_score["delta_bic_eff"])
        return k_best <= k_rival and worse > self.s.bic_margin

    def _rollouts_alike(self, best: Fit, rival: Fit, best_check: dict) -> bool:
        """Whether the held-out rollouts cannot tell a rival that failed the gate from the named
        candidate: in each of the named candidate's own channels, the rival's per-segment RMSE
        is not worse than the named one's by more than twice the standard error of the paired
        segment differences (a rival that misses the gate by less than the rollout noise is as
        well supported as the winner that passes it by as little)."""
        ea, eb = self._sh_after.get(id(best)), self._sh_after.get(id(rival))
        if ea is None or eb is None or ea[0] is not best or eb[0] is not rival:
            return False
        a, b = ea[1], eb[1]
        own = best_check.get("own_channels") or []
        if not own or a.get("segments", 0) < 3 or a.get("segments") != b.get("segments"):
            return False
        for c in own:
            diff = np.array(b["per_segment"][c]) - np.array(a["per_segment"][c])
            se = float(np.std(diff, ddof=1)) / math.sqrt(diff.size)
            if float(np.mean(diff)) > 2.0 * se:
                return False
        return True

    def _note_gated(self, name: str, chk: dict) -> None:
        note = (f"{name} passes the equation-error tests but is not named: {chk.get('why', '')}"
                + (" (" + ", ".join(f"{c} {chk['heldout_rmse_before'][c]:.3g} -> {chk['heldout_rmse_after'][c]:.3g}"
                                    for c in chk["own_channels"]) + ")" if "heldout_rmse_before" in chk else ""))
        if note not in self.notes:
            self.notes.append(note)

    def _ctx_for(self, opts: ModelOptions) -> Context:
        return self.problem(opts).ctx

    def _family(self, name: str) -> str:
        for c in self.library:
            if c.name == name:
                return c.family
        return name

    def _params_report(self, f: Fit, opts: ModelOptions) -> list[dict]:
        out = []
        pr = self.problem(opts)
        for i, nm in enumerate(f.names):
            nominal = float(pr.theta0[i]) if i < pr.theta0.size else None
            out.append({"name": nm, "value": float(f.values[i]),
                        "sigma": None if not np.isfinite(f.sigma[i]) else float(f.sigma[i]),
                        "nominal": nominal, "fitted": bool(np.isfinite(f.sigma[i]))})
        for k, v in f.nonlinear.items():
            out.append({"name": k, "value": v, "sigma": None, "nominal": None, "fitted": True})
        return out

    def _plausibility(self, f: Fit) -> dict:
        bad = []
        pr = self.problem(self.opts)
        for i, nm in enumerate(f.names[: pr.theta0.size]):
            if not np.isfinite(f.sigma[i]) or pr.theta0[i] == 0:
                continue
            ratio = f.values[i] / pr.theta0[i]
            if not (1 / self.s.implausible_ratio <= ratio <= self.s.implausible_ratio):
                bad.append(f"{nm} = {f.values[i]:.4g} is {ratio:.2f}x the vehicle's {pr.theta0[i]:.4g}")
        rel = [f.sigma[i] / abs(f.values[i]) for i in range(pr.theta0.size)
               if np.isfinite(f.sigma[i]) and f.values[i] != 0]
        unident = [f.names[i] for i in range(pr.theta0.size) if np.isfinite(f.sigma[i]) and f.values[i] != 0
                   and f.sigma[i] / abs(f.values[i]) > 0.5]
        return {"implausible": bad, "not_identifiable": unident, "max_relative_sigma": float(max(rel)) if rel else None,
                "message": ("fit implausible for this vehicle (" + "; ".join(bad) + "): the recording may be of "
                            "another vehicle than the one given") if bad else ""}

    # ------------------------------------------------------------------ IMU against mocap
    def imu_consistency(self) -> dict:
        """Gyro and accelerometer biases against the mocap (measurement candidate)."""
        d = self.data
        # one mocap interval: longer baselines suffer the coning (commutation) error of the
        # nutating spin; the noise of consecutive differences telescopes in the mean
        lag = 1
        dq = quat_mul(quat_conj(d.quaternion[:-lag]), d.quaternion[lag:])
        w_mocap = rotation_vector(dq) / (lag * d.dt)
        # gyro averaged over the same interval
        cs = np.cumsum(np.vstack([np.zeros(3), 0.5 * (d.rates[1:] + d.rates[:-1])]), axis=0)
        w_gyro = (cs[lag:] - cs[:-lag]) / lag
        ok = d.valid[:-lag] & d.valid[lag:]
        db_g = (w_gyro - w_mocap)[ok]
        # accelerometer against the mocap, in the world frame: a body-frame bias b shows as
        # R(t) b, which the spin turns at omega_z; a short filter keeps that rotation
        rot = rotations(d.quaternion)
        g = self.p.environment.gravity_m_s2
        w_short = 9
        acc = np.column_stack([np.convolve(d.position[:, j], _sg(w_short, 2, 2, d.dt), mode="same") for j in range(3)])
        k_short, _ = matched_kernels(w_short, d.dt)
        sf_i = np.column_stack([np.interp(d.t, d.imu_t, d.imu_sf[:, j]) for j in range(3)])
        f_world = smooth(np.einsum("nij,nj->ni", rot, sf_i), k_short)
        diff = f_world - acc - np.array([0.0, 0.0, g])
        cols = smooth(rot, k_short)  # (N, 3 world, 3 body): d diff / d b
        ok_a = d.valid
        a_mat = cols[ok_a].reshape(-1, 3)
        est_a = np.linalg.lstsq(a_mat, diff[ok_a].reshape(-1), rcond=None)[0]
        idx = np.flatnonzero(ok_a)
        blocks_a = []
        for part in np.array_split(idx, 10):
            blocks_a.append(np.linalg.lstsq(cols[part].reshape(-1, 3), diff[part].reshape(-1), rcond=None)[0])
        se_a = np.std(blocks_a, axis=0, ddof=1) / math.sqrt(10.0)
        res: dict[str, Any] = {}
        named = []
        sens = self.p.sensors
        est_g = np.mean(db_g, axis=0)
        # standard error from the spread of 10 block means (the samples are correlated)
        se_g = np.std([np.mean(c, axis=0) for c in np.array_split(db_g, 10)], axis=0, ddof=1) / math.sqrt(10.0)
        # x and y pooled: the spin turns the body x/y axes through the mocap noise alike (the
        # error of each interval's rate is the attitude noise times the turn per interval), so
        # the two are one noise level; each alone is a 9-dof estimate that can come out half
        # of it (blind-benchmark seed 11 null08: 0.67 and 1.19 mrad/s), and the nuisance bound
        # and the bias test built on it then bite on the bias error itself
        se_g[0:2] = math.sqrt(0.5 * float(se_g[0] ** 2 + se_g[1] ** 2))
        for key, est, se, spec in (("gyro_bias_rad_s", est_g, se_g, sens.gyro_bias_sigma_rad_s),
                                   ("accel_bias_m_s2", est_a, se_a, sens.accel_bias_sigma_m_s2)):
            flag = (np.abs(est) > self.s.imu_bias_sigmas * spec) & (np.abs(est) > 4 * se)
            res[key] = {"estimate": est.tolist(), "se": se.tolist(), "spec_sigma": spec, "axes_named": flag.tolist()}
            if np.any(flag):
                named.append(key)
        res["named"] = named
        return res

    # ------------------------------------------------------------------ locate and fallback
    def variables(self) -> dict[str, np.ndarray]:
        d = self.data
        return {"altitude": d.position[:, 2], "vel_z": d.velocity[:, 2], "omega_z": d.rates[:, 2],
                "throttle": d.command[:, 0:2].mean(axis=1), "flap_collective": d.command[:, 2:4].mean(axis=1),
                "tilt_rate": np.linalg.norm(d.rates[:, 0:2], axis=1),
                "horizontal_speed": np.linalg.norm(d.velocity[:, 0:2], axis=1), "time": d.t}

    def locate(self, f: Fit) -> dict:
        """Where the residual of each channel lives, in time and in state space."""
        out = {}
        v = self.variables()
        ok = self.data.valid
        k = max(3, int(round(1.0 / self.data.dt)))
        for c, name in enumerate(CHANNELS):
            r = f.residual[:, c]
            slow = np.convolve(np.where(ok, r, 0.0), np.ones(k), mode="same") / np.maximum(
                np.convolve(ok.astype(float), np.ones(k), mode="same"), 1)
            rms = float(np.sqrt(np.mean(r[ok] ** 2)))
            # time: 1 s windows whose slow residual exceeds 3x its median level
            level = np.abs(slow)
            thr = 3.0 * float(np.median(level[ok])) + 1.0
            spans = []
            hot = ok & (level > thr)
            i = 0
            while i < hot.size:
                if hot[i]:
                    j = i
                    while j + 1 < hot.size and hot[j + 1]:
                        j += 1
                    if self.data.t[j] - self.data.t[i] >= 0.3:
                        spans.append([round(float(self.data.t[i]), 2), round(float(self.data.t[j]), 2)])
                    i = j + 1
                else:
                    i += 1
            assoc = sorted(((eta2(v[nm][ok], slow[ok]), nm) for nm in v), reverse=True)
            out[name] = {"affects": CHANNEL_EFFECT[name], "rms_weighted": rms, "slow_rms_weighted": float(
                np.sqrt(np.mean(slow[ok] ** 2))), "time_spans_s": spans[:8],
                "correlates_with": [{"variable": nm, "eta2": round(float(e), 3)} for e, nm in assoc[:3]]}
        return out

    def fallback(self, f: Fit) -> list[dict]:
        """Structured residual that no candidate explains, and what it correlates with.

        A channel whose slow residual is explained by no measured variable but lives in one
        stretch of time (an effect active only for a while: it correlates with time, which a
        binned fit on alternating blocks cannot hold out) is reported with ``variable`` =
        ``time`` and its span, when its slow residual is above ``Settings.brief_slow_rms``.
        """
        out = []
        v = self.variables()
        k = max(3, int(round(1.0 / self.data.dt)))
        ok = self.data.valid
        for c, name in enumerate(CHANNELS):
            r = f.residual[:, c]
            slow = smooth(np.where(ok, r, 0.0)[:, None], np.ones(k) / k)[:, 0]
            slow_rms = float(np.sqrt(np.mean(slow[ok] ** 2)))
            # a slow residual above the noise level (weighted units: noise ~ 1 per sample)
            tr, te = self.train, self.test
            best = None
            for nm, val in v.items():
                if nm == "time":
                    continue
                e_tr = eta2(val[tr], slow[tr])
                if best is None or e_tr > best[0]:
                    best = (e_tr, nm)
            if best is not None and best[0] >= 0.3:
                nm = best[1]
                gain = _binned_gain(v[nm], r, tr, te)
                if gain > 0.05 and slow_rms > 0.5:
                    out.append({"channel": name, "affects": CHANNEL_EFFECT[name], "variable": nm,
                                "eta2": round(float(best[0]), 3), "heldout_gain_of_binned_fit": round(gain, 3),
                                "slow_rms_weighted": round(slow_rms, 3)})
                    continue
            if slow_rms > self.s.brief_slow_rms:
                spans = self.hot_spans(slow)
                if spans:
                    out.append({"channel": name, "affects": CHANNEL_EFFECT[name], "variable": "time",
                                "eta2": round(eta2(v["time"][ok], slow[ok]), 3), "time_spans_s": [
                                    [round(a, 2), round(b, 2)] for a, b in spans], "slow_rms_weighted": round(slow_rms, 3)})
        return out

    def hot_spans(self, slow: np.ndarray) -> list[tuple[float, float]]:
        """Where a brief effect may live: of the runs where ``abs(slow)`` (a 1 s residual, (N,))
        exceeds half its peak, the longest and the one holding the peak (one span if they are
        the same), and the run holding the peak above ``Settings.window_low_fraction`` of it, each widened by ``Settings.window_pad_s`` (t0, t1, s); spans longer than 60 % of the flight are left out
        (not brief: the whole-flight candidates were the test).

        Both, because a whole-flight term fitted with the brief effect (the nuisance gyro bias,
        a body-fixed torque proportional to omega_z) takes its mean: the residual is then the
        effect minus its mean inside the window and minus its mean outside, and the longest
        run can be the outside one (blind-benchmark seed 11 effect16, a thrust asymmetry at
        8.2-14.2 s: the 1 s torque_y residual -8.5 inside, +5.4 outside, longest run 0-8 s).
        """
        ok = self.data.valid
        a = np.abs(slow)
        if not np.any(ok):
            return []
        peak = int(np.argmax(np.where(ok, a, -np.inf)))
        def runs_above(fraction: float) -> list[tuple[int, int]]:
            hot = ok & (a > fraction * float(a[peak]))
            edges = np.flatnonzero(np.diff(np.concatenate([[0], hot.astype(int), [0]])))
            return list(zip(edges[::2], edges[1::2]))

        runs = runs_above(0.5)
        if not runs:
            return []
        picks = [max(runs, key=lambda r: r[1] - r[0])]
        picks += [r for r in runs if r[0] <= peak < r[1] and r not in picks]
        # and the run holding the peak where abs(slow) exceeds a quarter of it: a residual
        # that grows within the effect's window (a brief wind: the part the recalibrated
        # whole-flight terms do not take grows as the craft is blown along) exceeds half its
        # peak over the late part of the window only (blind-benchmark seed 7 effect24, wind
        # at 6.2-12.2 s: half-peak run 9.4-12.2 s, quarter-peak run 6.3-12.4 s)
        picks += [r for r in runs_above(self.s.window_low_fraction) if r[0] <= peak < r[1] and r not in picks]
        out = []
        for i0, i1 in picks:
            pad = self.s.window_pad_s
            t0, t1 = float(self.data.t[i0]) - pad, float(self.data.t[i1 - 1]) + pad
            if t1 - t0 <= 0.6 * float(self.data.t[-1]):
                out.append((t0, t1))
        return out


def window_candidate(cand: Candidate, mask: np.ndarray, t0: float, t1: float) -> Candidate:
    """``cand`` with its columns active only where ``mask`` (N,) is 1 (from t0 to t1, s).

    Over a few seconds only the candidate's leading parameters are identifiable
    (``Candidate.window_params``: the wind's force, not its drag in the speed it causes);
    the rest would only cost BIC.
    """
    inner = cand.columns
    assert inner is not None
    n_par = cand.window_params if cand.window_params is not None else len(cand.params)

    def cols(ctx: Any, nl: float) -> tuple:
        off, c = inner(ctx, nl)
        return (None if off is None else off * mask[:, None]), c[:, :, :n_par] * mask[:, None, None]

    only = f" ({', '.join(p.split(' ')[0] for p in cand.params[:n_par])} only)" if n_par < len(cand.params) else ""
    return dataclasses.replace(cand, label=f"{cand.label}{only}, active only {t0:.1f}-{t1:.1f} s", columns=cols,
                               params=cand.params[:n_par])


def eta2(x: np.ndarray, y: np.ndarray, bins: int = 10) -> float:
    """Correlation ratio: share of var(y) explained by the mean of y in quantile bins of x."""
    if x.size < 5 * bins or np.std(y) == 0 or np.std(x) == 0:
        return 0.0
    edges = np.unique(np.quantile(x, np.linspace(0, 1, bins + 1)))
    if edges.size < 3:
        return 0.0
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, edges.size - 2)
    means = np.bincount(idx, weights=y) / np.maximum(np.bincount(idx), 1)
    return float(np.var(means[idx]) / np.var(y))


def _binned_gain(x: np.ndarray, r: np.ndarray, tr: np.ndarray, te: np.ndarray, bins: int = 10) -> float:
    edges = np.unique(np.quantile(x[tr], np.linspace(0, 1, bins + 1)))
    if edges.size < 3:
        return 0.0
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, edges.size - 2)
    means = np.bincount(idx[tr], weights=r[tr], minlength=edges.size - 1) / np.maximum(
        np.bincount(idx[tr], minlength=edges.size - 1), 1)
    before = np.sum(r[te] ** 2)
    after = np.sum((r[te] - means[idx[te]]) ** 2)
    return float(1 - after / before) if before > 0 else 0.0


def _chance_at_least(k: int, n: int) -> float:
    """P(at least k of n fair coin flips come up heads)."""
    return sum(math.comb(n, i) for i in range(k, n + 1)) / 2.0 ** n


def _lag1(res: np.ndarray, mask: np.ndarray) -> float:
    """Lag-1 autocorrelation of the residual over contiguous masked samples (all channels)."""
    pair = mask[1:] & mask[:-1]
    a, b = res[1:][pair], res[:-1][pair]
    den = float(np.sum(b * b))
    return float(np.clip(np.sum(a * b) / den, 0.0, 0.999)) if den > 0 else 0.0


def _opts_str(o: ModelOptions) -> str:
    off = [k for k, v in o.__dict__.items() if v is False]
    return f"ground_effect={o.ground_effect}; off: {', '.join(off) or 'none'}"
