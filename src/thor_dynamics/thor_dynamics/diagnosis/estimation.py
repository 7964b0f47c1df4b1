"""Stage 3: estimation. Generalised least squares on the equation error, with the noise
whitened by an autoregressive model, Fisher information and Cramér-Rao bounds.

The equation error of every wrench channel c is linear in the parameters that are fitted
(recalibrated model parameters, candidate terms, nuisance gyro biases):

    r_c(t) = y_c(t) - f_c(t) = sum_k X_ck(t) theta_k + e_c(t)

where y is the wrench the measured motion needs, f the model's wrench at the measured state
and X the columns (both smoothed by the same kernel, :mod:`.flight`). The noise e_c is
strongly coloured: the smoothed second derivative of the position noise has almost no power
at low frequency, the smoothed derivative of the gyro noise likewise, and the closed loop
adds slow structure of its own. Ordinary least squares is unbiased on such noise but its
standard errors are wrong by large factors both ways (measured on null hovers, docs:
the spread of a fitted constant force over 12 seeds is 0.012 in weighted units, against
0.021 predicted by white noise and 0.089 by an effective-sample-size correction).

So each channel's noise is modelled as AR(p) (order by AIC, Yule-Walker through the
Levinson recursion) and the problem is whitened with it (Cochrane-Orcutt / GLS): after
the whitening filter a_c(L) the innovations are white with variance s_c^2, and

    theta_hat = (X_w' X_w)^-1 X_w' r_w,   cov = (X_w' X_w)^-1,   chi^2 = |r_w - X_w theta|^2

in units of s_c. These covariances are the Cramér-Rao bounds of the linear-Gaussian model,
the chi^2 differences are likelihood-ratio statistics (chi^2_k under the null), and the
whitened held-out residuals score a fit out of sample. The filter runs along each run of
valid samples and its first p outputs are dropped.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from scipy.signal import lfilter


# ----------------------------------------------------------------------------- noise model

def levinson(acf: np.ndarray, pmax: int) -> list[tuple[np.ndarray, float]]:
    """AR coefficients and innovation variances of orders 1..pmax from an autocovariance.

    Returns ``[(a_1..a_p, sigma2_p) for p in 1..pmax]`` with x_t = sum a_k x_{t-k} + e_t.
    """
    out = []
    a = np.zeros(0)
    e = float(acf[0])
    for p in range(1, pmax + 1):
        if e <= 0:
            break
        k = (acf[p] - np.dot(a, acf[1:p][::-1])) / e
        a = np.concatenate([a - k * a[::-1], [k]])
        e = e * (1.0 - k * k)
        out.append((a.copy(), float(e)))
    return out


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[i0, i1) of the runs where ``mask`` is true."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def _detrend(x: np.ndarray, structure: np.ndarray | None = None) -> np.ndarray:
    """``x`` minus its least-squares line (and its least-squares fit on the columns of
    ``structure``, (n, m), when given)."""
    if x.size < 3:
        return x - x.mean()
    s = np.arange(x.size, dtype=float)
    s -= s.mean()
    if structure is None or structure.shape[1] == 0 or x.size <= 3 * (structure.shape[1] + 2):
        return x - x.mean() - s * float(s @ x) / float(s @ s)
    g = np.column_stack([np.ones(x.size), s, structure])
    coef, *_ = np.linalg.lstsq(g, x, rcond=None)
    return x - g @ coef


@dataclass(frozen=True)
class ArNoise:
    """Whitening filter of one channel: e_t = x_t - sum_k a_k x_{t-k}, innovation sd ``sigma``."""

    a: np.ndarray
    sigma: float

    @property
    def order(self) -> int:
        return int(self.a.size)

    @classmethod
    def fit(cls, residual: np.ndarray, mask: np.ndarray, pmax: int = 60,
            structure: np.ndarray | None = None) -> "ArNoise":
        """AR(p) of ``residual`` (N,) on its valid runs, p <= ``pmax`` by AIC.

        Each run's mean and linear trend are removed first: a drift is not noise. A lag window
        of 60 samples cannot resolve frequencies below ~1/(60 dt) anyway, and a trend left in
        adds a near-constant to every lag of the autocovariance, which the AR fit turns into
        a low-frequency level: a thrust fade of 0.2 % over a lift test raised the spin
        channel's level 10x and its own standard error with it (tuning seed 101).

        ``structure`` (N, m): further deterministic functions removed from each run with the
        mean and the trend (a spinning craft's once- and twice-per-revolution sinusoids: an AR
        model fitted with a steady sinusoid in the data models it as a resonance at its
        frequency and whitens away every term that has it)."""
        st = None if structure is None else np.asarray(structure, dtype=float).reshape(residual.shape[0], -1)
        rr = [_detrend(residual[a:b], None if st is None else st[a:b]) for a, b in runs(mask) if b - a > 3 * pmax]
        if not rr:
            rr = [_detrend(residual[mask], None if st is None else st[mask])]
        n = sum(r.size for r in rr)
        pmax = max(1, min(pmax, n // 10))
        acf = np.zeros(pmax + 1)
        for r in rr:
            m = r.size
            for k in range(pmax + 1):
                if k < m:
                    acf[k] += float(np.dot(r[: m - k], r[k:]))
        acf /= n
        if acf[0] <= 0:
            return cls(np.zeros(0), 1.0)
        best = (n * math.log(acf[0]), np.zeros(0), float(acf[0]))
        for a, s2 in levinson(acf, pmax):
            aic = n * math.log(max(s2, 1e-300)) + 2 * a.size
            if aic < best[0]:
                best = (aic, a, s2)
        return cls(best[1], math.sqrt(best[2]))

    def whiten(self, x: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Whitened rows of ``x`` (N, ...) along the runs of ``mask``, divided by ``sigma``;
        returns (rows (M, ...), sample index of each row (M,))."""
        p = self.order
        coef = np.concatenate([[1.0], -self.a])
        out, idx = [], []
        for a, b in runs(mask):
            if b - a <= p:
                continue
            seg = lfilter(coef, [1.0], x[a:b], axis=0)[p:]
            out.append(seg / self.sigma)
            idx.append(np.arange(a + p, b))
        if not out:
            return np.zeros((0,) + x.shape[1:]), np.zeros(0, dtype=int)
        return np.concatenate(out, axis=0), np.concatenate(idx)


