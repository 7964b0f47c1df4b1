"""FT-b lookup tables: ``w_i,des = F_i(t, yaw_init)`` and ``t_f(yaw_init)`` (Sec. 3.3.2, Figs. 18-19).

Built from optimal trajectories (:mod:`.optimize`) solved for yaws in [0, pi]; the
trajectories for [-pi, 0) come from the mirror symmetry (:func:`.optimize.mirror`). The
rate tables are a Delaunay triangulation of the points (t, yaw_init) of all trajectories
with linear barycentric interpolation (scipy ``LinearNDInterpolator``); t_f(yaw_init) is a
1-D linear interpolation.

``yaw_init`` is the initial heading minus the target heading in the paper's convention
(0 north, clockwise positive), wrapped to [-pi, pi]. Rates are body-frame, rad/s.

Time is clamped to [0, t_f(yaw_init)]: the convex hull of the points reaches beyond
t_f(yaw_init) between two solved yaws of different length, and there the interpolator
returns plausible but wrong rates. Clamped queries are always inside the hull (the
interpolated t_f lies on the chords between neighbouring columns).

File format (version :data:`FORMAT_VERSION`): ``<stem>.npz`` (arrays) and
``<stem>.json`` (metadata: format version, vehicle name and ``p.digest()``, solver and
bound settings, the grid, per-yaw solver status, the npz's sha256). :meth:`FtTable.load`
refuses a missing, corrupt, foreign-version or stale (vehicle digest changed) table with
:class:`TableError`.
"""
from __future__ import annotations

import hashlib
import io
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
from scipy.interpolate import LinearNDInterpolator
from scipy.spatial import Delaunay

from thor_dynamics.params import VehicleParams

from .attitude import quat_mul
from .authority import rate_bounds
from .optimize import FtbSolution, SolverSettings, final_attitude, initial_attitude, mirror, solve_ftb

FORMAT_VERSION = 1
#: Inset (s, rad) that keeps clamped queries strictly inside the triangulation.
_INSET = 1e-9
DATA_DIR = Path(__file__).resolve().parent / "data"


def default_table_path(vehicle: str = "mini") -> Path:
    """Shipped table of a vehicle (``data/ft_table_<vehicle>.npz``)."""
    return DATA_DIR / f"ft_table_{vehicle}.npz"


class TableError(RuntimeError):
    """A table is missing, corrupt, of another format version, or stale."""


class BuildError(RuntimeError):
    """Some solves did not converge; their yaws are in :attr:`failed_yaws_rad`."""

    def __init__(self, message: str, failed_yaws_rad: list[float]) -> None:
        super().__init__(message)
        self.failed_yaws_rad = failed_yaws_rad


def _paths(path: str | Path) -> tuple[Path, Path]:
    p = Path(path)
    stem = p.with_suffix("") if p.suffix in (".npz", ".json") else p
    return stem.with_suffix(".npz"), stem.with_suffix(".json")


@dataclass(frozen=True)
class BuildReport:
    """What a build did: timings (s) and per-yaw solver results."""

    build_time_s: float
    solve_times_s: tuple[float, ...]
    iterations: tuple[int, ...]
    statuses: tuple[str, ...]


