"""CasADi form of the dynamics, built from :mod:`thor_dynamics.model` (the same code).

``build_dynamics(p, opts)`` returns ``f(x, u, extra, wind) -> (x_dot, specific_force)`` as a
CasADi ``Function``. ``extra`` = [F_body (3), tau_body (3)] is the extra-physics wrench and
``wind`` the world wind vector; both are inputs so that one compiled function serves every
plug-in. Parameters may be replaced by symbols with :func:`dataclasses.replace` before the
build for gradient-based fitting (see :func:`build_dynamics_with_parameters`).
"""
from __future__ import annotations

import dataclasses
from typing import Any, Sequence

import casadi as ca

from .model import NU, NX, ModelOptions, derivative, rigid_derivative, wrench
from .ops import CasadiOps
from .params import VehicleParams

CASADI = CasadiOps()


def build_dynamics(p: VehicleParams, opts: ModelOptions = ModelOptions(), name: str = "thor_f",
                   sym: Any = ca.SX) -> ca.Function:
    """``f(x[15], u[6], extra[6], wind[3]) -> (x_dot[15], specific_force_body[3])``."""
    x = sym.sym("x", NX)
    u = sym.sym("u", NU)
    extra = sym.sym("extra", 6)
    wind = sym.sym("wind", 3)
    xs = [x[i] for i in range(NX)]
    us = [u[i] for i in range(NU)]
    xd, sf = derivative(xs, us, p, opts, CASADI, [extra[i] for i in range(3)],
                        [extra[3 + i] for i in range(3)], [wind[i] for i in range(3)])
    return ca.Function(name, [x, u, extra, wind], [ca.vertcat(*xd), ca.vertcat(*sf)],
                       ["x", "u", "extra", "wind"], ["xdot", "specific_force"])


def build_wrench(p: VehicleParams, opts: ModelOptions = ModelOptions(), name: str = "thor_wrench") -> ca.Function:
    """``w(x[15], u[6], wind[3]) -> wrench[6]``: built-in [F_body, tau_body] (no gravity, no contact)."""
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    wind = ca.SX.sym("wind", 3)
    wr = wrench([x[i] for i in range(NX)], [u[i] for i in range(NU)], p, opts, CASADI, [wind[i] for i in range(3)])
    return ca.Function(name, [x, u, wind], [ca.vertcat(*wr.force_body, *wr.torque_body)], ["x", "u", "wind"], ["wrench"])


def build_rigid(p: VehicleParams, opts: ModelOptions = ModelOptions(), name: str = "thor_rigid") -> ca.Function:
    """``r(x[15], u[6], wrench[6]) -> (x_dot, specific_force)``: Eqs. (2)-(3), gravity, contact, servos."""
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    w6 = ca.SX.sym("wrench", 6)
    xd, sf = rigid_derivative([x[i] for i in range(NX)], [u[i] for i in range(NU)],
                              [w6[i] for i in range(3)], [w6[3 + i] for i in range(3)], p, opts, CASADI)
    return ca.Function(name, [x, u, w6], [ca.vertcat(*xd), ca.vertcat(*sf)], ["x", "u", "wrench"], ["xdot", "specific_force"])


def substitute_parameters(p: VehicleParams, free: Sequence[str]) -> tuple[VehicleParams, Any]:
    """Replace the parameters named ``group.key`` by the entries of a symbol ``theta``."""
    theta = ca.SX.sym("theta", len(free))
    groups: dict[str, dict[str, Any]] = {}
    for i, key in enumerate(free):
        g, _, k = key.partition(".")
        if not (hasattr(p, g) and dataclasses.is_dataclass(getattr(p, g)) and hasattr(getattr(p, g), k)):
            raise KeyError(f"unknown parameter {key!r} (expected group.key, e.g. 'hover_aero.k_wl')")
        if not isinstance(getattr(getattr(p, g), k), float):
            raise KeyError(f"parameter {key!r} is not a scalar float and cannot be made free")
        groups.setdefault(g, {})[k] = theta[i]
    ps = dataclasses.replace(p, **{g: dataclasses.replace(getattr(p, g), **kv) for g, kv in groups.items()})
    return ps, theta


def build_parametric_functions(p: VehicleParams, opts: ModelOptions, free: Sequence[str]
                               ) -> tuple[ca.Function, ca.Function, ca.Function]:
    """(f, wrench, rigid) as in :func:`build_dynamics`, :func:`build_wrench`, :func:`build_rigid`,
    each with one more input ``theta`` holding the parameters named in ``free`` (may be empty).

    Used by the compiled model so that fits change parameters without recompiling.
    """
    ps, theta = substitute_parameters(p, free)
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    extra = ca.SX.sym("extra", 6)
    wind = ca.SX.sym("wind", 3)
    w6 = ca.SX.sym("wrench", 6)
    xs, us, ws = [x[i] for i in range(NX)], [u[i] for i in range(NU)], [wind[i] for i in range(3)]
    xd, sf = derivative(xs, us, ps, opts, CASADI, [extra[i] for i in range(3)], [extra[3 + i] for i in range(3)], ws)
    f = ca.Function("thor_f", [x, u, extra, wind, theta], [ca.vertcat(*xd), ca.vertcat(*sf)])
    wr = wrench(xs, us, ps, opts, CASADI, ws)
    w = ca.Function("thor_wrench", [x, u, wind, theta], [ca.vertcat(*wr.force_body, *wr.torque_body)])
    xd2, sf2 = rigid_derivative(xs, us, [w6[i] for i in range(3)], [w6[3 + i] for i in range(3)], ps, opts, CASADI)
    r = ca.Function("thor_rigid", [x, u, w6, theta], [ca.vertcat(*xd2), ca.vertcat(*sf2)])
    return f, w, r


def build_dynamics_with_parameters(p: VehicleParams, opts: ModelOptions, free: Sequence[str],
                                   name: str = "thor_fp") -> tuple[ca.Function, list[str]]:
    """Dynamics with some parameters as inputs: ``f(x, u, extra, wind, theta)``.

    ``free`` names parameters as ``group.key`` (e.g. ``"hover_aero.k_wl"``); ``theta`` holds
    them in that order. Used for gradient-based fitting by the analysis.
    """
    f, _, _ = build_parametric_functions(p, opts, free)
    return f, list(free)


def rk4_step(f: ca.Function, x: Any, u: Any, extra: Any, wind: Any, dt: float) -> Any:
    """One RK4 step of ``f`` with the quaternion renormalised (symbolic or numeric)."""
    k1 = f(x, u, extra, wind)[0]
    k2 = f(x + 0.5 * dt * k1, u, extra, wind)[0]
    k3 = f(x + 0.5 * dt * k2, u, extra, wind)[0]
    k4 = f(x + dt * k3, u, extra, wind)[0]
    xn = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    qn = xn[6:10] / ca.norm_2(xn[6:10])
    return ca.vertcat(xn[0:6], qn, xn[10:])
