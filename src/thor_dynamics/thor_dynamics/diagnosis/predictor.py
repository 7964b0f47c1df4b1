"""The model under test, as the diagnosis sees it: something that predicts.

A predictor gives, at measured states and recorded commands,

* the wrench it predicts and its Jacobians with respect to its free parameters, the
  commands and the wind (equation error: the fast path used to fit and to select), and
* short-horizon and open-loop rollouts (output error: the path used to show the fit).

:class:`ThorPredictor` implements it with the project's single model
(:mod:`thor_dynamics.model`): the CasADi form for the wrench and its Jacobians, the compiled
C model with run-time parameters ``theta`` for the rollouts (no recompiling during fits).
Another monocopter plugs in by providing the same methods.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, replace
from typing import Any, Sequence

import casadi as ca
import numpy as np

from ..compiled import compiled_model
from ..model import NU, NX, ModelOptions, rotation_matrix, wrench
from ..params import VehicleParams
from ..symbolic import CASADI, substitute_parameters


def rotations(q: np.ndarray) -> np.ndarray:
    """Body -> world rotation matrices (N, 3, 3) of quaternions (N, 4) (w, x, y, z)."""
    r = rotation_matrix([q[:, 0], q[:, 1], q[:, 2], q[:, 3]])
    return np.stack([np.stack(row, axis=-1) for row in r], axis=-2)


@dataclass
class Linearisation:
    """Model wrench at N measured samples (body frame) and its Jacobians.

    ``wrench`` (N, 6) = [F_body, tau_body]; ``d_theta`` (N, 6, k); ``d_u`` (N, 6, 6);
    ``d_wind`` (N, 6, 3) (wind in the world frame, m/s).
    """

    wrench: np.ndarray
    d_theta: np.ndarray
    d_u: np.ndarray
    d_wind: np.ndarray


class ThorPredictor:
    """The THOR model with options ``opts`` and the parameters ``free`` left free.

    Parameters
    ----------
    p : VehicleParams
    opts : ModelOptions
    free : sequence of str
        ``group.key`` names of scalar parameters kept as inputs (fitted).
    """

    def __init__(self, p: VehicleParams, opts: ModelOptions, free: Sequence[str]) -> None:
        self.p = p
        self.opts = opts
        self.free = tuple(free)
        self.theta0 = np.array([float(getattr(getattr(p, g), k)) for g, _, k in (f.partition(".") for f in self.free)])
        self._fun: Any = None

    def with_options(self, opts: ModelOptions, free: Sequence[str]) -> "ThorPredictor":
        return ThorPredictor(self.p, opts, free)

    # ------------------------------------------------------------------ equation error
    def _function(self, command_jacobians: bool) -> Any:
        key = "full" if command_jacobians else "theta"
        if self._fun is None:
            self._fun = {}
        if key not in self._fun:
            ps, theta = substitute_parameters(self.p, self.free) if self.free else (self.p, ca.SX.sym("theta", 0))
            x = ca.SX.sym("x", NX)
            u = ca.SX.sym("u", NU)
            wind = ca.SX.sym("wind", 3)
            wr = wrench([x[i] for i in range(NX)], [u[i] for i in range(NU)], ps, self.opts, CASADI,
                        [wind[i] for i in range(3)])
            w = ca.vertcat(*wr.force_body, *wr.torque_body)
            if command_jacobians:
                outs = [w, ca.jacobian(w, u), ca.jacobian(w, wind)]
            else:
                outs = [w, ca.SX.zeros(6, 6), ca.SX.zeros(6, 3)]
            outs.append(ca.jacobian(w, theta) if self.free else ca.SX.zeros(6, 0))
            self._fun[key] = ca.Function("diag_wrench", [x, u, wind, theta], outs)
        return self._fun[key]

    def linearise(self, x: np.ndarray, u: np.ndarray, theta: np.ndarray | None = None,
                  command_jacobians: bool = True) -> Linearisation:
        """Wrench and Jacobians at states ``x`` (N, 15), commands ``u`` (N, 6).

        ``command_jacobians=False`` skips ``d_u`` and ``d_wind`` (returned as zeros).
        """
        n = x.shape[0]
        f = self._function(command_jacobians).map(n, "thread", 2)
        th = self.theta0 if theta is None else np.asarray(theta, dtype=float)
        w, ju, jw, jt = f(x.T, u.T, np.zeros((3, n)), np.tile(th.reshape(-1, 1), (1, n)))
        k = len(self.free)
        w = np.array(w).T
        ju = np.array(ju).T.reshape(n, NU, 6).transpose(0, 2, 1)
        jw = np.array(jw).T.reshape(n, 3, 6).transpose(0, 2, 1)
        jt = np.array(jt).T.reshape(n, k, 6).transpose(0, 2, 1) if k else np.zeros((n, 6, 0))
        return Linearisation(w, jt, ju, jw)

    # ------------------------------------------------------------------ output error
    def compiled(self) -> Any:
        return compiled_model(self.p, self.opts, free=self.free)

    def rollout_batch(self, x0: np.ndarray, u: np.ndarray, dt: float, theta: np.ndarray | None = None,
                      extra: np.ndarray | None = None) -> np.ndarray:
        """States (b, n, 15) from ``x0`` (b, 15) under ``u`` (b, n, 6) at step ``dt``."""
        cm = self.compiled()
        b = x0.shape[0]
        th = None if not self.free else np.tile(np.asarray(self.theta0 if theta is None else theta, dtype=float), (b, 1))
        xs, _sf, _rc = cm.rollout_batch(x0, u, dt, extra=extra, integrator="rk4-mid", theta=th)
        return xs

    def clamp_commands(self, u: np.ndarray) -> np.ndarray:
        """The simulator's command guard: motors 0..1, flaps within the limit."""
        a = self.p.actuators
        out = np.array(u, dtype=float, copy=True)
        out[..., 0:2] = np.clip(out[..., 0:2], 0.0, 1.0)
        out[..., 2:4] = np.clip(out[..., 2:4], -a.flap_limit_rad, a.flap_limit_rad)
        out[..., 4:6] = np.clip(out[..., 4:6], a.wing_angle_min_rad, a.wing_angle_max_rad)
        return out

    def wing_angles(self, t: np.ndarray, command: np.ndarray) -> np.ndarray:
        """Wing angles (N, 2) from the wing commands through the servo model (not measured)."""
        a = self.p.actuators
        if not a.has_collective_servo:
            return np.full((t.size, 2), a.hover_wing_angle_rad)
        th = np.empty((t.size, 2))
        th[0] = np.clip(command[0, 4:6], a.wing_angle_min_rad, a.wing_angle_max_rad)
        for i in range(1, t.size):
            dt = t[i] - t[i - 1]
            cmd = np.clip(command[i - 1, 4:6], a.wing_angle_min_rad, a.wing_angle_max_rad)
            rate = np.clip((cmd - th[i - 1]) / a.wing_time_constant_s, -a.wing_rate_limit_rad_s, a.wing_rate_limit_rad_s)
            th[i] = th[i - 1] + rate * dt
        return th


def with_parameters(p: VehicleParams, values: dict[str, float]) -> VehicleParams:
    """``p`` with ``group.key`` parameters replaced."""
    groups: dict[str, dict[str, float]] = {}
    for key, v in values.items():
        g, _, k = key.partition(".")
        groups.setdefault(g, {})[k] = float(v)
    return dataclasses.replace(p, **{g: replace(getattr(p, g), **kv) for g, kv in groups.items()})


def options_with(opts: ModelOptions, changes: dict[str, Any]) -> ModelOptions:
    return replace(opts, **changes)