class FtTable:
    """Interpolating FT-b tables.

    Parameters
    ----------
    yaw_rad : ndarray (n,)
        Tabulated yaw_init values, sorted, covering [-pi, pi], rad.
    t_s : ndarray (n, N+1)
        Node times per yaw, s (row j from 0 to t_f[j]).
    omega_rad_s : ndarray (n, N+1, 3)
        Body rates at the nodes, rad/s.
    q_wxyz : ndarray (n, N+1, 4)
        Optimal attitudes at the nodes, target frame (for plots and checks).
    meta : dict
        Metadata (see module docstring).
    """

    def __init__(self, yaw_rad: np.ndarray, t_s: np.ndarray, omega_rad_s: np.ndarray, q_wxyz: np.ndarray,
                 meta: dict) -> None:
        self.yaw_rad = np.asarray(yaw_rad, dtype=float)
        self.t_s = np.asarray(t_s, dtype=float)
        self.omega_rad_s = np.asarray(omega_rad_s, dtype=float)
        self.q_wxyz = np.asarray(q_wxyz, dtype=float)
        self.meta = meta
        _validate(self.yaw_rad, self.t_s, self.omega_rad_s, self.q_wxyz)
        self.t_f_s = self.t_s[:, -1].copy()
        pts = np.column_stack([self.t_s.ravel(), np.repeat(self.yaw_rad, self.t_s.shape[1])])
        # Delaunay in coordinates scaled to comparable ranges (times ~1-2 s, yaws +-pi).
        self._scale = np.array([1.0 / max(float(self.t_f_s.max()), 1e-9), 1.0 / math.pi])
        self.triangulation = Delaunay(pts * self._scale)
        _preset_barycentric_transforms(self.triangulation)
        self._interp = LinearNDInterpolator(self.triangulation, self.omega_rad_s.reshape(-1, 3))

    # ------------------------------------------------------------------ lookup
    def t_f(self, yaw_init_rad: float | np.ndarray) -> np.ndarray | float:
        """Length of the FT-b trajectory, s, for ``yaw_init`` (wrapped to [-pi, pi]); linear interpolation."""
        y = _wrap_array(yaw_init_rad)
        out = np.interp(y, self.yaw_rad, self.t_f_s)
        return float(out) if np.ndim(out) == 0 else out

    def rates(self, t_s: float | np.ndarray, yaw_init_rad: float | np.ndarray) -> np.ndarray:
        """Body-rate setpoint F_i(t, yaw_init), rad/s, shape (..., 3).

        ``t_s`` is time since the start of FT-b, clamped to [0, t_f(yaw_init)]; ``yaw_init``
        is wrapped to [-pi, pi]. Inputs broadcast.
        """
        t, y = np.broadcast_arrays(np.asarray(t_s, dtype=float), _wrap_array(yaw_init_rad))
        # A query exactly on the hull's boundary sends qhull's point location to its brute-force
        # search (~100x slower): keep it inside by an inset far below any physical resolution.
        y = np.clip(y, -math.pi + _INSET, math.pi - _INSET)
        tc = np.clip(t, _INSET, np.interp(y, self.yaw_rad, self.t_f_s) - _INSET)
        return self._raw(tc, y)

    def _raw(self, t: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The interpolator without the clamp (NaN outside the hull); for the edge test."""
        pts = np.column_stack([np.ravel(t), np.ravel(y)]) * self._scale
        return self._interp(pts).reshape(np.shape(t) + (3,))

    # ------------------------------------------------------------------ checks
    def replay(self, yaw_init_rad: float | np.ndarray, n_steps: int = 500,
               q0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Integrate the interpolated rates (RK4, ``n_steps`` over [0, t_f]) from q_0; vectorised over yaws.

        Parameters
        ----------
        yaw_init_rad : float or ndarray (k,)
        n_steps : int
            RK4 steps per trajectory (step t_f / n_steps; the rates are sampled at the stages).
        q0 : ndarray (4,) or (k, 4), optional
            Start attitudes; default the target-frame q_0 of the optimisation.

        Returns
        -------
        t : ndarray (k, n_steps+1)
            Times, s.
        q : ndarray (k, n_steps+1, 4)
            Attitudes (w, x, y, z) in the frame of ``q0``. For a scalar yaw the leading axis is dropped.
        """
        scalar = np.ndim(yaw_init_rad) == 0
        y = np.atleast_1d(_wrap_array(yaw_init_rad))
        tf = np.interp(y, self.yaw_rad, self.t_f_s)
        tt = tf[:, None] * np.linspace(0.0, 1.0, 2 * n_steps + 1)[None, :]
        w = self.rates(tt, np.broadcast_to(y[:, None], tt.shape))
        q = np.empty((len(y), n_steps + 1, 4))
        if q0 is None:
            q[:, 0] = np.array([initial_attitude(float(v)) for v in y])
        else:
            q[:, 0] = np.broadcast_to(np.asarray(q0, dtype=float), (len(y), 4))
        h = (tf / n_steps)[:, None]
        if len(y) == 1:  # the sequencer's case: plain floats are ~50x faster than (1, 4) arrays
            q[0] = _rk4_path_scalar(q[0, 0], w[0], float(h[0, 0]), n_steps)
        else:
            for k in range(n_steps):
                q[:, k + 1] = _rk4_quat(q[:, k], w[:, 2 * k], w[:, 2 * k + 1], w[:, 2 * k + 2], h)
        t = tt[:, ::2]
        return (t[0], q[0]) if scalar else (t, q)

    def terminal_error_rad(self, yaw_init_rad: float | np.ndarray, n_steps: int = 500) -> np.ndarray | float:
        """Angle between the replayed end attitude and q_f, rad (target frame); vectorised."""
        y = np.atleast_1d(_wrap_array(yaw_init_rad))
        _, q = self.replay(y, n_steps)
        qf = np.array([final_attitude(float(v)) for v in y])
        dots = np.abs(np.sum(q[:, -1] * qf, axis=1)) / np.linalg.norm(q[:, -1], axis=1)
        err = 2.0 * np.arccos(np.minimum(1.0, dots))
        return float(err[0]) if np.ndim(yaw_init_rad) == 0 else err

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path) -> tuple[Path, Path]:
        """Write ``<stem>.npz`` and ``<stem>.json``; returns both paths."""
        npz, js = _paths(path)
        npz.parent.mkdir(parents=True, exist_ok=True)
        buf = io.BytesIO()
        np.savez_compressed(buf, yaw_rad=self.yaw_rad, t_s=self.t_s, omega_rad_s=self.omega_rad_s, q_wxyz=self.q_wxyz)
        data = buf.getvalue()
        npz.write_bytes(data)
        meta = dict(self.meta)
        meta["npz_sha256"] = hashlib.sha256(data).hexdigest()
        meta["npz_file"] = npz.name
        js.write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n")
        self.meta = meta
        return npz, js

    @classmethod
    def load(cls, path: str | Path, p: VehicleParams | None = None) -> "FtTable":
        """Load a table; with ``p``, refuse it when it was built for other vehicle parameters.

        Raises
        ------
        TableError
            Missing file, corrupt content, other format version, or stale (digest mismatch).
        """
        npz, js = _paths(path)
        for f in (npz, js):
            if not f.is_file():
                raise TableError(f"{f}: FT table file not found (build it with: thor-ft-tables build --vehicle <vehicle> --out {npz})")
        try:
            meta = json.loads(js.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise TableError(f"{js}: FT table metadata is not valid JSON ({exc})") from None
        if not isinstance(meta, dict):
            raise TableError(f"{js}: FT table metadata must be a JSON object")
        if meta.get("format_version") != FORMAT_VERSION:
            raise TableError(f"{js}: FT table format version {meta.get('format_version')!r}, this code reads {FORMAT_VERSION}; rebuild it")
        data = npz.read_bytes()
        if hashlib.sha256(data).hexdigest() != meta.get("npz_sha256"):
            raise TableError(f"{npz}: FT table data does not match the checksum in {js.name} (corrupt or edited); rebuild it")
        if p is not None and meta.get("vehicle_digest") != p.digest():
            raise TableError(
                f"{js}: FT table is stale: built for vehicle {meta.get('vehicle')!r} with parameter digest "
                f"{meta.get('vehicle_digest')}, the loaded parameters ({p.name}) have digest {p.digest()}; "
                f"rebuild with: thor-ft-tables build --vehicle <vehicle> --out {npz}")
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as z:
                arrays = {k: np.array(z[k]) for k in ("yaw_rad", "t_s", "omega_rad_s", "q_wxyz")}
            return cls(meta=meta, **arrays)
        except TableError:
            raise
        except Exception as exc:  # noqa: BLE001 - any decoding failure is a corrupt table
            raise TableError(f"{npz}: FT table data cannot be read ({type(exc).__name__}: {exc})") from None


def _preset_barycentric_transforms(tri: Delaunay) -> None:
    """Fill the triangulation's barycentric transforms in one vectorised step.

    scipy computes them lazily on the first query with one small LAPACK call per triangle;
    on this shared machine that took 0.2-7 s (BLAS thread start-up per call). The values
    are the same (T^-1 of each triangle's edge matrix and its last vertex, NaN when
    degenerate, the layout of ``Delaunay.transform``); if a future scipy hides the cache,
    the lazy path is left as it is.
    """
    if getattr(tri, "_transform", "missing") is not None:
        return
    v = tri.points[tri.simplices]  # (n, 3, 2)
    a, b = v[:, 0] - v[:, 2], v[:, 1] - v[:, 2]
    det = a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]
    scale = np.maximum(np.abs(a).max(axis=1), np.abs(b).max(axis=1)) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.stack([np.stack([b[:, 1], -b[:, 0]], axis=-1), np.stack([-a[:, 1], a[:, 0]], axis=-1)], axis=1) / det[:, None, None]
    inv[np.abs(det) <= 1e3 * np.finfo(float).eps * scale] = np.nan
    tri._transform = np.concatenate([inv, v[:, 2][:, None, :]], axis=1)


