"""The dynamics as compiled C: CasADi generates ``f``, a small driver integrates it.

Speed is the reason (the issue's target is >= 100x real time at 1 kHz; the NumPy
reference costs ~0.6 ms per evaluation). The C code is generated from the *same*
:func:`thor_dynamics.model.derivative` through :mod:`thor_dynamics.symbolic`, compiled once
with the machine's C compiler, and cached by a hash of everything it depends on (model
sources, parameters, options, CasADi version), so a parameter change rebuilds it.

The cache is safe to share between processes (the workers of a distributed run, see
:mod:`thor_dynamics.distributed`): a builder holds an exclusive ``fcntl`` lock on
``thor_KEY.so.lock`` while it builds, writes the library to a temporary file in the cache
folder and renames it onto ``thor_KEY.so`` (atomic on POSIX), so a reader sees either no
library or a whole one, and a second process that asks for the same model while the first
builds waits for it and loads its library instead of building it again.

The driver integrates with classic RK4 at a fixed step, the command and the extra-physics
wrench held over each step, and renormalises the quaternion after each step.
"""
from __future__ import annotations

import ctypes
import fcntl
import hashlib
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from .model import NU, NX, ModelOptions
from .params import VehicleParams
from .symbolic import build_parametric_functions

_SOURCES = ("model.py", "section.py", "ops.py", "symbolic.py", "compiled.py", "data/naca0012_sheldahl_klimas.csv")
_HERE = Path(__file__).resolve().parent

_DRIVER = r"""
/* ---- THOR driver: fixed-step RK4 over the generated functions (hand-written) ---- */
#define THOR_NX 15
#define THOR_NU 6
static casadi_int thor_iw[THOR_SZ_IW + 1];
static casadi_real thor_w[THOR_SZ_W + 1];

static const double *thor_theta = 0;

static int thor_eval(const double *x, const double *u, const double *e, const double *wind,
                     double *xd, double *sf) {
  const casadi_real *arg[THOR_SZ_ARG];
  casadi_real *res[THOR_SZ_RES];
  arg[0] = x; arg[1] = u; arg[2] = e; arg[3] = wind; arg[4] = thor_theta;
  res[0] = xd; res[1] = sf;
  return thor_f(arg, res, thor_iw, thor_w, 0);
}

static int thor_eval_wrench(const double *x, const double *u, const double *wind, double *w6) {
  const casadi_real *arg[THOR_SZ_ARG];
  casadi_real *res[THOR_SZ_RES];
  arg[0] = x; arg[1] = u; arg[2] = wind; arg[3] = thor_theta;
  res[0] = w6;
  return thor_wrench(arg, res, thor_iw, thor_w, 0);
}

static int thor_eval_rigid(const double *x, const double *u, const double *w6, double *xd, double *sf) {
  const casadi_real *arg[THOR_SZ_ARG];
  casadi_real *res[THOR_SZ_RES];
  arg[0] = x; arg[1] = u; arg[2] = w6; arg[3] = thor_theta;
  res[0] = xd; res[1] = sf;
  return thor_rigid(arg, res, thor_iw, thor_w, 0);
}

/* One stage derivative. mode 0: the full model at every RK4 stage. modes 1, 2: the rigid body
   with the given wrench (mode 1: evaluated once per step; mode 2: at the start and the midpoint). */
static void thor_stage(int mode, const double *x, const double *u, const double *e, const double *wind,
                       const double *w6, double *xd, double *sf) {
  if (mode == 0) thor_eval(x, u, e, wind, xd, sf);
  else thor_eval_rigid(x, u, w6, xd, sf);
}

/* n steps from x0. u_seq: n x NU (stride u_stride doubles, 0 = hold one command),
   e_seq: n x 6 extra wrench (stride e_stride). x_out: n x NX states after each step,
   sf_out: n x 3 specific force at the start of each step. Returns 0, or 1 + the index of
   the first step that produced a non-finite state. */
int thor_rollout(int mode, const double *x0, const double *u_seq, int u_stride, const double *e_seq,
                 int e_stride, const double *wind, const double *theta, double dt, int n,
                 double *x_out, double *sf_out) {
  double x[THOR_NX], xt[THOR_NX], k1[THOR_NX], k2[THOR_NX], k3[THOR_NX], k4[THOR_NX], sf[3], sfd[3];
  double w6[6], wmid[6], wend[6];
  int i, j;
  memcpy(x, x0, sizeof(x));
  thor_theta = theta;
  for (i = 0; i < n; ++i) {
    const double *u = u_seq + (long)i * u_stride;
    const double *e = e_seq + (long)i * e_stride;
    if (mode >= 1) {
      thor_eval_wrench(x, u, wind, w6);
      for (j = 0; j < 6; ++j) w6[j] += e[j];
    }
    thor_stage(mode, x, u, e, wind, w6, k1, sf);
    for (j = 0; j < THOR_NX; ++j) xt[j] = x[j] + 0.5 * dt * k1[j];
    if (mode == 2) {
      /* wrench re-evaluated at the midpoint; linear in time over the step */
      thor_eval_wrench(xt, u, wind, wmid);
      for (j = 0; j < 6; ++j) { wmid[j] += e[j]; wend[j] = 2.0 * wmid[j] - w6[j]; }
    }
    thor_stage(mode, xt, u, e, wind, mode == 2 ? wmid : w6, k2, sfd);
    for (j = 0; j < THOR_NX; ++j) xt[j] = x[j] + 0.5 * dt * k2[j];
    thor_stage(mode, xt, u, e, wind, mode == 2 ? wmid : w6, k3, sfd);
    for (j = 0; j < THOR_NX; ++j) xt[j] = x[j] + dt * k3[j];
    thor_stage(mode, xt, u, e, wind, mode == 2 ? wend : w6, k4, sfd);
    for (j = 0; j < THOR_NX; ++j) x[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
    {
      double qn = sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9]);
      for (j = 6; j < 10; ++j) x[j] /= qn;
    }
    for (j = 0; j < THOR_NX; ++j) {
      if (!isfinite(x[j])) return 1 + i;
      x_out[(long)i * THOR_NX + j] = x[j];
    }
    for (j = 0; j < 3; ++j) sf_out[(long)i * 3 + j] = sf[j];
  }
  return 0;
}

/* b vehicles, each n steps (the batch benchmark and parallel fits). Arrays are
   vehicle-major: x0 b x NX, u_seq b x n x NU, e_seq b x n x 6, x_out b x n x NX, sf_out b x n x 3. */
int thor_rollout_batch(int mode, int b, const double *x0, const double *u_seq, const double *e_seq,
                       const double *wind, const double *theta, int n_theta, double dt, int n,
                       double *x_out, double *sf_out) {
  int k, rc, worst = 0;
  for (k = 0; k < b; ++k) {
    rc = thor_rollout(mode, x0 + (long)k * THOR_NX, u_seq + (long)k * n * THOR_NU, THOR_NU,
                      e_seq + (long)k * n * 6, 6, wind, theta + (long)k * n_theta, dt, n,
                      x_out + (long)k * n * THOR_NX,
                      sf_out + (long)k * n * 3);
    if (rc && !worst) worst = rc;
  }
  return worst;
}
"""