# ----------------------------------------------------------------------------- the problem

@dataclass
class Problem:
    """An equation-error problem in observation space.

    ``target`` (N, C): measured minus the model's fixed part, per channel; ``columns``
    (N, C, K); ``names`` (K); ``channels``: the channel indices in use (assessable and
    wanted); ``mask`` (N,): valid samples. ``extra_rows``: further whitened rows
    (M, K + 1: columns then target), e.g. the attitude kinematics of the gyro bias, already
    in units of their noise. ``prior``: (index, mean, sd) Gaussian priors on parameters.
    """

    target: np.ndarray
    columns: np.ndarray
    names: list[str]
    channels: list[int]
    mask: np.ndarray
    extra_rows: np.ndarray | None = None
    prior: list[tuple[int, float, float]] = field(default_factory=list)
    #: Grid sample of each extra row (for the held-out blocks), (M,).
    extra_sample: np.ndarray | None = None

    @property
    def k(self) -> int:
        return len(self.names)

    def with_columns(self, offset: np.ndarray | None, cols: np.ndarray, names: Sequence[str]) -> "Problem":
        """This problem plus candidate columns (N, C, k) and an offset (N, C) moved to the target."""
        tgt = self.target if offset is None else self.target - offset
        ex = self.extra_rows
        if ex is not None and cols.shape[2]:
            ex = np.concatenate([ex[:, :-1], np.zeros((ex.shape[0], cols.shape[2])), ex[:, -1:]], axis=1)
        return Problem(tgt, np.concatenate([self.columns, cols], axis=2), list(self.names) + list(names),
                       list(self.channels), self.mask, ex, list(self.prior), self.extra_sample)


@dataclass
class Whitened:
    """The whitened rows of a problem under one noise model (built once per problem)."""

    x: np.ndarray          # (M, K)
    y: np.ndarray          # (M,)
    channel: np.ndarray    # (M,) channel of each row (-1: extra rows)
    sample: np.ndarray     # (M,) grid sample of each row (-1: extra rows)