def _validate(yaw: np.ndarray, t: np.ndarray, w: np.ndarray, q: np.ndarray) -> None:
    n = yaw.shape[0] if yaw.ndim == 1 else -1
    if n < 3 or t.ndim != 2 or t.shape[0] != n or t.shape[1] < 2 or w.shape != t.shape + (3,) or q.shape != t.shape + (4,):
        raise TableError(f"FT table arrays have inconsistent shapes: yaw {yaw.shape}, t {t.shape}, omega {w.shape}, q {q.shape}")
    if not (np.all(np.isfinite(yaw)) and np.all(np.isfinite(t)) and np.all(np.isfinite(w)) and np.all(np.isfinite(q))):
        raise TableError("FT table holds non-finite values")
    if np.any(np.diff(yaw) <= 0) or abs(yaw[0] + math.pi) > 1e-9 or abs(yaw[-1] - math.pi) > 1e-9:
        raise TableError("FT table yaws must increase strictly from -pi to pi")
    if np.any(t[:, 0] != 0.0) or np.any(np.diff(t, axis=1) <= 0):
        raise TableError("FT table times must start at 0 and increase along each trajectory")


def _wrap_array(y: float | np.ndarray) -> np.ndarray:
    y = np.asarray(y, dtype=float)
    out = np.where((y >= -math.pi) & (y <= math.pi), y, (y + math.pi) % (2.0 * math.pi) - math.pi)
    return out


