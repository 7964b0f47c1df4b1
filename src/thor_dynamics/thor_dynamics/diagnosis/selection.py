"""Stage 5: selection. Which candidates the data support, and how firmly: the verdict levels.

For one segment (:class:`.setup.Setup`):

1. **Recalibrate first.** The model's calibration parameters are fitted (those the flight
   can identify: Cramér-Rao bound below the physical bound of their change, else kept at
   the vehicle's value), with the gyro bias (kinematics + spec prior) where it applies.
2. **Noise.** An AR model per channel from the recalibrated residual (:mod:`.estimation`);
   re-estimated after each named term.
3. **Each candidate** is fitted on top, in its identifiable sub-form (parameters whose
   Cramér-Rao bound exceeds their physical bound are fixed at 0; of the nested sub-forms the
   one with the lowest BIC), its nonlinear parameter profiled on its interval. Its evidence:
   * ``LR`` = chi^2(model) - chi^2(model + candidate) on all whitened rows (a likelihood
     ratio, chi^2_k under the null); the **naming bar** is the chi^2_k quantile at
     ``Settings.alpha_name``;
   * **held out**: two-fold on alternating blocks (fit on one half, score the other): the
     held-out chi^2 must fall in total and in at least half of the blocks (the per-block t is
     reported as the strength of that evidence);
   * **plausible**: every fitted parameter within 1.5x its physical bound.
4. **Named** = all three; the strongest (largest LR) enters the model and the next round
   starts. A rival of another family within ``ambiguity_lr`` of the winner's LR that no
   longer passes once the winner is in: "ambiguous between ..."; of the same family: "form
   ambiguous between ...".
5. **Suspected** = held-out consistent and LR above the ``alpha_suspect`` quantile but
   below the naming bar, or above the bar but not consistent held out, or implausible:
   reported with the bar missed and by how much.
6. **Unexplained.** What the final model leaves: per channel, the whitened residual against
   a basis of slow functions of time (a DCT, one function per ``unexplained_period_s``) and
   the first two harmonics of the heading (once and twice per revolution), by the same
   likelihood-ratio test, the noise model fitted with that structure taken out; where it
   is significant, the variables it correlates with (correlation ratio in bins), and,
   when those variables move together (time, altitude, throttle), "ambiguous between ...
   (r = ...)". No family name is given there: "no family in the library explains it".
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.stats import chi2 as chi2_dist

from .estimation import ArNoise, Basis, FitResult, Problem, Whitened, block_rows, chi2_of, identifiable, solve, \
    whiten_problem
from .flight import CHANNELS
from .library import Candidate, switch_candidate
from .setup import GYRO_BIAS, Setup, heading


#: The consider parameters the gyro bias is reported beside (:meth:`Selector.bias_beside_torque`).
BODY_TORQUE_NUISANCE = ("nuisance.body_torque_x", "nuisance.body_torque_y")
#: Values a nonlinear parameter is searched over (both signs together).
PROFILE_POINTS = 16


@dataclass(frozen=True)
class Settings:
    """The decision rules (docs/diagnosis.md; chosen on the tuning seeds of the benchmark)."""

    alpha_name: float = 1e-4
    alpha_suspect: float = 1e-3
    #: Two candidates whose LR differ by less than this are not told apart (likelihood ratio 100).
    ambiguity_lr: float = 9.2
    block_s: float = 2.0
    max_terms: int = 4
    plausible_factor: float = 1.5
    #: An actuator candidate's free scale must lie within this of 1 (or 3 standard errors).
    actuator_scale_tolerance: float = 0.5
    ar_order_max: int = 60
    alpha_unexplained: float = 1e-4
    unexplained_period_s: float = 2.0
    #: Recalibrated values outside 1/x .. x of the vehicle's: "may be another vehicle".
    implausible_ratio: float = 2.5
    #: Recalibrated values outside 1/x .. x of the vehicle's (and 4 standard errors from it) are
    #: given beside the verdict: a 25 % change of a calibrated coefficient is not calibration
    #: but a wrong description or physics the recalibration absorbed (a saturating flap reads
    #: as a smaller flap effectiveness).
    recalibration_note_ratio: float = 1.25
    #: Rollouts per actuator candidate when output error profiles its time constant or delay:
    #: factors of the equation-error value, log-spaced (:meth:`Selector._actuators_by_output_error`).
    oe_profile_factors: tuple[float, ...] = (0.4, 0.55, 0.75, 1.0, 1.35, 1.8, 2.5)
    imu_bias_sigmas: float = 4.0


@dataclass
class Term:
    """A candidate in a model: the candidate, its nonlinear value, its parameter names."""

    cand: Candidate
    nl: float | None
    names: list[str]
    fixed: list[bool]


@dataclass
class Evidence:
    candidate: str
    family: str
    form: list[str]
    lr: float
    k: int
    bar: float
    p_value: float
    heldout_gain: float
    heldout_t: float
    blocks_better: str
    consistent: bool
    plausible: bool
    values: dict[str, float]
    se: dict[str, float]
    nonlinear: dict[str, float]
    why_not: list[str] = field(default_factory=list)

    @property
    def passes(self) -> bool:
        return self.lr > self.bar and self.consistent and self.plausible

    def as_dict(self) -> dict:
        d = {k: v for k, v in self.__dict__.items()}
        for k in ("lr", "bar", "heldout_gain", "heldout_t"):
            d[k] = round(float(d[k]), 3)
        d["p_value"] = float(f"{self.p_value:.3g}")
        return d


@dataclass
class RoundState:
    """One round of the selection: the current model whitened, its fit, its held-out folds."""

    terms: list[Term]
    pr: Problem
    fixed: np.ndarray
    w: Whitened
    basis: Basis
    blk: np.ndarray
    folds: list
    #: (rows without one block, its basis) for the block jackknife
    jk: list = field(default_factory=list)


class Selector:
    """Runs steps 1-6 of the module docstring on one :class:`Setup`."""

    def __init__(self, setup: Setup, library: tuple[Candidate, ...], settings: Settings = Settings()) -> None:
        self.s = settings
        self.setup = setup
        self.library = library
        self.base = setup.base_problem()
        self.block = np.floor(setup.flight.t / settings.block_s).astype(int)
        self.bias_beyond_spec = False
        #: Rivals within ambiguity_lr that the encompassing test told apart from the winner.
        self.told_apart: list[dict] = []
        self._cols: dict[Any, tuple[np.ndarray | None, np.ndarray]] = {}
        self.notes: list[str] = []
        self._harm: np.ndarray | None = None
        if setup.regime == "HOVER" and setup.flight.has_attitude:
            psi = heading(setup.flight)
            self._harm = np.column_stack([np.cos(psi), np.sin(psi), np.cos(2 * psi), np.sin(2 * psi)])

    # ------------------------------------------------------------------ building problems
    def candidate_columns(self, cand: Candidate, nl: float | None) -> tuple[np.ndarray | None, np.ndarray]:
        """Observation-space offset and columns of a candidate (cached)."""
        key = (cand.name, cand.label, None if nl is None else round(float(nl), 9))
        if key not in self._cols:
            st = self.setup
            if cand.kind == "switch":
                off, cols = self._switch_columns(cand)
            else:
                assert cand.columns is not None
                off, cols = cand.columns(st, 0.0 if nl is None else float(nl))
            self._cols[key] = (None if off is None else st.observe(off), st.observe(cols) if cols.shape[2] else
                               np.zeros((st.n, 6, 0)))
        return self._cols[key]

    def _switch_columns(self, cand: Candidate) -> tuple[None, np.ndarray]:
        st = self.setup
        sw = next(s for s in st.pred.switches() if s.name == cand.switch)
        p2 = st.pred.with_switch(sw)
        free = tuple(st.calib_names) + tuple(sw.new_free)
        th = np.concatenate([st.theta0, [p2.nominal(k) for k in sw.new_free]])
        lin2 = p2.linearise(st.flight, st.u, free, th, command_jacobians=False, x=st.x)
        cols = []
        for pname in cand.params:
            if pname.startswith("s "):
                cols.append(lin2.wrench - st.lin.wrench)
            else:
                key = next(k for k in sw.new_free if k.split(".")[-1] == pname.split(" ")[0])
                cols.append(lin2.d_theta[:, :, free.index(key)])
        return None, np.stack(cols, axis=2)

    def problem(self, terms: list[Term]) -> tuple[Problem, np.ndarray]:
        pr = self.base
        fixed = list(self._base_fixed)
        for t in terms:
            off, cols = self.candidate_columns(t.cand, t.nl)
            pr = pr.with_columns(off, cols, t.names)
            fixed += t.fixed
        return pr, np.array(fixed, dtype=bool)

    def fit_noise(self, res: np.ndarray, pr: Problem) -> dict[int, ArNoise]:
        """Each channel's AR noise model fitted to ``res`` (N, 6), its structure left out.

        In a spinning hover the once- and twice-per-revolution sinusoids of the heading are
        removed with each run's mean and trend: a body-fixed in-plane force (a thrust asymmetry's)
        is a steady once-per-revolution force in the world, and an AR model fitted with it in
        the data puts a resonance there (6473x the median level against 103x on the null twin,
        tuning seed 101) and whitens it away, so a term's evidence stopped growing with its size
        and its rivals without the force drew level with it."""
        harm = self.revolution_harmonics()
        return {c: ArNoise.fit(res[:, c], pr.mask, self.s.ar_order_max, structure=harm) for c in pr.channels}

    def revolution_harmonics(self) -> np.ndarray | None:
        """(N, 4) cos/sin of the heading and of twice it, in a hover with attitude (a spinning
        craft: in cruise the heading turns with the course, and an orbit's own period is not a
        revolution of the rotor); None otherwise."""
        return self._harm

    def candidate(self, name: str) -> Candidate:
        """The candidate called ``name`` (the library's or a model switch's)."""
        return next(c for c in self.candidates() if c.name == name)

    # ------------------------------------------------------------------ steps
    def recalibrate(self) -> None:
        """Step 1 and 2: identifiable calibration parameters, then the noise model."""
        pr = self.base
        st = self.setup
        white = {c: ArNoise(np.zeros(0), 1.0) for c in pr.channels}
        # provisional channel scales: the robust spread of the nominal residual about its 1 s mean
        r0 = pr.target
        k = max(3, int(round(1.0 / st.flight.dt)))
        from .flight import smooth as _smooth

        for c in pr.channels:
            hf = (r0[:, c] - _smooth(r0[:, c:c + 1], np.ones(k) / k)[:, 0])[pr.mask]
            white[c] = ArNoise(np.zeros(0), max(float(1.4826 * np.median(np.abs(hf - np.median(hf)))), 1e-9))
        bounds = np.array([p.bound for p in st.calib] + [np.inf] * (pr.k - len(st.calib)))
        order = list(range(len(st.calib)))
        fixed0 = np.zeros(pr.k, dtype=bool)
        w = whiten_problem(pr, white)
        self._base_fixed = identifiable(w, pr.names, bounds, fixed0, order, pr.prior)
        for _ in range(2):
            fit = solve(w, pr.names, fixed=self._base_fixed, prior=pr.prior)
            res = pr.target - np.einsum("nck,k->nc", pr.columns, fit.params)
            self.noise = self.fit_noise(res, pr)
            w = whiten_problem(pr, self.noise)
            # which calibration parameters the flight identifies, judged under the noise model
            self._base_fixed = identifiable(w, pr.names, bounds, fixed0, order, pr.prior)
        self.recal = solve(w, pr.names, fixed=self._base_fixed, prior=pr.prior)
        self.recal_white = w
        not_ident = [st.calib[j].name for j in order if self._base_fixed[j]]
        if not_ident:
            self.notes.append("not identifiable from this flight, kept at the vehicle's value: " + ", ".join(not_ident))

    def jackknife(self, fit: FitResult, w: Whitened, pr: Problem, fixed: np.ndarray,
                  noise: dict[int, ArNoise] | None = None) -> FitResult:
        """The fit with each standard error raised to its block jackknife where that is larger.

        The Cramer-Rao bound holds for the noise model; a slow systematic error the AR model
        does not carry (an unmodelled torque of a few hundredths of a mN m, the mocap's
        alignment) moves a DC-like parameter (the gyro bias, a CoM offset) by more than it
        says. Leaving out each 2 s block in turn and refitting, se_jk^2 = (B-1)/B sum (theta_b
        - mean)^2 measures that spread from the data (tuning seeds: the truth of a named effect
        within 2 sigma 23 of 34 with the bound alone)."""
        nm = self.noise if noise is None else noise
        blk = block_rows(w, self.block, {c: nm[c].order for c in pr.channels}, clean=False)
        blocks = [b for b in np.unique(blk) if b >= 0]
        if len(blocks) < 4:
            return fit
        est = []
        for b in blocks:
            rows = blk != b
            est.append(solve(w, pr.names, rows=rows, fixed=fixed, prior=pr.prior).params)
        e = np.array(est)
        nb = len(blocks)
        jk = np.sqrt((nb - 1) / nb * np.sum((e - e.mean(axis=0)) ** 2, axis=0))
        bse = np.where(np.isfinite(fit.bse), np.maximum(fit.bse, jk), fit.bse)
        return FitResult(fit.names, fit.params, bse, fit.cov, fit.chi2, fit.n_rows, fit.fixed, fit.residual_rows,
                         fit.chi2_channel)

    def fit(self, terms: list[Term]) -> tuple[FitResult, Whitened, Problem, np.ndarray]:
        pr, fixed = self.problem(terms)
        w = whiten_problem(pr, self.noise)
        return solve(w, pr.names, fixed=fixed, prior=pr.prior), w, pr, fixed

    def applicable(self, cand: Candidate, used: set[str]) -> str | None:
        st = self.setup
        if cand.family in used:
            return "its family is already in the model"
        if st.regime not in cand.regimes:
            return f"not a {st.regime.lower()} effect"
        for need in cand.needs:
            if need in CHANNELS:
                if CHANNELS.index(need) not in st.channels:
                    return f"{need} not assessable: {st.not_assessable.get(need, '')}"
            elif need == "thor" and not st.vehicle.is_thor:
                return "needs THOR's rotor data"
            elif need == "lumped" and st.vehicle.is_thor:
                return "in THOR's model as a switch"
            elif need == "two_motors" and len(st.vehicle.motors) < 2:
                return "one motor only"
            elif need == "flaps":
                if not st.vehicle.flaps:
                    return "no flaps"
                idx = [st.vehicle.actuator_names.index(f.actuator) for f in st.vehicle.flaps]
                if float(np.std(st.u[st.mask][:, idx])) < 0.01:
                    return "flap command not excited"
        if cand.kind == "actuator" and cand.name == "motor_lag":
            idx = [st.vehicle.actuator_names.index(m.actuator) for m in st.vehicle.motors]
            if float(np.std(st.u[st.mask][:, idx])) < 1e-4:
                return "throttle not excited"
        return None

    # ------------------------------------------------------------------ one round's state
    def round_state(self, terms: list[Term]) -> "RoundState":
        pr, fixed = self.problem(terms)
        w = whiten_problem(pr, self.noise)
        blk = block_rows(w, self.block, {c: self.noise[c].order for c in pr.channels})
        folds = []
        for fold in (0, 1):
            train = (blk >= 0) & (blk % 2 == fold)
            test = (blk >= 0) & (blk % 2 != fold)
            if np.any(train) and np.any(test):
                folds.append((train, test, Basis(w, fixed, pr.prior, rows=train)))
        jblk = block_rows(w, self.block, {c: self.noise[c].order for c in pr.channels}, clean=False)
        jk = [(jblk != b, Basis(w, fixed, pr.prior, rows=jblk != b)) for b in np.unique(jblk) if b >= 0]
        return RoundState(terms, pr, fixed, w, Basis(w, fixed, pr.prior), blk, folds, jk if len(jk) >= 4 else [])

    def robust(self, rs: "RoundState", cw: np.ndarray, beta: np.ndarray, cov: np.ndarray) -> tuple[float, np.ndarray]:
        """The Wald statistic of ``beta`` under its block-jackknife covariance, and that covariance
        (or the Cramer-Rao one where it is larger).

        The likelihood ratio trusts the AR noise model; slow systematic errors (the model's own,
        a state estimate's) make it overconfident, most for DC-like terms: in cruise, winds of a
        few mm/s passed at LR > 100 on null flights. Leaving out each 2 s block, refitting and
        taking the spread of the estimates measures the error the data actually show; the
        evidence used is the smaller of the LR and this Wald statistic."""
        if not rs.jk:
            return float("inf"), cov
        est = []
        for rows, basis in rs.jk:
            _lr, b, _c = basis.test(cw[rows])
            est.append(b)
        e = np.array(est)
        nb = e.shape[0]
        cj = (nb - 1) / nb * (e - e.mean(axis=0)).T @ (e - e.mean(axis=0))
        c = np.where(np.diag(cj)[:, None] * np.diag(cj)[None, :] > np.diag(cov)[:, None] * np.diag(cov)[None, :], cj, cov)
        try:
            wald = float(beta @ np.linalg.solve(c, beta))
        except np.linalg.LinAlgError:
            wald = float("inf")
        return wald, c

    def whitened_columns(self, rs: "RoundState", cols: np.ndarray) -> np.ndarray:
        """Observation-space columns (N, 6, k) whitened onto the rows of ``rs.w`` (M, k)."""
        out = []
        for c in rs.pr.channels:
            rows, _idx = self.noise[c].whiten(cols[:, c, :], rs.pr.mask)
            out.append(rows)
        cw = np.concatenate(out, axis=0)
        n_extra = rs.w.y.size - cw.shape[0]
        if n_extra:
            cw = np.vstack([cw, np.zeros((n_extra, cw.shape[1]))])
        return cw

    def heldout(self, rs: "RoundState", cw: np.ndarray, fixed_one: bool = False) -> tuple[float, float, str, bool]:
        """Two-fold held-out check of candidate columns ``cw`` (whitened, on ``rs.w``'s rows):
        (gain, t, 'k of n', consistent). ``fixed_one``: the single column enters with its
        coefficient held at 1 (an actuator candidate's physical form)."""
        d_blocks = []
        tot0 = tot1 = 0.0
        for train, test, basis in rs.folds:
            r0 = basis.residual_on(rs.w, test)
            if fixed_one:
                g = basis.coefficients(cw[train])
                r1 = r0 - (cw[test] - basis._xs(rs.w, test) @ g)[:, 0]
            else:
                r1 = basis.residual_on(rs.w, test, cw[train], cw[test])
            bt = rs.blk[test]
            for b in np.unique(bt):
                m = bt == b
                c0, c1 = float(r0[m] @ r0[m]), float(r1[m] @ r1[m])
                d_blocks.append(c0 - c1)
                tot0 += c0
                tot1 += c1
        d = np.array(d_blocks)
        if d.size == 0 or tot0 <= 0:
            return 0.0, 0.0, "0 of 0", False
        gain = 1.0 - tot1 / tot0
        tstat = float(np.mean(d) / (np.std(d, ddof=1) / math.sqrt(d.size) + 1e-300)) if d.size > 2 else 0.0
        nb = int(np.sum(d > 0))
        # the held-out check guards against a term that fits the training half only (a
        # misspecified model, an artefact); the likelihood ratio is the test of significance, so
        # here the term must not make the held-out prediction worse, in total and in most blocks
        # (at least half of them better). (Requiring the per-block improvements to be
        # consistent beyond their spread halved the power for terms that share columns with the
        # gyro bias: a CoM offset of 3.7x its detection limit passed the LR at 6 of 10 blocks
        # better, t 0.6.) The blocks' t and count are reported.
        consistent = bool(np.sum(d) > 0 and 2 * nb >= d.size)
        return float(gain), tstat, f"{nb} of {d.size}", consistent

    def evaluate(self, rs: "RoundState", cand: Candidate) -> Evidence | None:
        """Step 3 for one candidate on top of the round's model."""
        st = self.setup
        if cand.kind == "actuator":
            return self._evaluate_actuator(rs, cand)
        off, cols = self.candidate_columns(cand, None)
        k_all = cols.shape[2]
        names = [f"{cand.name}.{p}" for p in cand.params[:k_all]]
        bounds = np.array(cand.bound_values(st)[:k_all], dtype=float)
        cw = self.whitened_columns(rs, cols)
        cp = rs.basis.perp(cw)
        g = cp.T @ cp
        z = 2.0 * math.sqrt(float(chi2_dist.isf(self.s.alpha_name, 1)))  # see estimation.identifiable
        ident: list[int] = []
        for j in range(k_all):
            sub = ident + [j]
            try:
                se_j = math.sqrt(max(float(np.linalg.inv(g[np.ix_(sub, sub)])[-1, -1]), 0.0))
            except np.linalg.LinAlgError:
                continue
            if z * se_j < bounds[j]:
                ident.append(j)
        best: tuple | None = None
        n_rows = max(rs.w.y.size, 10)
        for m in cand.forms():
            sub = [j for j in ident if j < m]
            if not sub:
                continue
            lr, beta, cov = rs.basis.test(cw[:, sub])
            bic = -lr + len(sub) * math.log(n_rows)
            if best is None or bic < best[0]:
                best = (bic, lr, beta, cov, sub)
        if best is None:
            return None
        _bic, lr_crlb, beta, cov, sub = best
        wald, cov = self.robust(rs, cw[:, sub], beta, cov)
        lr = min(lr_crlb, wald)
        k = len(sub)
        bar = float(chi2_dist.isf(self.s.alpha_name, k))
        gain, tstat, better, consistent = self.heldout(rs, cw[:, sub])
        values = {names[j]: float(beta[i]) for i, j in enumerate(sub)}
        ses = {names[j]: float(math.sqrt(max(cov[i, i], 0.0))) for i, j in enumerate(sub)}
        plausible = all(abs(values[names[j]]) <= self.s.plausible_factor * bounds[j] for j in sub)
        why = []
        if not lr > bar:
            why.append(f"LR {lr:.1f} below the naming bar {bar:.1f}")
        if not consistent:
            why.append(f"held out not consistent (gain {gain:+.4f}, t {tstat:.2f}, blocks better {better})")
        if not plausible:
            why.append("a fitted value beyond 1.5x its physical bound")
        ev = Evidence(cand.name, cand.family, [cand.params[j] for j in sub], lr, k, bar,
                      float(chi2_dist.sf(max(lr, 0.0), k)), gain, tstat, better, consistent, plausible, values, ses, {},
                      why)
        ev._term = Term(cand, None, names, [j not in sub for j in range(k_all)])  # type: ignore[attr-defined]
        return ev

    # ------------------------------------------------------------------ actuator candidates
    def _actuator_column(self, rs: "RoundState", cand: Candidate, nl: float) -> np.ndarray:
        """Whitened wrench change of an actuator candidate at ``nl`` (its strength s a column)."""
        off, _c = self.candidate_columns(cand, float(nl))
        assert off is not None
        return self.whitened_columns(rs, off[:, :, None])

    def _profile(self, f: Any, lo: float, hi: float) -> tuple[float, float]:
        """Maximise ``f`` over [lo, hi] outside |v| < dt (shorter lags and delays than one grid
        interval are below the time resolution of the flight: not distinguishable)."""
        dt = self.setup.flight.dt
        best = (-math.inf, 0.0)
        for a0, b0 in ((max(lo, dt), hi), (lo, min(hi, -dt))):
            if b0 <= a0:
                continue
            grid = np.linspace(a0, b0, PROFILE_POINTS // 2)
            vals = [f(g) for g in grid]
            i = int(np.argmax(vals))
            a, b = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
            r = minimize_scalar(lambda v: -f(v), bounds=(a, b), method="bounded", options={"xatol": 1e-3 * (hi - lo)})
            v, val = (float(r.x), float(-r.fun)) if -r.fun >= vals[i] else (float(grid[i]), float(vals[i]))
            if val > best[0]:
                best = (val, v)
        return best[1], best[0]

    def _evaluate_actuator(self, rs: "RoundState", cand: Candidate) -> Evidence | None:
        """A lag or a delay of the command, in its physical form: the lagged (shifted) command
        itself, with no free scale; only its time constant (delay) is profiled.

        The closed loop feeds the gyro noise into the command (Eq. 22's PI, the cyclic), and
        the smoothed derivative of the same noise is in the measured torque, so the *shape* of a
        lag's wrench change correlates with the equation-error noise even where there is none:
        with a free scale s the fit takes s ~ 0.04 of a 43 ms lag (LR 70 on a null lift test;
        a 6 ms "motor lag" at LR 18-22 on every null hover). A real lag needs s = 1, and the
        artefact does not fit at s = 1: the likelihood ratio with the coefficient held at 1,
        LR = 2 o'r - o'o (o the candidate's change, r the residual, both projected off the
        model's columns), is negative on the nulls and the expected |o|^2 for a real lag.
        """
        assert cand.nonlinear is not None
        _n, lo, hi = cand.nonlinear

        def lr_of(v: float) -> float:
            op = rs.basis.perp(self._actuator_column(rs, cand, v))[:, 0]
            return float(2.0 * op @ rs.basis.resid - op @ op)

        nl, lr = self._profile(lr_of, lo, hi)
        ow = self._actuator_column(rs, cand, nl)
        _lr_free, beta, cov = rs.basis.test(ow)
        _wald, cov = self.robust(rs, ow, beta, cov)
        s_val, s_se = float(beta[0]), float(math.sqrt(max(cov[0, 0], 0.0)))
        # the fixed-form evidence under the robust scale: 2 s - 1 of |o|^2 at s, the same
        # shrunk by the ratio of the two variances of s
        ratio = float(np.diag(rs.basis.test(ow)[2])[0]) / max(s_se * s_se, 1e-300)
        lr = lr * min(1.0, ratio)
        k = 1
        # the time constant was searched over PROFILE_POINTS values: the bar of the best of them
        # (Bonferroni over the search, so that a profiled parameter has the false-alarm rate of
        # a fixed one)
        bar = float(chi2_dist.isf(self.s.alpha_name / PROFILE_POINTS, k))
        gain, tstat, better, consistent = self.heldout(rs, ow, fixed_one=True)
        # the physical form predicts a free scale of 1 at the right time constant; the closed
        # loop's noise feedback puts a term like the command's derivative into the residual that
        # a short lag fits with s ~ 4-5 on every steady hover (and a short lead with s ~ -6): a
        # scale that far from 1 falsifies the actuator hypothesis (not identifiable there)
        plausible = abs(s_val - 1.0) <= max(self.s.actuator_scale_tolerance, 3.0 * s_se)
        why = []
        if not lr > bar:
            why.append(f"LR {lr:.1f} below the naming bar {bar:.1f}")
        if not consistent:
            why.append(f"held out not consistent (gain {gain:+.4f}, t {tstat:.2f}, blocks better {better})")
        if not plausible:
            why.append(f"its free scale is {s_val:.2f} +- {s_se:.2f}, not the 1 of a lagged or shifted command (in a "
                       "steady hover the closed loop's response to sensor noise fakes such a term)")
        ev = Evidence(cand.name, cand.family, [cand.nonlinear[0]], lr, k, bar, float(chi2_dist.sf(max(lr, 0), k)),
                      gain, tstat, better, consistent, plausible, {}, {}, {f"{cand.name}.{cand.nonlinear[0]}": nl}, why)
        ev.free_scale = {"s": s_val, "se": s_se}  # type: ignore[attr-defined]
        ev._term = Term(cand, nl, [], [])  # type: ignore[attr-defined]
        return ev

    # ------------------------------------------------------------------ the whole selection
    def candidates(self) -> list[Candidate]:
        out = list(self.library)
        for sw in self.setup.pred.switches():
            out.append(switch_candidate(sw.name))
        return out

    def run(self) -> dict:
        st = self.setup
        self.recalibrate()
        terms: list[Term] = []
        named: list[dict] = []
        tested: list[dict] = []
        used: set[str] = set()
        suspected: list[dict] = []
        for round_ in range(self.s.max_terms):
            # the noise model stays the one of the recalibrated model: refitted after a named
            # term, its low-frequency level (an extrapolation of the AR fit, which the whitening
            # weights up to ~200 times) came out below the noise once a slow term had taken part
            # of it, and a second, spurious slow term passed (a vertical force after the climb
            # inflow, 12 standard errors on a lift test of seed 101)
            rs = self.round_state(terms)
            evs: list[Evidence] = []
            for cand in self.candidates():
                why = self.applicable(cand, used)
                if why is not None:
                    if round_ == 0:
                        tested.append({"candidate": cand.name, "status": "not tested", "why": why})
                    continue
                ev = self.evaluate(rs, cand)
                if ev is None:
                    if round_ == 0:
                        tested.append({"candidate": cand.name, "status": "not identifiable",
                                       "why": "no parameter of it is identifiable from this flight"})
                    continue
                evs.append(ev)
                if round_ == 0:
                    tested.append({"status": "passes" if ev.passes else "rejected", **ev.as_dict()})
            gev = self.evaluate_gyro_bias(rs) if "imu_bias" not in used else None
            if gev is not None:
                evs.append(gev)
                if round_ == 0:
                    tested.append({"status": "passes" if gev.passes else "rejected", **gev.as_dict()})
            passing = sorted([e for e in evs if e.passes], key=lambda e: -e.lr)
            if not passing:
                suspected = self._suspects(evs)
                break
            best = passing[0]
            oe_apart: set[str] = set()
            oe_amb: list[Evidence] = []
            acts = [e for e in passing if self._is_actuator(e)]
            if best in acts and len(acts) > 1:
                decided = self._actuators_by_output_error(terms, acts)
                if decided is not None:
                    win, verdicts = decided
                    lr_oe = {r.candidate: v for r, v in verdicts}
                    # output error overrides equation error only where it tells them apart
                    if win is best or lr_oe.get(best.candidate, 0.0) >= self.s.ambiguity_lr:
                        best = win
                        for r, v in verdicts:
                            if v >= self.s.ambiguity_lr:
                                self.told_apart.append({"winner": best.candidate, "rival": r.candidate,
                                                        "by": "output error", "rival_lr": round(r.lr, 3),
                                                        "output_error_lr": round(v, 2)})
                                oe_apart.add(r.candidate)
                                used.add(r.family)
                    else:  # the two methods disagree and output error does not decide: not told apart
                        oe_amb.append(win)
            if best.candidate != "gyro_bias" and not oe_apart and not oe_amb:
                best = self._encompassing_leader(terms, best, passing)
            entry = self._entry(best)
            rivals = [e for e in passing if e is not best and e.family != best.family
                      and e.lr >= best.lr - self.s.ambiguity_lr and e.candidate not in oe_apart]
            same = [e for e in evs if e is not best and e.family == best.family and e.lr > e.bar
                    and e.lr >= best.lr - self.s.ambiguity_lr]
            if best.candidate == "gyro_bias":
                # not a term: the bias is in the model already; its spec prior is relaxed. The
                # bias has no held-out test (it is a prior, not a column), so its rivals are the
                # body-fixed torques within ambiguity_lr that pass the bar and are plausible,
                # held out or not: for DC-like terms the held-out blocks are a coin flip, and
                # without this a CoM offset whose held-out check failed was named "gyro bias
                # beyond its spec" alone (com_sweep, seed 31)
                rivals = [e for e in evs if e is not best and e.lr > e.bar and e.plausible
                          and e.lr >= best.lr - self.s.ambiguity_lr]
                spec_prior = self.base.prior
                self.base.prior = self._wide_prior()
                self.bias_beyond_spec = True
                entry = self._entry(best)
                amb = self._ambiguous(terms, best, rivals, spec_prior)
                if amb:
                    entry["ambiguous_with"] = [r.candidate for r in amb]
                    entry["ambiguity"] = "ambiguous between gyro_bias, " + ", ".join(r.candidate for r in amb) + \
                        f" (LR {best.lr:.1f} vs " + ", ".join(f"{r.lr:.1f}" for r in amb) + ")"
                    for r in amb:
                        used.add(r.family)
                named.append(entry)
                used.add("imu_bias")
                continue
            new_terms = terms + [best._term]  # type: ignore[attr-defined]
            amb = self._ambiguous(terms, best, [r for r in rivals if r not in oe_amb]) + oe_amb
            if amb or same:
                names_amb = [best.candidate] + [r.candidate for r in same + amb]
                entry["ambiguous_with"] = [r.candidate for r in same + amb]
                entry["ambiguity"] = ("form ambiguous between " if not amb else "ambiguous between ") + ", ".join(
                    names_amb) + f" (LR {best.lr:.1f} vs " + ", ".join(f"{r.lr:.1f}" for r in same + amb) + ")"
                for r in amb:
                    used.add(r.family)
            named.append(entry)
            used.add(best.family)
            terms = new_terms
        self.terms = terms
        final, final_w, final_pr, final_fx = self.fit(terms)
        final = self.jackknife(final, final_w, final_pr, final_fx)
        est = self.final_estimate(final, final_pr, final_fx) if terms else final
        for e in named:
            for key in list(e["se"]):
                if key in est.names:
                    e["se"][key] = float(est.bse[est.names.index(key)])
                    e["values"][key] = float(est.params[est.names.index(key)])
        self.final = final
        unexplained = self.unexplained(final, final_w, final_pr)
        imu = self.imu_report(self.bias_beside_torque(terms, final))
        return {"regime": st.regime, "model": st.pred.label, "channels_assessed": [CHANNELS[c] for c in st.channels],
                "not_assessable": st.not_assessable, "recalibration": self.params_report(self.recal),
                "final_parameters": self.params_report(est), "tested": tested, "named": named,
                "suspected": suspected, "told_apart": self.told_apart, "unexplained": unexplained,
                "imu": imu, "noise": {CHANNELS[c]: {"ar_order": n.order, "sigma": n.sigma}
                                      for c, n in self.noise.items()},
                "fit": self.fit_improvement(final_w), "plausibility": self.plausibility(self.recal, est),
                "notes": list(self.notes)}

    def final_estimate(self, final: FitResult, pr: Problem, fixed: np.ndarray, iterations: int = 2) -> FitResult:
        """The named model's parameters by iterated feasible GLS: the noise model refitted to
        the named model's own residual, the fit repeated under it (block-jackknife errors).

        The selection judges every candidate under the recalibrated model's noise model, whose
        low-frequency level still holds the effect (a slow effect looks like coloured noise
        there); that keeps the naming honest, but the estimate it weights is pulled towards
        zero: a cruise wind came out at 35-52 % of its size. Once the model carries the
        effect, its residual is the noise, and the estimate under that noise model is the
        one the flight-test literature's equation error method reports.

        Its standard errors are not smaller than the recalibrated noise model's: the refitted
        model's lower low-frequency level made them smaller than the values' actual error,
        and the truth fell outside 2 sigma (tuning seeds, climb inflow 1 of 7 within,
        was 7 of 7; cruise wind 4 of 7, was 6 of 7). The noise model is itself an estimate
        and the two bracket it, so the larger error is reported."""
        f = final
        for _ in range(max(iterations, 1)):
            res = pr.target - np.einsum("nck,k->nc", pr.columns, f.params)
            noise = self.fit_noise(res, pr)
            w = whiten_problem(pr, noise)
            f = solve(w, pr.names, fixed=fixed, prior=pr.prior)
        f = self.jackknife(f, w, pr, fixed, noise)
        bse = np.where(np.isfinite(final.bse), np.fmax(f.bse, final.bse), f.bse)
        return FitResult(f.names, f.params, bse, f.cov, f.chi2, f.n_rows, f.fixed, f.residual_rows, f.chi2_channel)

    def _wide_prior(self) -> list[tuple[int, float, float]]:
        pr = self.base
        return [(j, m, (10.0 * sd if pr.names[j] in GYRO_BIAS else sd)) for j, m, sd in pr.prior]

    def evaluate_gyro_bias(self, rs: "RoundState") -> Evidence | None:
        """A gyro bias beyond its spec, as a candidate of its own: the model with the bias's spec
        prior 10x wider against the model with it. A faulty gyro is not held to its spec; a
        body-fixed torque that the relaxed bias could also absorb competes with it in the same
        round (relaxing the prior before the selection named a gyro bias for every CoM offset
        and rotor-speed mismatch of seed 106)."""
        pr = rs.pr
        idx = [j for j, _m, _sd in pr.prior if pr.names[j] in GYRO_BIAS]
        if not idx or self.bias_beyond_spec:
            return None
        wide = [(j, m, (10.0 * sd if pr.names[j] in GYRO_BIAS else sd)) for j, m, sd in pr.prior]
        f0 = solve(rs.w, pr.names, fixed=rs.fixed, prior=pr.prior)
        f1 = solve(rs.w, pr.names, fixed=rs.fixed, prior=wide)
        lr = f0.chi2 - f1.chi2
        k = len(idx)
        bar = float(chi2_dist.isf(self.s.alpha_name, k))
        est = {pr.names[j]: float(f1.params[j]) for j in idx}
        ses = {pr.names[j]: float(f1.bse[j]) for j in idx}
        spec = self.setup.vehicle.sensors.gyro_bias_sigma_rad_s
        beyond = any(abs(v) > self.s.imu_bias_sigmas * spec for v in est.values())
        why = [] if lr > bar else [f"LR {lr:.1f} below the naming bar {bar:.1f}"]
        if not beyond:
            why.append(f"the relaxed bias stays within {self.s.imu_bias_sigmas:.0f}x its spec")
        ev = Evidence("gyro_bias", "imu_bias", ["b_x", "b_y", "b_z"], lr, k, bar, float(chi2_dist.sf(max(lr, 0), k)),
                      0.0, 0.0, "-", True, beyond, est, ses, {}, why)
        return ev

    def _is_actuator(self, e: Evidence) -> bool:
        c = next((x for x in self.library if x.name == e.candidate), None)
        return c is not None and c.kind == "actuator" and c.command_transform is not None

    def _actuators_by_output_error(self, terms: list[Term], acts: list[Evidence]
                                   ) -> tuple[Evidence, list[tuple[Evidence, float]]] | None:
        """Which of the passing actuator candidates ``acts`` (a motor lag, a servo lag, a time
        offset) the flight supports, by output error: the winner and, for each other one, the
        output-error likelihood ratio against it; None where THOR's compiled model cannot roll
        out (another vehicle, no attitude) or too few 1 s segments are in the mask.

        Equation error cannot always decide between them: the closed loop puts the gyro noise
        into the command, and the smoothed derivative of that noise is in the measured wrench,
        so a shifted command correlates with the equation-error noise (the reason
        :meth:`_evaluate_actuator` holds the strength at 1). A 42 ms motor lag on the lift test
        (tuning seed 103) gave a time offset LR 174 against the lag's 99, and named the offset.
        Rolled out, the model driven by the transformed command predicts the measured spin,
        climb and height, and the command's noise is an input, not a regressor error.

        Each candidate's time constant (delay) is profiled again under output error, over
        ``Settings.oe_profile_factors`` of its equation-error value: 1 s rollouts from the
        measured states (:func:`.output_error.short_horizon`, every segment in the mask), the
        score the sum over channels of the mean square error over the model's without it (the
        named actuator terms in, the recalibrated values). The lowest score wins. Against each
        other candidate the likelihood ratio is ``n log(S_rival / S_winner)`` in the channel
        where it is largest, S a channel's summed square error over the n segments: one
        independent sample a segment (the error of a 1 s rollout is one drift), and one
        channel (spin, climb and height carry the same information more than once).
        """
        st = self.setup
        if st.vehicle.thor is None or st.flight.quaternion is None:
            return None
        from .output_error import CHANNELS as OE_CHANNELS
        from .output_error import ModelView, applied_terms, bias_of, calibration_values, short_horizon

        recal = self.recal
        names_ = tuple(st.calib_names)
        values = calibration_values(st, recal)
        opts, (tf, uf) = applied_terms(st, terms, st.pred.opts)
        dt = float(tf[1] - tf[0])
        bias = bias_of(recal.names, recal.params)

        def per_segment(u: np.ndarray) -> dict[str, np.ndarray] | None:
            try:
                r = short_horizon(st, ModelView(opts, names_, values, None, (tf, u), bias), st.mask)
            except (RuntimeError, ValueError, OSError):
                return None
            if r.get("segments", 0) < 3:
                return None
            return {ch: np.square(np.asarray(r["per_segment"][ch])) for ch in OE_CHANNELS}

        ref = per_segment(uf)
        if ref is None:
            return None
        scale = {ch: max(float(np.mean(ref[ch])), 1e-300) for ch in OE_CHANNELS}
        best_of: dict[str, tuple[float, float, dict[str, np.ndarray]]] = {}
        for e in acts:
            c = next(x for x in self.library if x.name == e.candidate)
            assert c.command_transform is not None and c.nonlinear is not None
            _n, lo, hi = c.nonlinear
            nl0 = float(next(iter(e.nonlinear.values()))) if e.nonlinear else 0.0
            for fct in self.s.oe_profile_factors:
                nl = min(max(nl0 * fct, lo), hi)
                seg = per_segment(c.command_transform(uf, nl, dt, st))
                if seg is None:
                    return None
                score = float(sum(np.sum(seg[ch]) / scale[ch] for ch in OE_CHANNELS))
                if e.candidate not in best_of or score < best_of[e.candidate][0]:
                    best_of[e.candidate] = (score, nl, seg)
        order = sorted(acts, key=lambda e: best_of[e.candidate][0])
        win = order[0]
        w_seg = best_of[win.candidate][2]
        out = []
        for r in order[1:]:
            r_seg = best_of[r.candidate][2]
            n = r_seg[OE_CHANNELS[0]].size
            lr = max(n * math.log(max(float(np.sum(r_seg[ch])), 1e-300) / max(float(np.sum(w_seg[ch])), 1e-300))
                     for ch in OE_CHANNELS)
            out.append((r, float(lr)))
        self.notes.append("actuator candidates by output error (1 s rollouts, mean score over the model's without "
                          "them; output-error LR against the winner): " + ", ".join(
                              f"{e.candidate} at {best_of[e.candidate][1]:.4g} s: "
                              f"{best_of[e.candidate][0] / w_seg[OE_CHANNELS[0]].size:.3f}" for e in order)
                          + "; " + ", ".join(f"{r.candidate} LR {v:.1f}" for r, v in out))
        return win, out

    def _encompassing_leader(self, terms: list[Term], best: Evidence, passing: list[Evidence]) -> Evidence:
        """The round's leader by encompassing, not by its LR alone: a rival within the ambiguity
        margin that still passes once the leader is in, while the leader no longer passes once
        the rival is in instead, explains what the leader does and more, and leads instead.

        The LR ranks candidates under the noise model, but the evidence used is the smaller of the
        LR and the block-jackknife Wald statistic, and the jackknife takes more from some
        signatures than from others: a thrust asymmetry's once-per-revolution world force varies
        from block to block more than the noise model says (its Wald 0.6-0.8 of its LR on four of
        five 1 % cases), a body-fixed torque's DC not (Wald = LR). On a 1 % asymmetry (seed 13) a
        product of inertia led at LR 58.4 against the asymmetry's 53.1 (LR 87.9 before the
        jackknife), although the asymmetry adds 29.5 on top of it and it adds 13.0 on top of the
        asymmetry; taken as the leader, the asymmetry was never named and a gyro bias beyond its
        spec was named beside the product of inertia."""
        seen = {best.candidate}
        while True:
            rs_b = None  # the model with the leader, built only if a rival is near enough
            swap = None
            for r in passing:
                if (r.candidate in seen or r.family == best.family or not hasattr(r, "_term")
                        or r.lr < best.lr - self.s.ambiguity_lr):
                    continue
                if rs_b is None:
                    rs_b = self.round_state(terms + [best._term])  # type: ignore[attr-defined]
                on_best = self.evaluate(rs_b, self.candidate(r.candidate))
                if on_best is None or not on_best.passes:
                    continue
                rs_r = self.round_state(terms + [r._term])  # type: ignore[attr-defined]
                back = self.evaluate(rs_r, self.candidate(best.candidate))
                if back is None or not back.passes:
                    self.notes.append(f"encompassing: {r.candidate} leads instead of {best.candidate} (LR {r.lr:.1f} "
                                      f"against {best.lr:.1f}): it adds LR {on_best.lr:.1f} on top of {best.candidate}, "
                                      f"which adds {0.0 if back is None else back.lr:.1f} on top of it")
                    swap = r
                    break
            if swap is None:
                return best
            seen.add(swap.candidate)
            best = swap

    def _ambiguous(self, terms: list[Term], best: Evidence, rivals: list[Evidence],
                   spec_prior: list | None = None) -> list[Evidence]:
        """The rivals the data cannot tell from the winner ``best`` (whose model is ``terms`` +
        the winner; for a gyro bias, the relaxed prior is already in ``self.base``).

        A rival is told apart when it no longer passes once the winner is in **and** the winner
        still adds evidence once the rival is in instead (an encompassing test: the winner
        explains what the rival does and more). That second test is at the suspect level
        (``alpha_suspect``) and held out: the rival is a hypothesis that has already passed, so
        the question is no longer whether there is an effect but which one. A rival that fails
        once the winner is in, while the winner adds nothing to it, is the same column: the
        body-fixed torques at constant spin."""
        if not rivals:
            return []
        with_best = terms if best.candidate == "gyro_bias" else terms + [best._term]  # type: ignore[attr-defined]
        rs2 = self.round_state(with_best)
        amb = []
        for r in rivals:
            if r.candidate == "gyro_bias":
                ev2 = self.evaluate_gyro_bias(rs2)
            else:
                ev2 = self.evaluate(rs2, self.candidate(r.candidate))
            if ev2 is not None and ev2.passes:
                continue  # both pass together: not rivals but two effects (the next round's)
            lr_on_rival = self._dominates(terms, best, r, spec_prior)
            if lr_on_rival is not None:
                self.told_apart.append({"winner": best.candidate, "rival": r.candidate, "rival_lr": round(r.lr, 3),
                                        "winner_lr_on_top_of_rival": round(lr_on_rival, 3)})
                continue
            amb.append(r)
        return amb

    def _dominates(self, terms: list[Term], best: Evidence, rival: Evidence, spec_prior: list | None) -> float | None:
        """The LR ``best`` adds on top of ``rival`` when that passes at the suspect level, held out
        (else None). For a gyro-bias winner: relaxing the bias's spec prior, ``spec_prior``, on
        top of the rival."""
        if rival.candidate == "gyro_bias" or not hasattr(rival, "_term"):
            return None  # the relaxed bias is a prior, not a term a model can hold beside another
        if best.candidate == "gyro_bias":
            assert spec_prior is not None
            saved, flag = self.base.prior, self.bias_beyond_spec
            self.base.prior, self.bias_beyond_spec = spec_prior, False
            try:
                rs_r = self.round_state(terms + [rival._term])  # type: ignore[attr-defined]
                ev = self.evaluate_gyro_bias(rs_r)
            finally:
                self.base.prior, self.bias_beyond_spec = saved, flag
        else:
            rs_r = self.round_state(terms + [rival._term])  # type: ignore[attr-defined]
            ev = self.evaluate(rs_r, self.candidate(best.candidate))
        if ev is None:
            return None
        bar = float(chi2_dist.isf(self.s.alpha_suspect, ev.k))
        return float(ev.lr) if ev.lr > bar and ev.consistent and ev.plausible else None

    def _entry(self, e: Evidence) -> dict:
        if e.candidate == "gyro_bias":
            return {"candidate": "gyro_bias", "family": "imu_bias", "label": "gyro bias beyond its spec",
                    "formula": "gyro = omega + b, |b| above 4x the sensor's turn-on spec",
                    "signature": "a body-fixed torque through omega x I omega and the rate damping, a drift of the "
                                 "integrated gyro against the mocap", "level": "named", **e.as_dict()}
        c = next(x for x in self.candidates() if x.name == e.candidate)
        return {"candidate": c.name, "family": c.family, "label": c.label, "formula": c.formula,
                "signature": c.signature, "level": "named", **e.as_dict()}

    def _suspects(self, evs: list[Evidence]) -> list[dict]:
        out = []
        for e in sorted(evs, key=lambda e: -e.lr):
            if not e.plausible and e.nonlinear:
                continue  # an actuator form whose free scale falsifies it is no suspect
            bar_s = float(chi2_dist.isf(self.s.alpha_suspect, e.k))
            if (e.consistent and e.lr > bar_s) or (e.lr > e.bar and not e.passes):
                d = self._entry(e)
                d["level"] = "suspected"
                d["why_not_named"] = "; ".join(e.why_not)
                out.append(d)
        return out[:3]

    # ------------------------------------------------------------------ reports
    def params_report(self, f: FitResult) -> list[dict]:
        st = self.setup
        out = []
        for i, nm in enumerate(f.names):
            nominal = None
            value = float(f.params[i])
            if i < len(st.calib):
                nominal = float(st.theta0[i])
                value = nominal + value  # the problem's parameters are changes from the nominal
            out.append({"name": nm, "value": value, "sigma": None if not np.isfinite(f.bse[i]) else float(f.bse[i]),
                        "nominal": nominal, "fitted": bool(not f.fixed[i])})
        for t in getattr(self, "terms", []):
            if t.nl is not None and t.cand.nonlinear is not None:
                out.append({"name": f"{t.cand.name}.{t.cand.nonlinear[0]}", "value": float(t.nl), "sigma": None,
                            "nominal": None, "fitted": True})
        return out

    def plausibility(self, f: FitResult, final: FitResult | None = None) -> dict:
        """Recalibrated values ``f`` against the vehicle's: beyond ``implausible_ratio`` the
        fit is implausible (another vehicle?). The calibration parameters of the ``final``
        model (with what was named) beyond ``recalibration_note_ratio`` and 4 standard errors
        are listed as ``far`` (the verdict gives them): a named effect takes back what the
        recalibration had absorbed of it (a climb inflow missing from the model moves k_dd or
        k_wd by 30-90 % until it is named)."""
        st = self.setup
        bad = []
        for i, spec in enumerate(st.calib):
            if f.fixed[i] or spec.nominal == 0:
                continue
            ratio = (spec.nominal + f.params[i]) / spec.nominal
            if not (1 / self.s.implausible_ratio <= ratio <= self.s.implausible_ratio):
                bad.append(f"{spec.name} = {spec.nominal + f.params[i]:.4g} is {ratio:.2f}x the vehicle's {spec.nominal:.4g}")
        far = []
        g = f if final is None else final
        for i, spec in enumerate(st.calib):
            if g.fixed[i] or spec.nominal == 0 or g.names[i] != spec.name:
                continue
            ratio = (spec.nominal + g.params[i]) / spec.nominal
            se = float(g.bse[i]) if np.isfinite(g.bse[i]) else 0.0
            r = self.s.recalibration_note_ratio
            if not (1 / r <= ratio <= r) and abs(g.params[i]) > 4.0 * se:
                far.append({"name": spec.name, "ratio": round(float(ratio), 3),
                            "sigma_ratio": round(se / abs(spec.nominal), 4)})
        return {"implausible": bad, "far": far,
                "message": ("fit implausible for this vehicle (" + "; ".join(bad) + "): the recording "
                            "may be of another vehicle than the one given") if bad else ""}

    def bias_beside_torque(self, terms: list[Term], final: FitResult) -> FitResult:
        """The fit the gyro bias is reported from: the final model with an unknown constant
        body-fixed roll/pitch torque beside the bias (a consider parameter, free).

        At constant spin a roll/pitch gyro bias b enters the dynamics as a body-fixed torque
        (b x I w + w x I b, ~ b omega_z (I_xx - I_zz)), the signature of a CoM offset, and in
        the attitude kinematics it draws the circle of radius |b| / omega_z that the mocap's
        misalignment also draws. A body torque the model does not carry is then read as bias:
        on null hovers with CoM offsets of a few 1e-5 m (within spec, below the CoM offset's
        detection limit) the roll/pitch bias came out 3-10 of its standard errors off. With
        the torque free, the bias keeps only what the data separate from it (the kinematics
        where the spin rate varies, else the spec prior), and its standard error says so. A
        model that names a body-fixed torque already has it free."""
        if GYRO_BIAS[0] not in final.names or any(t.cand.family == "body_fixed_torque" for t in terms):
            return final
        st = self.setup
        tq = np.zeros((st.n, 6, 2))
        tq[:, 3, 0] = 1.0
        tq[:, 4, 1] = 1.0
        pr, fixed = self.problem(terms)
        pr2 = pr.with_columns(None, st.observe(tq), list(BODY_TORQUE_NUISANCE))
        fx2 = np.concatenate([fixed, np.zeros(2, dtype=bool)])
        w2 = whiten_problem(pr2, self.noise)
        f2 = solve(w2, pr2.names, fixed=fx2, prior=pr2.prior)
        return self.jackknife(f2, w2, pr2, fx2)

    def imu_report(self, f: FitResult) -> dict:
        if GYRO_BIAS[0] not in f.names:
            return {"gyro_bias_rad_s": None, "named": []}
        st = self.setup
        idx = [f.names.index(n) for n in GYRO_BIAS]
        est = f.params[idx]
        se = f.bse[idx]
        spec = st.vehicle.sensors.gyro_bias_sigma_rad_s
        flag = (np.abs(est) > self.s.imu_bias_sigmas * spec) & (np.abs(est) > 4 * se)
        if not self.bias_beyond_spec:
            flag &= False
        return {"gyro_bias_rad_s": {"estimate": est.tolist(), "se": se.tolist(), "spec_sigma": spec,
                                    "axes_named": flag.tolist()}, "named": ["gyro_bias"] if np.any(flag) else []}

    def fit_improvement(self, final_w: Whitened) -> dict:
        """Held-out whitened chi^2 per channel, recalibrated model vs final (two-fold)."""
        out: dict = {}
        if not self.terms:
            return out
        pr_b, fx_b = self.problem([])
        pr_f, fx_f = self.problem(self.terms)
        w_b = whiten_problem(pr_b, self.noise)
        w_f = whiten_problem(pr_f, self.noise)
        blk = block_rows(w_f, self.block, {c: self.noise[c].order for c in pr_f.channels})
        tot = {c: [0.0, 0.0] for c in pr_f.channels}
        for fold in (0, 1):
            train = (blk >= 0) & (blk % 2 == fold)
            test = (blk >= 0) & (blk % 2 != fold)
            if not np.any(train) or not np.any(test):
                continue
            f0 = solve(w_b, pr_b.names, rows=train, fixed=fx_b, prior=pr_b.prior)
            f1 = solve(w_f, pr_f.names, rows=train, fixed=fx_f, prior=pr_f.prior)
            _c0, ch0 = chi2_of(w_b, f0.params, test)
            _c1, ch1 = chi2_of(w_f, f1.params, test)
            for c in pr_f.channels:
                tot[c][0] += ch0.get(c, 0.0)
                tot[c][1] += ch1.get(c, 0.0)
        for c, (a0, b0) in tot.items():
            if a0 > 0:
                out[CHANNELS[c]] = {"heldout_chi2_recalibrated": round(a0, 1), "heldout_chi2_final": round(b0, 1),
                                    "gain": round(1.0 - b0 / a0, 4)}
        return out

    # ------------------------------------------------------------------ unexplained
    def variables(self) -> dict[str, np.ndarray]:
        st = self.setup
        f = st.flight
        v = st.vehicle
        out = {"altitude": f.position[:, 2], "vel_z": f.velocity[:, 2],
               "horizontal_speed": np.linalg.norm(f.velocity[:, 0:2], axis=1), "time": f.t}
        if np.isfinite(f.rates[:, 2]).all():
            out["omega_z"] = f.rates[:, 2]
        if np.isfinite(f.rates[:, 0:2]).all():
            out["tilt_rate"] = np.linalg.norm(f.rates[:, 0:2], axis=1)
        mi = [v.actuator_names.index(m.actuator) for m in v.motors]
        out["throttle"] = st.u[:, mi].mean(axis=1)
        if v.flaps:
            fi = [v.actuator_names.index(fl.actuator) for fl in v.flaps]
            out["flap_collective"] = st.u[:, fi].mean(axis=1)
            if len(fi) == 2:
                out["flap_deflection"] = np.abs(st.u[:, fi[1]] - st.u[:, fi[0]]) / 2 + np.abs(st.u[:, fi].mean(axis=1))
        if f.battery_v is not None:
            out["battery_voltage"] = f.battery_v
        return out

    def command_nonlinearity(self) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """Columns of a flap's static nonlinearity (odd powers of each flap's deflection times
        (omega_z / omega_z target)^2), and the same deflections taken linearly, which it is tested
        beyond. Empty without flaps or a spin rate (cruise: the flaps are elevons at the airspeed's
        dynamic pressure, not tested here)."""
        st = self.setup
        v = st.vehicle
        f = st.flight
        if st.regime != "HOVER" or not v.flaps or not np.isfinite(f.rates[:, 2]).all():
            return [], []
        w0 = max(abs(float(np.median(f.rates[st.mask, 2]))), 1.0) if np.any(st.mask) else 1.0
        q = (f.rates[:, 2] / w0) ** 2
        nonlin, lin = [], []
        for fl in v.flaps:
            d = st.u[:, v.actuator_names.index(fl.actuator)]
            scale = max(float(np.std(d[st.mask])), 1e-9) if np.any(st.mask) else 1.0
            z = d / scale
            nonlin.append(q * z ** 3)
            lin += [q * z, z]
        return nonlin, lin

    def unexplained(self, final: FitResult, w: Whitened, pr: Problem) -> list[dict]:
        st = self.setup
        out = []
        t = st.flight.t
        m = pr.mask
        tm = t[m]
        span = float(tm.max() - tm.min()) if tm.size else 0.0
        kdct = max(1, int(span / self.s.unexplained_period_s))
        basis = [np.cos(np.pi * (j + 1) * (t - tm.min()) / max(span, 1e-6)) for j in range(kdct)]
        # once- and twice-per-revolution structure of a spinning craft
        h = self.revolution_harmonics()
        harm = [] if h is None else list(h.T)
        # a static nonlinearity of a flap (a flap whose lift saturates with deflection): the odd
        # powers of each flap's deflection, at the dynamic pressure of its spin (omega_z^2), tested
        # beyond the same deflections taken linearly (a changed effectiveness, and the closed
        # loop's feedback of the gyro noise into the command, are linear in it)
        nonlin, lin = self.command_nonlinearity()
        res = pr.target - np.einsum("nck,k->nc", pr.columns, final.params)
        variables = self.variables()
        k1 = max(3, int(round(1.0 / st.flight.dt)))
        from .flight import smooth as _smooth

        for c in pr.channels:
            found = []
            for label, funcs in (("slow", basis), ("once per revolution", harm), ("nonlinear in the flap deflection",
                                                                                   nonlin)):
                if not funcs:
                    continue
                x = np.column_stack(funcs)
                given = np.column_stack(lin) if label.startswith("nonlinear") else np.zeros((x.shape[0], 0))
                # the harmonics are tested under a noise model fitted with them taken out: an AR
                # model fitted with a once-per-revolution sinusoid in the data models it as a
                # resonance and whitens it away (a world-fixed torque of 6x its detection limit
                # was not located that way). The slow basis keeps the recalibrated model's noise
                # model: the torque channels of null hovers have slow noise of their own (their
                # autocorrelation stays positive over ~0.25 s), which a noise model fitted with
                # the slow basis taken out would miss (seed 3: "unexplained" at LR 62 vs 34)
                noise = self.noise[c]
                if label != "slow":
                    xg = np.column_stack([x, given, np.ones(x.shape[0])])
                    coef, *_ = np.linalg.lstsq(xg[m], res[m, c], rcond=None)
                    clean = res[:, c] - xg @ coef
                    noise = ArNoise.fit(clean, m, self.s.ar_order_max)
                both = np.concatenate([x, given, res[:, c:c + 1]], axis=1)
                rows, _idx = noise.whiten(both, m)
                if rows.shape[0] < 10 * (x.shape[1] + given.shape[1]):
                    continue
                a, g_, b = rows[:, :x.shape[1]], rows[:, x.shape[1]:-1], rows[:, -1]
                if g_.shape[1]:
                    # beyond the given columns: project them off first
                    qg, _r = np.linalg.qr(g_)
                    a = a - qg @ (qg.T @ a)
                    b = b - qg @ (qg.T @ b)
                sol, *_ = np.linalg.lstsq(a, b, rcond=None)
                lr = float(b @ b - (b - a @ sol) @ (b - a @ sol))
                bar = float(chi2_dist.isf(self.s.alpha_unexplained, x.shape[1]))
                if lr > bar:
                    found.append((label, lr, bar))
            if not found:
                continue
            slow = _smooth(np.where(m, res[:, c], 0.0)[:, None], np.ones(k1) / k1)[:, 0]
            ranked = sorted(((eta2(val[m], slow[m]), nm) for nm, val in variables.items()), reverse=True)
            top = [(e, nm) for e, nm in ranked if e >= 0.3][:4]
            entry: dict[str, Any] = {"channel": CHANNELS[c], "structure": [{"kind": k, "lr": round(lr, 1),
                                                                             "bar": round(bar, 1)} for k, lr, bar in found],
                                     "correlates_with": [{"variable": nm, "eta2": round(float(e), 3)} for e, nm in top]}
            if any(k == "once per revolution" for k, _l, _b in found):
                entry["correlates_with"].insert(0, {"variable": "heading (once per revolution)", "eta2": None})
            if any(k.startswith("nonlinear") for k, _l, _b in found):
                entry["correlates_with"].insert(0, {"variable": "flap deflection (cubed, beyond linear)", "eta2": None})
            if top:
                lead = top[0][1]
                together = [(nm, float(np.corrcoef(variables[lead][m], variables[nm][m])[0, 1])) for _e, nm in top[1:]
                            if np.std(variables[nm][m]) > 0 and np.std(variables[lead][m]) > 0]
                together = [(nm, r) for nm, r in together if abs(r) > 0.9]
                if together:
                    entry["collinear"] = [{"variable": nm, "r_with_" + lead: round(r, 3)} for nm, r in together]
            out.append(entry)
        return out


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