def whiten_problem(pr: Problem, noise: dict[int, ArNoise]) -> Whitened:
    xs, ys, ch, sm = [], [], [], []
    for c in pr.channels:
        both = np.concatenate([pr.columns[:, c, :], pr.target[:, c:c + 1]], axis=1)
        rows, idx = noise[c].whiten(both, pr.mask)
        xs.append(rows[:, :-1])
        ys.append(rows[:, -1])
        ch.append(np.full(idx.size, c))
        sm.append(idx)
    if pr.extra_rows is not None and pr.extra_rows.size:
        xs.append(pr.extra_rows[:, :-1])
        ys.append(pr.extra_rows[:, -1])
        ch.append(np.full(pr.extra_rows.shape[0], -1))
        sm.append(np.full(pr.extra_rows.shape[0], -1) if pr.extra_sample is None else pr.extra_sample)
    return Whitened(np.concatenate(xs, axis=0), np.concatenate(ys), np.concatenate(ch), np.concatenate(sm))


@dataclass
class FitResult:
    """Estimates with their Cramér-Rao standard errors (statsmodels-like: params, bse)."""

    names: list[str]
    params: np.ndarray
    bse: np.ndarray
    cov: np.ndarray
    chi2: float
    n_rows: int
    fixed: np.ndarray            # (K,) bool: held at its prior/linearisation value, not fitted
    residual_rows: np.ndarray    # whitened residual of every row used
    chi2_channel: dict[int, float] = field(default_factory=dict)

    def value(self, name: str) -> float:
        return float(self.params[self.names.index(name)])

    def se(self, name: str) -> float:
        return float(self.bse[self.names.index(name)])

    def summary(self) -> str:
        lines = [f"{'parameter':<40} {'estimate':>12} {'std err':>12}", "-" * 66]
        for n, v, s, f in zip(self.names, self.params, self.bse, self.fixed):
            lines.append(f"{n:<40} {v:>12.5g} {('fixed' if f else f'{s:.3g}'):>12}")
        lines.append(f"chi^2 = {self.chi2:.1f} on {self.n_rows} whitened rows")
        return "\n".join(lines)


def solve(w: Whitened, names: list[str], rows: np.ndarray | None = None, fixed: np.ndarray | None = None,
          prior: Sequence[tuple[int, float, float]] = ()) -> FitResult:
    """Least squares on the whitened rows ``rows`` (bool (M,), default all), parameters in
    ``fixed`` held at 0 (their linearisation value), with Gaussian priors."""
    k = len(names)
    sel = np.ones(w.y.size, dtype=bool) if rows is None else rows
    x, y = w.x[sel], w.y[sel]
    fixed = np.zeros(k, dtype=bool) if fixed is None else fixed.copy()
    use = ~fixed
    a = x[:, use]
    b = y
    pr_rows, pr_b = [], []
    for j, mean, sd in prior:
        if use[j]:
            row = np.zeros(k)
            row[j] = 1.0 / sd
            pr_rows.append(row[use])
            pr_b.append(mean / sd)
    if pr_rows:
        a = np.vstack([a, np.array(pr_rows)])
        b = np.concatenate([b, pr_b])
    params = np.zeros(k)
    cov = np.full((k, k), np.nan)
    bse = np.full(k, np.nan)
    if a.shape[1]:
        scale = np.linalg.norm(a, axis=0)
        scale[scale == 0] = 1.0
        an = a / scale
        sol, *_ = np.linalg.lstsq(an, b, rcond=None)
        params[use] = sol / scale
        try:
            ci = np.linalg.inv(an.T @ an) / np.outer(scale, scale)
        except np.linalg.LinAlgError:
            ci = np.linalg.pinv(an.T @ an) / np.outer(scale, scale)
        cu = np.zeros((k, k))
        cu[np.ix_(use, use)] = ci
        cov = np.where(np.outer(use, use), cu, np.nan)
        bse[use] = np.sqrt(np.maximum(np.diag(ci), 0.0))
    res = y - x @ params
    chi2 = float(res @ res)
    for j, mean, sd in prior:
        if use[j]:
            chi2 += ((params[j] - mean) / sd) ** 2
    chans = {int(c): float(np.sum(res[w.channel[sel] == c] ** 2)) for c in np.unique(w.channel[sel])}
    return FitResult(list(names), params, bse, cov, chi2, int(y.size), fixed, res, chans)