def _qdot(q: np.ndarray, w: np.ndarray) -> np.ndarray:
    """1/2 q (x) (0, w) on (..., 4) and (..., 3) arrays (= 1/2 W(q)^T w, Eq. 42)."""
    return 0.5 * quat_mul(q, np.concatenate([np.zeros(w.shape[:-1] + (1,)), w], axis=-1))


def _rk4_quat(q: np.ndarray, w0: np.ndarray, wm: np.ndarray, w1: np.ndarray, h: float | np.ndarray) -> np.ndarray:
    """One RK4 step of the quaternion kinematics with rates w0, wm, w1 at start, middle, end; normalised."""
    k1 = _qdot(q, w0)
    k2 = _qdot(q + 0.5 * h * k1, wm)
    k3 = _qdot(q + 0.5 * h * k2, wm)
    k4 = _qdot(q + h * k3, w1)
    qn = q + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return qn / np.linalg.norm(qn, axis=-1, keepdims=True)


def _rk4_path_scalar(q0: np.ndarray, w: np.ndarray, h: float, n_steps: int) -> np.ndarray:
    """RK4 of q_dot = 1/2 q (x) (0, w) along one path; ``w`` (2 n_steps + 1, 3) at the stages."""

    def f(a: float, b: float, c: float, d: float, x: float, y: float, z: float) -> tuple[float, float, float, float]:
        return (0.5 * (-b * x - c * y - d * z), 0.5 * (a * x + c * z - d * y),
                0.5 * (a * y - b * z + d * x), 0.5 * (a * z + b * y - c * x))

    out = np.empty((n_steps + 1, 4))
    out[0] = q0
    qa, qb, qc, qd = (float(v) for v in q0)
    wl = w.tolist()
    for k in range(n_steps):
        w0, wm, w1 = wl[2 * k], wl[2 * k + 1], wl[2 * k + 2]
        k1 = f(qa, qb, qc, qd, *w0)
        k2 = f(qa + 0.5 * h * k1[0], qb + 0.5 * h * k1[1], qc + 0.5 * h * k1[2], qd + 0.5 * h * k1[3], *wm)
        k3 = f(qa + 0.5 * h * k2[0], qb + 0.5 * h * k2[1], qc + 0.5 * h * k2[2], qd + 0.5 * h * k2[3], *wm)
        k4 = f(qa + h * k3[0], qb + h * k3[1], qc + h * k3[2], qd + h * k3[3], *w1)
        qa += h / 6.0 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        qb += h / 6.0 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        qc += h / 6.0 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        qd += h / 6.0 * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3])
        n = math.sqrt(qa * qa + qb * qb + qc * qc + qd * qd)
        qa, qb, qc, qd = qa / n, qb / n, qc / n, qd / n
        out[k + 1] = (qa, qb, qc, qd)
    return out


