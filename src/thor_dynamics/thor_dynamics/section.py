"""Aerofoil section data C_l(alpha), C_d(alpha), C_m(alpha) for a thin symmetric section.

Two sources, both usable with NumPy or CasADi (see :mod:`thor_dynamics.ops`):

* :func:`parametric_coefficients` — pre-stall thin-aerofoil lines blended into flat-plate
  post-stall values (Hoerner) by a smooth algebraic stall blend, in the manner of Beard &
  McLain, *Small Unmanned Aircraft* (2012), Eq. (4.10). Smooth everywhere; its parameters are the
  ``section`` group of the vehicle file. The hover model (Sec. 2) uses it, because the
  paper's k_wl and k_wd were fitted together with its own XFLR5 section values.
* :class:`TableSection` — published NACA 0012 data, Sheldahl & Klimas (1981), SAND80-2114,
  Re = 160 000 (``data/naca0012_sheldahl_klimas.csv``), used by the transition model
  (Sec. 3.1, "airfoil section data obtained experimentally from 0 <= alpha <= pi/2").
  Piecewise linear, written as a sum of hinge functions so that CasADi can differentiate it.
  C_l and C_m are odd, C_d even in alpha; |alpha| beyond pi/2 (reversed flow) is clipped
  to pi/2, outside the paper's stated range.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from .ops import NUMPY

DATA_DIR = Path(__file__).resolve().parent / "data"
NACA0012_FILE = DATA_DIR / "naca0012_sheldahl_klimas.csv"


def stall_blend(sin_alpha: Any, sin_stall: float, order: int) -> Any:
    """Hill-function blend sigma = s^(2n) / (s^(2n) + s0^(2n)), s = sin(alpha), s0 = sin(alpha_stall).

    0 well before stall, 1/2 at stall, 1 toward alpha = pi/2; symmetric under alpha -> -alpha
    and alpha -> pi - alpha. It plays the role of the exponential sigmoid of Beard & McLain
    (2012, Eq. 4.10) but needs no transcendental function: the section is evaluated 80 times
    per model evaluation, and atan2 + exp there cost 4x the rest of the model.
    """
    s2 = sin_alpha * sin_alpha
    p = s2
    for _ in range(order - 1):
        p = p * s2
    p0 = (sin_stall * sin_stall) ** order
    return p / (p + p0)


def parametric_coefficients(sin_alpha: Any, cos_alpha: Any, sp: Any) -> tuple[Any, Any, Any]:
    """(C_l, C_d, C_m) of the parametric thin symmetric section from sin and cos of alpha.

    Pre-stall C_l = C_l_alpha sin(alpha), C_d = cd0 + cd_alpha2 sin^2(alpha); post-stall flat
    plate (Hoerner) C_l = cd90 sin cos, C_d = cd0 + cd90 sin^2, C_m = -cm sin; blended by
    :func:`stall_blend`. Taking sin and cos (which the callers have algebraically as
    velocity ratios) keeps the hot loop free of atan2.
    """
    sig = stall_blend(sin_alpha, math.sin(sp.alpha_stall_rad), sp.stall_blend_order)
    s, c = sin_alpha, cos_alpha
    cl = (1.0 - sig) * sp.cl_alpha_per_rad * s + sig * sp.cd90 * s * c
    cd = sp.cd0 + s * s * ((1.0 - sig) * sp.cd_alpha2 + sig * sp.cd90)
    cm = -sig * sp.cm_post_stall * s
    return cl, cd, cm


def parametric_coefficients_alpha(alpha: Any, sp: Any, ops: Any = NUMPY) -> tuple[Any, Any, Any]:
    """:func:`parametric_coefficients` at an angle ``alpha`` (rad)."""
    return parametric_coefficients(ops.sin(alpha), ops.cos(alpha), sp)


def _hinge_coefficients(x: np.ndarray, y: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    slopes = np.diff(y) / np.diff(x)
    dslope = np.concatenate([[slopes[0]], np.diff(slopes)])
    return float(y[0]), x[:-1].copy(), dslope


@dataclass(frozen=True)
class TableSection:
    """Piecewise-linear section data on 0 <= alpha <= alpha_max (rad)."""

    alpha_rad: np.ndarray
    cl: np.ndarray
    cd: np.ndarray
    source: str

    @property
    def alpha_max(self) -> float:
        return float(self.alpha_rad[-1])

    def _eval(self, a: Any, y: np.ndarray, ops: Any) -> Any:
        y0, knots, dslope = _hinge_coefficients(self.alpha_rad, y)
        out = y0 + 0.0 * a
        for k, ds in zip(knots, dslope):
            out = out + float(ds) * ops.fmax(a - float(k), 0.0)
        return out

    def coefficients(self, alpha: Any, ops: Any = NUMPY) -> tuple[Any, Any]:
        """(C_l, C_d) at ``alpha`` (rad), odd/even extension, |alpha| clipped to alpha_max."""
        a = ops.fmin(ops.fabs(alpha), self.alpha_max)
        if ops is NUMPY:  # same piecewise-linear values, faster
            return np.sign(alpha) * np.interp(a, self.alpha_rad, self.cl), np.interp(a, self.alpha_rad, self.cd)
        return ops.sign(alpha) * self._eval(a, self.cl, ops), self._eval(a, self.cd, ops)


@lru_cache(maxsize=4)
def load_table(path: str = str(NACA0012_FILE)) -> TableSection:
    """Read ``alpha_deg,cl,cd[,cm]`` rows (``#`` comments hold the citation)."""
    p = Path(path)
    lines = p.read_text().splitlines()
    source = " ".join(l.lstrip("# ").strip() for l in lines if l.startswith("#"))
    rows = []
    for line in lines:
        if not line.strip() or line.startswith("#") or line.startswith("alpha"):
            continue
        parts = line.split(",")
        rows.append((float(parts[0]), float(parts[1]), float(parts[2])))
    arr = np.array(rows)
    if arr.ndim != 2 or len(arr) < 3 or np.any(np.diff(arr[:, 0]) <= 0):
        raise ValueError(f"{p}: section table must have >= 3 rows with increasing alpha")
    return TableSection(np.deg2rad(arr[:, 0]), arr[:, 1], arr[:, 2], source)