class CompileError(RuntimeError):
    """The C compiler is missing or failed."""


def cache_dir() -> Path:
    d = os.environ.get("THOR_CACHE_DIR")
    return Path(d) if d else Path.home() / ".cache" / "thor_dynamics"


def model_key(p: VehicleParams, opts: ModelOptions, free: tuple[str, ...] = ()) -> str:
    h = hashlib.sha256()
    h.update(repr(tuple(free)).encode())
    h.update(str(getattr(ca, "__version__", "?")).encode())
    for name in _SOURCES:
        h.update((_HERE / name).read_bytes())
    h.update(p.digest().encode())
    h.update(repr(opts).encode())
    return h.hexdigest()[:20]


def _build(p: VehicleParams, opts: ModelOptions, target: Path, free: tuple[str, ...] = ()) -> None:
    cc = shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")
    if cc is None:
        raise CompileError("no C compiler found (install gcc, or use backend='numpy')")
    funcs = list(build_parametric_functions(p, opts, free))
    with tempfile.TemporaryDirectory(prefix="thor_cg_") as tmp:
        cg = ca.CodeGenerator("thor_model.c", {"with_header": False, "casadi_int": "long long int"})
        for f in funcs:
            cg.add(f)
        cg.generate(tmp + os.sep)
        gen = (Path(tmp) / "thor_model.c").read_text()
        size = {k: max(getattr(f, "sz_" + k)() for f in funcs) for k in ("arg", "res", "iw", "w")}
        sizes = (f"#define THOR_SZ_ARG {size['arg']}\n#define THOR_SZ_RES {size['res']}\n"
                 f"#define THOR_SZ_IW {size['iw']}\n#define THOR_SZ_W {size['w']}\n#include <string.h>\n#include <math.h>\n")
        src = Path(tmp) / "thor_sim.c"
        src.write_text(gen + "\n" + sizes + _DRIVER)
        out = Path(tmp) / "thor_sim.so"
        proc = subprocess.run([cc, "-O3", "-fPIC", "-shared", "-o", str(out), str(src), "-lm"],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise CompileError(f"{cc} failed:\n{proc.stderr[-2000:]}")
        target.parent.mkdir(parents=True, exist_ok=True)
        # a unique temporary name in the cache folder (same file system), then an atomic rename
        fd, part = tempfile.mkstemp(prefix=target.name + ".", suffix=".part", dir=target.parent)
        try:
            with os.fdopen(fd, "wb") as dst, open(out, "rb") as src_so:
                shutil.copyfileobj(src_so, dst)
            os.replace(part, target)
        except BaseException:
            Path(part).unlink(missing_ok=True)
            raise


@dataclass
class CompiledModel:
    """ctypes handle on the compiled dynamics of one parameter set and option set.

    ``free`` names parameters (``group.key``) that stay inputs of the compiled code: pass
    their values as ``theta`` to :meth:`rollout` (default: their values in ``params``).
    """

    params: VehicleParams
    options: ModelOptions
    path: Path
    free: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        lib = ctypes.CDLL(str(self.path))
        self._rollout = lib.thor_rollout
        self._rollout.restype = ctypes.c_int
        vp, ci, cd = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
        self._rollout.argtypes = [ci, vp, vp, ci, vp, ci, vp, vp, cd, ci, vp, vp]
        self._batch = lib.thor_rollout_batch
        self._batch.restype = ctypes.c_int
        self._batch.argtypes = [ci, ci, vp, vp, vp, vp, vp, ci, cd, ci, vp, vp]
        vals = []
        for key in self.free:
            g, k = key.split(".")
            vals.append(float(getattr(getattr(self.params, g), k)))
        self.theta_default = np.array(vals + [0.0])  # never an empty buffer
        # persistent buffers with cached addresses for short rollouts: numpy's .ctypes.data
        # costs ~3 us per access, more than a 1 kHz step of the model itself
        self._sx = np.zeros(NX)
        self._su = np.zeros(NU)
        self._se = np.zeros(6)
        self._sw = np.zeros(3)
        self._sth = self.theta_default.copy()
        self._sxs = np.zeros((_SHORT, NX))
        self._ssf = np.zeros((_SHORT, 3))
        self._addr = [a.ctypes.data for a in (self._sx, self._su, self._se, self._sw, self._sth, self._sxs, self._ssf)]

    def rollout(self, x0: np.ndarray, u: np.ndarray, dt: float, n: int | None = None,
                extra: np.ndarray | None = None, wind: np.ndarray | None = None,
                out: tuple[np.ndarray, np.ndarray] | None = None, integrator: str = "rk4",
                theta: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, int]:
        """Integrate ``n`` steps. ``u``: (NU,) held, or (n, NU). Returns (states (n, NX), sf (n, 3), rc).

        ``integrator``: ``"rk4"`` evaluates the whole model at every stage; ``"rk4-mid"``
        evaluates the propulsion/aerodynamic wrench at the start and the midpoint of the
        step (linear in time over the step); ``"rk4-hold"`` once (held over the step). The
        rigid body, gravity and contact are always integrated with RK4.
        """
        if out is None and (n or 1) <= _SHORT and np.ndim(u) == 1 and (extra is None or np.ndim(extra) == 1):
            return self._rollout_short(x0, u, dt, n or 1, extra, wind, integrator, theta)
        x0 = np.ascontiguousarray(x0, dtype=float)
        u = np.ascontiguousarray(u, dtype=float)
        if u.ndim == 1:
            n = 1 if n is None else n
            u_stride = 0
        else:
            n = u.shape[0] if n is None else n
            u_stride = NU
        if extra is None:
            extra = _ZERO6
            e_stride = 0
        else:
            extra = np.ascontiguousarray(extra, dtype=float)
            e_stride = 0 if extra.ndim == 1 else 6
        wind = _ZERO3 if wind is None else np.ascontiguousarray(wind, dtype=float)
        if out is None:
            xs = np.empty((n, NX))
            sf = np.empty((n, 3))
        else:
            xs, sf = out
        th = self._theta(theta)
        rc = self._rollout(INTEGRATORS[integrator], x0.ctypes.data, u.ctypes.data, u_stride, extra.ctypes.data, e_stride,
                           wind.ctypes.data, th.ctypes.data, dt, n, xs.ctypes.data, sf.ctypes.data)
        return xs, sf, rc

    def _rollout_short(self, x0: np.ndarray, u: np.ndarray, dt: float, n: int, extra: np.ndarray | None,
                       wind: np.ndarray | None, integrator: str, theta: np.ndarray | None
                       ) -> tuple[np.ndarray, np.ndarray, int]:
        self._sx[:] = x0
        self._su[:] = u
        if extra is None:
            self._se.fill(0.0)
        else:
            self._se[:] = extra
        if wind is None:
            self._sw.fill(0.0)
        else:
            self._sw[:] = wind
        if theta is not None:
            self._sth[:] = self._theta(theta)
        a = self._addr
        rc = self._rollout(INTEGRATORS[integrator], a[0], a[1], 0, a[2], 0, a[3], a[4], dt, n, a[5], a[6])
        if theta is not None:
            self._sth[:] = self.theta_default
        return self._sxs[:n].copy(), self._ssf[:n].copy(), rc

    def _theta(self, theta: np.ndarray | None) -> np.ndarray:
        if theta is None:
            return self.theta_default
        th = np.ascontiguousarray(theta, dtype=float).reshape(-1)
        if th.shape != (len(self.free),):
            raise ValueError(f"theta must have {len(self.free)} values ({', '.join(self.free)}), got {th.shape}")
        return np.concatenate([th, [0.0]])

    def rollout_batch(self, x0: np.ndarray, u: np.ndarray, dt: float, extra: np.ndarray | None = None,
                      wind: np.ndarray | None = None, integrator: str = "rk4",
                      theta: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, int]:
        """``x0`` (b, NX), ``u`` (b, n, NU), ``theta`` (b, n_free) -> states (b, n, NX), sf (b, n, 3), rc."""
        x0 = np.ascontiguousarray(x0, dtype=float)
        u = np.ascontiguousarray(u, dtype=float)
        b, n, _ = u.shape
        extra = np.zeros((b, n, 6)) if extra is None else np.ascontiguousarray(extra, dtype=float)
        wind = _ZERO3 if wind is None else np.ascontiguousarray(wind, dtype=float)
        nf = len(self.free)
        if theta is None:
            th = np.ascontiguousarray(np.tile(self.theta_default[:nf], (b, 1)).reshape(-1))
        else:
            th = np.ascontiguousarray(theta, dtype=float).reshape(-1)
            if th.size != b * nf:
                raise ValueError(f"theta must be ({b}, {nf}), got {np.shape(theta)}")
        th = np.concatenate([th, [0.0]])
        xs = np.empty((b, n, NX))
        sf = np.empty((b, n, 3))
        rc = self._batch(INTEGRATORS[integrator], b, x0.ctypes.data, u.ctypes.data, extra.ctypes.data, wind.ctypes.data,
                         th.ctypes.data, nf, dt, n, xs.ctypes.data, sf.ctypes.data)
        return xs, sf, rc


INTEGRATORS = {"rk4": 0, "rk4-hold": 1, "rk4-mid": 2}
_SHORT = 64
_ZERO6 = np.zeros(6)
_ZERO3 = np.zeros(3)
_LOADED: dict[str, CompiledModel] = {}
#: Builds this process has done (the tests and the engine benchmark read it).
BUILD_COUNT = 0


def compiled_model(p: VehicleParams, opts: ModelOptions = ModelOptions(), free: tuple[str, ...] = ()) -> CompiledModel:
    """The compiled model for ``(p, opts)``, built on first use and cached on disk.

    ``free``: parameters kept as run-time inputs (``theta`` of :meth:`CompiledModel.rollout`),
    so that a fit can vary them without recompiling.
    """
    free = tuple(free)
    key = model_key(p, opts, free)
    if key in _LOADED:
        return _LOADED[key]
    target = cache_dir() / f"thor_{key}.so"
    if not target.exists():
        _build_once(p, opts, target, free)
    cm = CompiledModel(p, opts, target, free)
    _LOADED[key] = cm
    return cm


def _build_once(p: VehicleParams, opts: ModelOptions, target: Path, free: tuple[str, ...]) -> None:
    """Build ``target`` unless another process does: the first to take the lock builds, the rest wait and load."""
    global BUILD_COUNT
    target.parent.mkdir(parents=True, exist_ok=True)
    with open(target.with_name(target.name + ".lock"), "a+b") as lock:
        fcntl.flock(lock.fileno(), fcntl.LOCK_EX)  # released when the file closes, also if this process dies
        try:
            if not target.exists():  # re-checked under the lock: another process may have built it meanwhile
                _build(p, opts, target, free)
                BUILD_COUNT += 1
        finally:
            fcntl.flock(lock.fileno(), fcntl.LOCK_UN)