def chi2_of(w: Whitened, params: np.ndarray, rows: np.ndarray) -> tuple[float, dict[int, float]]:
    """chi^2 of given parameters on some rows, total and per channel."""
    res = w.y[rows] - w.x[rows] @ params
    ch = w.channel[rows]
    return float(res @ res), {int(c): float(np.sum(res[ch == c] ** 2)) for c in np.unique(ch)}


def marginal_se(w: Whitened, fixed: np.ndarray, prior: Sequence[tuple[int, float, float]] = ()) -> np.ndarray:
    """Cramér-Rao standard error of each free parameter given all the others free (K,)."""
    k = w.x.shape[1]
    use = ~fixed
    info = w.x[:, use].T @ w.x[:, use]
    for j, _m, sd in prior:
        if use[j]:
            jj = int(np.sum(use[:j]))
            info[jj, jj] += 1.0 / sd**2
    out = np.full(k, np.nan)
    try:
        out[use] = np.sqrt(np.maximum(np.diag(np.linalg.inv(info)), 0.0))
    except np.linalg.LinAlgError:
        out[use] = np.inf
    return out


def identifiable(w: Whitened, names: Sequence[str], bounds: np.ndarray, base_fixed: np.ndarray,
                 order: Sequence[int], prior: Sequence[tuple[int, float, float]] = (), z: float = 7.8) -> np.ndarray:
    """Which parameters the flight carries information about, adding them in ``order``:
    a parameter is kept free when, with the ones kept before it, its Cramér-Rao bound is
    below its physical bound (``bounds``: the largest plausible size of the parameter or of
    its change) divided by ``z``: at half its largest plausible size it would stand 3.9
    standard errors out, as far as a term must to be named (3.9^2 = 15.1, the naming bar of one
    parameter at alpha = 1e-4). Otherwise it is fixed (at 0, its linearisation value). (At the
    full bound, z = 3.9, a vertical force at constant spin, nearly the k_wl column, stayed
    "identifiable" at a standard error of a quarter of its bound and a few tenths of a mN m of
    systematic error named it on three null hovers of the tuning seeds.)
    Returns ``fixed``."""
    # start from the base with every parameter of ``order`` fixed, then free them one by one
    fixed_now = base_fixed.copy()
    for j in order:
        fixed_now[j] = True
    for j in order:
        cand = fixed_now.copy()
        cand[j] = False
        se = marginal_se(w, cand, prior)[j]
        if np.isfinite(se) and z * se < bounds[j]:
            fixed_now = cand
    # a parameter freed later can take the information of one freed before: drop, one at a
    # time, the one furthest from its bound until every kept one is identifiable with the others
    while True:
        se = marginal_se(w, fixed_now, prior)
        ratios = [(z * se[j] / bounds[j], j) for j in order if not fixed_now[j]]
        bad = [(r, j) for r, j in ratios if not (np.isfinite(r) and r < 1.0)]
        if not bad:
            return fixed_now
        fixed_now[max(bad)[1]] = True


# ----------------------------------------------------------------------------- held out

def block_rows(w: Whitened, block: np.ndarray, noise_order: dict[int, int], clean: bool = True) -> np.ndarray:
    """Block of each whitened row (extra rows by their sample; -1 without one), and, with
    ``clean``, -2 for rows whose whitening filter reaches into another block."""
    out = np.full(w.y.size, -1, dtype=int)
    m = w.sample >= 0
    out[m] = block[w.sample[m]]
    if clean:
        for c, p in noise_order.items():
            rows = np.flatnonzero(w.channel == c)
            if rows.size == 0 or p == 0:
                continue
            s = w.sample[rows]
            first = block[np.maximum(s - p, 0)]
            out[rows[first != block[s]]] = -2
    return out


# ----------------------------------------------------------------------------- fast tests

