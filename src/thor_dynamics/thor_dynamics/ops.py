"""Math back-ends, so that one model implementation serves NumPy and CasADi.

The dynamics in :mod:`thor_dynamics.model` are written once against the small interface
below. :data:`NUMPY` evaluates them on floats and arrays (the reference numeric model);
:class:`CasadiOps` builds symbolic expressions from the *same* code for the transition
optimiser, for gradient-based fitting and for the C code generated for speed.
"""
from __future__ import annotations

from typing import Any

import numpy as np


class NumpyOps:
    """Float/ndarray back-end."""

    name = "numpy"
    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    sqrt = staticmethod(np.sqrt)
    exp = staticmethod(np.exp)
    tanh = staticmethod(np.tanh)
    arctan2 = staticmethod(np.arctan2)
    fabs = staticmethod(np.abs)
    sign = staticmethod(np.sign)
    fmax = staticmethod(np.maximum)
    fmin = staticmethod(np.minimum)

    @staticmethod
    def where(cond: Any, a: Any, b: Any) -> Any:
        return np.where(cond, a, b)

    @staticmethod
    def sum(v: Any) -> Any:
        return np.sum(v)

    @staticmethod
    def const(v: Any) -> Any:
        return np.asarray(v, dtype=float)

    @staticmethod
    def stack(items: list[Any]) -> np.ndarray:
        return np.array([float(i) for i in items])


class CasadiOps:
    """CasADi back-end (SX or MX, chosen by the caller's symbols)."""

    name = "casadi"

    def __init__(self) -> None:
        import casadi as ca

        self.ca = ca
        self.sin = ca.sin
        self.cos = ca.cos
        self.sqrt = ca.sqrt
        self.exp = ca.exp
        self.tanh = ca.tanh
        self.arctan2 = ca.atan2
        self.fabs = ca.fabs
        self.sign = ca.sign
        self.fmax = ca.fmax
        self.fmin = ca.fmin

    def where(self, cond: Any, a: Any, b: Any) -> Any:
        return self.ca.if_else(cond, a, b)

    def sum(self, v: Any) -> Any:
        return self.ca.sum1(v)

    def const(self, v: Any) -> Any:
        return self.ca.DM(np.asarray(v, dtype=float))

    def stack(self, items: list[Any]) -> Any:
        return self.ca.vertcat(*items)


NUMPY = NumpyOps()