def solved_yaws(n_yaw: int) -> np.ndarray:
    """The yaws solved directly: ``n_yaw`` evenly over [0, pi], rad."""
    if n_yaw < 2:
        raise ValueError("n_yaw must be >= 2")
    return np.linspace(0.0, math.pi, n_yaw)


def build_table(p: VehicleParams, n_yaw: int = 33, settings: SolverSettings = SolverSettings(),
                share: float = 0.5, side_force_fraction: float = 0.5,
                progress: Callable[[int, int, FtbSolution], None] | None = None) -> tuple[FtTable, BuildReport]:
    """Solve Eq. (41) for ``n_yaw`` yaws over [0, pi], mirror to [-pi, 0), and tabulate.

    Each solve is warm-started from the previous yaw's optimum (continuation along the
    yaw); the geodesic guess is used for the first and as a retry.

    Parameters
    ----------
    p : VehicleParams
        Vehicle (needs a collective servo); its digest is stored.
    n_yaw : int
        Number of yaws solved over [0, pi] (the paper's table; >= 33 by default).
    settings : SolverSettings
    share, side_force_fraction : float
        Passed to :func:`thor_transition.authority.rate_bounds`.
    progress : callable, optional
        Called as ``progress(done, total, solution)`` after every solve.

    Raises
    ------
    BuildError
        A solve did not converge; the message names every failed yaw. Nothing is tabulated.
    """
    t0 = time.perf_counter()
    bounds = rate_bounds(p, share=share, side_force_fraction=side_force_fraction)
    yaws = solved_yaws(n_yaw)
    sols: list[FtbSolution] = []
    failed: list[float] = []
    prev: FtbSolution | None = None
    for j, y in enumerate(yaws):
        sol = solve_ftb(float(y), bounds, settings, guess=prev)
        if not sol.converged and prev is not None:
            sol = solve_ftb(float(y), bounds, settings)
        if sol.converged:
            prev = sol
        else:
            failed.append(float(y))
        sols.append(sol)
        if progress is not None:
            progress(j + 1, len(yaws), sol)
    if failed:
        detail = ", ".join(f"{y:.4f} rad ({s.status})" for y, s in zip(yaws, sols) if not s.converged)
        raise BuildError(f"FT-b solve did not converge for {len(failed)} of {len(yaws)} yaws: {detail}; no table written",
                         failed)
    full = [mirror(s) for s in reversed(sols[1:])] + sols  # yaws[0] = 0 is its own mirror
    table = FtTable(
        yaw_rad=np.array([s.yaw_init_rad for s in full]),
        t_s=np.array([s.t_s for s in full]),
        omega_rad_s=np.array([s.omega_rad_s for s in full]),
        q_wxyz=np.array([s.q_wxyz for s in full]),
        meta={},
    )
    build_time = time.perf_counter() - t0
    import casadi  # the version is part of the provenance

    casadi_version = str(getattr(casadi, "__version__", "unknown"))

    table.meta = {
        "format_version": FORMAT_VERSION,
        "vehicle": p.name,
        "vehicle_digest": p.digest(),
        "solver": {"method": "multiple shooting, RK4 + projection, IPOPT", "casadi": casadi_version,
                   **settings.as_dict()},
        "bounds": {"share": share, "side_force_fraction": side_force_fraction, **bounds.as_dict()},
        "grid": {"n_yaw_solved": n_yaw, "solved_yaw_range_rad": [0.0, math.pi], "n_yaw_tabulated": len(full),
                 "mirror": "yaw -> -yaw, omega -> (w_x, -w_y, -w_z), q -> (w, x, -y, -z)",
                 "yaw_convention": "initial heading minus target heading; paper convention (0 north, clockwise)"},
        "solves": [{"yaw_rad": s.yaw_init_rad, "status": s.status, "iterations": s.iterations, "cost": s.cost,
                    "t_f_s": s.t_f_s, "terminal_error_rad": s.terminal_error_rad} for s in sols],
        "build_time_s": build_time,
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    report = BuildReport(build_time, tuple(s.solve_time_s for s in sols), tuple(s.iterations for s in sols),
                         tuple(s.status for s in sols))
    return table, report