class Basis:
    """The fitted model on some whitened rows, as a QR factorisation: testing a candidate's
    columns on top of it costs a projection, not a refit.

    With Q R = [X_free; prior rows] (the model's free columns and its Gaussian priors as
    pseudo-rows), the residual r = y - X theta_hat, and a candidate's whitened columns C on
    the same rows (zeros on the prior rows), C_perp = C - Q Q' C, and

        LR = r' C_perp (C_perp' C_perp)^-1 C_perp' r,     beta = (C_perp' C_perp)^-1 C_perp' r,
        cov(beta) = (C_perp' C_perp)^-1

    exactly as refitting the model with C would give (Frisch-Waugh-Lovell).
    """

    def __init__(self, w: Whitened, fixed: np.ndarray, prior: Sequence[tuple[int, float, float]] = (),
                 rows: np.ndarray | None = None) -> None:
        self.rows = np.ones(w.y.size, dtype=bool) if rows is None else rows
        use = ~fixed
        x = w.x[self.rows][:, use]
        y = w.y[self.rows]
        px, py = [], []
        k = w.x.shape[1]
        for j, mean, sd in prior:
            if use[j]:
                row = np.zeros(k)
                row[j] = 1.0 / sd
                px.append(row[use])
                py.append(mean / sd)
        self.n_prior = len(px)
        if px:
            x = np.vstack([x, np.array(px)])
            y = np.concatenate([y, py])
        self.scale = np.linalg.norm(x, axis=0)
        self.scale[self.scale == 0] = 1.0
        if x.shape[1]:
            self.q, self.r = np.linalg.qr(x / self.scale)
            keep = np.abs(np.diag(self.r)) > 1e-10 * max(float(np.max(np.abs(np.diag(self.r)))), 1e-300)
            self.q, self.r = self.q[:, keep], self.r[keep][:, keep]
            self._keep = keep
        else:
            self.q = np.zeros((y.size, 0))
            self.r = np.zeros((0, 0))
            self._keep = np.zeros(0, dtype=bool)
        self.resid = y - self.q @ (self.q.T @ y)
        self.chi2 = float(self.resid @ self.resid)
        self.use = use
        self._x = x
        self._y = y

    def _pad(self, c: np.ndarray) -> np.ndarray:
        """Candidate columns on the basis' rows (M_rows, k), with zeros on the prior rows."""
        return np.vstack([c, np.zeros((self.n_prior, c.shape[1]))]) if self.n_prior else c

    def perp(self, c_rows: np.ndarray) -> np.ndarray:
        c = self._pad(c_rows)
        return c - self.q @ (self.q.T @ c)

    def test(self, c_rows: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """(LR, beta, cov(beta)) of columns ``c_rows`` (rows of this basis, k columns)."""
        cp = self.perp(c_rows)
        g = cp.T @ cp
        try:
            gi = np.linalg.inv(g)
        except np.linalg.LinAlgError:
            gi = np.linalg.pinv(g)
        b = gi @ (cp.T @ self.resid)
        return float(b @ (cp.T @ self.resid)), b, gi

    def coefficients(self, c_rows: np.ndarray) -> np.ndarray:
        """The model's free parameters (scaled space) that best reproduce ``c_rows``."""
        c = self._pad(c_rows)
        return np.linalg.solve(self.r, self.q.T @ c) if self.r.size else np.zeros((0, c.shape[1]))

    def _xs(self, w: Whitened, rows: np.ndarray) -> np.ndarray:
        return (w.x[rows][:, self.use] / self.scale)[:, self._keep]

    def theta(self) -> np.ndarray:
        """Fitted free parameters (scaled space, kept columns)."""
        return np.linalg.solve(self.r, self.q.T @ self._y) if self.r.size else np.zeros(0)

    def residual_on(self, w: Whitened, rows: np.ndarray, c_fit: np.ndarray | None = None,
                    c_on: np.ndarray | None = None) -> np.ndarray:
        """Whitened residuals on ``rows`` (e.g. held out) of this basis' fit, or of its fit with
        candidate columns (``c_fit`` on the basis' rows, ``c_on`` on ``rows``)."""
        th = self.theta()
        res = w.y[rows] - self._xs(w, rows) @ th
        if c_fit is not None and c_on is not None:
            _lr, beta, _cov = self.test(c_fit)
            g = self.coefficients(c_fit)
            res = res - (c_on - self._xs(w, rows) @ g) @ beta
        return res
