"""FT-b trajectory optimisation, Eq. (41), by multiple shooting with CasADi + IPOPT.

Problem (Sec. 3.3.1), free final time ``t_f``::

    min  t_f^2 + int_0^tf (1 + q_z^2) w_x^2 + w_y^2 + w_z^2 dt
    s.t. q_dot = 1/2 W(q)^T w            (Eqs. 41-42)
         ||q|| = 1,  q(0) = q_0,  q(t_f) = q_f
         |w_i| <= w_max_i,  |dw_i/dt| <= alpha_max_i   (actuator bounds, authority.py)

Frame of the optimisation. The problem is solved in the *target frame*: the ENU world
turned about z so that the target heading is north. There ``q_f = Rx(-pi/2)`` (the
fixed-wing attitude: body z north, body x east, body y down; attitude.cruise_attitude(0))
and ``q_0 = Rz(-yaw_init)``, where ``yaw_init`` is the initial heading minus the target
heading in the paper's convention (0 north, clockwise positive). Body rates do not
depend on the world frame, so one table serves every target heading; the weight q_z of
Eq. (41) is that of the target frame, which makes the problem mirror-symmetric about
yaw_init = 0 (see :func:`mirror`).

Transcription. N intervals of length h = t_f / N; the body rates are piecewise linear
between nodes (so linear interpolation in time of the tabulated nodes reproduces the
optimised control exactly); on each interval the quaternion is integrated by RK4 with
``substeps`` steps and projected back on ||q|| = 1 (the norm constraint of Eq. 41 is thus
held exactly at every node; RK4 drifts from it by O(h^5) between nodes). The end
condition is imposed as the vector part of ``q_f^* (x) q_N`` = 0 (three equations, not
four: q_N and q_f are both unit), with the sign of q_f chosen so that q_0 . q_f >= 0 (the
shorter way round; at yaw_init = +-pi the two ways are mirror images). The integral is
Simpson's rule per interval (exact for the w^2 terms of piecewise-linear rates).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np

from .attitude import angle_between, quat_about_x, quat_about_z, quat_conj, quat_mul, quaternion_rate
from .authority import RateBounds

Q_FINAL_TARGET_FRAME = quat_about_x(-math.pi / 2)


@dataclass(frozen=True)
class SolverSettings:
    """Transcription and IPOPT settings (stored in the table metadata)."""

    #: Shooting intervals.
    n_intervals: int = 40
    #: RK4 steps per interval.
    substeps: int = 2
    #: IPOPT convergence tolerance.
    tol: float = 1e-9
    max_iter: int = 300
    #: Bounds on the free final time, s.
    t_f_min_s: float = 0.2
    t_f_max_s: float = 8.0
    #: Also require w(0) = w(t_f) = 0 (not in Eq. 41, which leaves the end rates free; the
    #: craft is at rest after FT-a, so with this the rate-change bound shapes the start).
    rest_to_rest: bool = False

    def as_dict(self) -> dict:
        return {"n_intervals": self.n_intervals, "substeps": self.substeps, "tol": self.tol,
                "max_iter": self.max_iter, "t_f_min_s": self.t_f_min_s, "t_f_max_s": self.t_f_max_s,
                "rest_to_rest": self.rest_to_rest}


@dataclass(frozen=True)
class FtbSolution:
    """One optimal FT-b trajectory.

    Attributes
    ----------
    yaw_init_rad : float
        Initial heading minus target heading, paper convention (clockwise), rad.
    t_f_s : float
        Final time, s.
    t_s : ndarray (N+1,)
        Node times, s.
    omega_rad_s : ndarray (N+1, 3)
        Body rates at the nodes (piecewise linear between), body frame, rad/s.
    q_wxyz : ndarray (N+1, 4)
        Attitude at the nodes in the target frame (w, x, y, z), body -> target frame.
    cost : float
        Value of the objective of Eq. (41).
    converged : bool
        IPOPT reported success.
    status : str
        IPOPT return status.
    iterations : int
    solve_time_s : float
    """

    yaw_init_rad: float
    t_f_s: float
    t_s: np.ndarray
    omega_rad_s: np.ndarray
    q_wxyz: np.ndarray
    cost: float
    converged: bool
    status: str
    iterations: int = 0
    solve_time_s: float = 0.0
    terminal_error_rad: float = field(default=float("nan"))


def initial_attitude(yaw_init_rad: float) -> np.ndarray:
    """q_0 in the target frame: upright, heading ``yaw_init_rad`` (paper convention) from the target."""
    return quat_about_z(-yaw_init_rad)


def final_attitude(yaw_init_rad: float) -> np.ndarray:
    """q_f in the target frame, with its sign chosen so that q_0 . q_f >= 0 (the shorter way round)."""
    qf = Q_FINAL_TARGET_FRAME.copy()
    return qf if float(np.dot(initial_attitude(yaw_init_rad), qf)) >= 0.0 else -qf


def _rk4_interval(q: ca.SX, w0: ca.SX, w1: ca.SX, h: ca.SX, substeps: int) -> ca.SX:
    """Integrate q_dot = 1/2 W(q)^T w(t) over one interval, w linear from w0 to w1, then normalise."""
    dt = h / substeps

    def f(qq: ca.SX, s: float | ca.SX) -> ca.SX:
        w = w0 + (w1 - w0) * s
        return ca.vertcat(*quaternion_rate([qq[0], qq[1], qq[2], qq[3]], [w[0], w[1], w[2]]))

    for j in range(substeps):
        s0 = j / substeps
        ds = 1.0 / substeps
        k1 = f(q, s0)
        k2 = f(q + 0.5 * dt * k1, s0 + 0.5 * ds)
        k3 = f(q + 0.5 * dt * k2, s0 + 0.5 * ds)
        k4 = f(q + dt * k3, s0 + ds)
        q = q + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return q / ca.sqrt(ca.dot(q, q))


def _running_cost(q: ca.SX, w: ca.SX) -> ca.SX:
    return (1.0 + q[3] ** 2) * w[0] ** 2 + w[1] ** 2 + w[2] ** 2  # Eq. (41) integrand


@lru_cache(maxsize=8)
def _build(settings: SolverSettings, omega_max: tuple, alpha_max: tuple) -> tuple:
    n, m = settings.n_intervals, settings.substeps
    tf = ca.SX.sym("tf")
    W = ca.SX.sym("W", 3, n + 1)
    Q = ca.SX.sym("Q", 4, n)  # nodes 1..N; node 0 is the parameter q0
    q0 = ca.SX.sym("q0", 4)
    qf = ca.SX.sym("qf", 4)
    h = tf / n
    qs = [q0] + [Q[:, k] for k in range(n)]
    g, lbg, ubg = [], [], []
    cost = tf ** 2
    for k in range(n):
        q_next = _rk4_interval(qs[k], W[:, k], W[:, k + 1], h, m)
        g.append(qs[k + 1] - q_next)
        lbg += [0.0] * 4
        ubg += [0.0] * 4
        q_mid = qs[k] + qs[k + 1]
        q_mid = q_mid / ca.sqrt(ca.dot(q_mid, q_mid))
        w_mid = 0.5 * (W[:, k] + W[:, k + 1])
        cost = cost + h / 6.0 * (_running_cost(qs[k], W[:, k]) + 4 * _running_cost(q_mid, w_mid)
                                 + _running_cost(qs[k + 1], W[:, k + 1]))
        for i in range(3):  # |dw/dt| <= alpha: two linear inequalities per axis and interval
            dw = W[i, k + 1] - W[i, k]
            g.append(dw - alpha_max[i] * h)
            g.append(dw + alpha_max[i] * h)
            lbg += [-ca.inf, 0.0]
            ubg += [0.0, ca.inf]
    # q(t_f) = q_f: vector part of q_f^* (x) q_N vanishes; its scalar part stays positive.
    qn = qs[-1]
    qfw, qfv = qf[0], -qf[1:4]
    err = ca.vertcat(
        qfw * qn[1] + qfv[0] * qn[0] + qfv[1] * qn[3] - qfv[2] * qn[2],
        qfw * qn[2] - qfv[0] * qn[3] + qfv[1] * qn[0] + qfv[2] * qn[1],
        qfw * qn[3] + qfv[0] * qn[2] - qfv[1] * qn[1] + qfv[2] * qn[0],
    )
    scal = qfw * qn[0] - (qfv[0] * qn[1] + qfv[1] * qn[2] + qfv[2] * qn[3])
    g += [err, scal]
    lbg += [0.0, 0.0, 0.0, 0.0]
    ubg += [0.0, 0.0, 0.0, ca.inf]
    x = ca.vertcat(tf, ca.vec(W), ca.vec(Q))
    nlp = {"x": x, "f": cost, "g": ca.vertcat(*g), "p": ca.vertcat(q0, qf)}
    opts: dict[str, Any] = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": settings.tol,
            "ipopt.max_iter": settings.max_iter}
    solver = ca.nlpsol("ftb", "ipopt", nlp, opts)
    lbx = np.concatenate([[settings.t_f_min_s], np.tile(-np.asarray(omega_max), n + 1), np.full(4 * n, -1.5)])
    ubx = np.concatenate([[settings.t_f_max_s], np.tile(np.asarray(omega_max), n + 1), np.full(4 * n, 1.5)])
    if settings.rest_to_rest:
        for k in (0, n):  # W is stored column-major: node k occupies x[1 + 3k : 4 + 3k]
            lbx[1 + 3 * k:4 + 3 * k] = 0.0
            ubx[1 + 3 * k:4 + 3 * k] = 0.0
    return solver, np.array(lbg), np.array(ubg), lbx, ubx


def geodesic_guess(yaw_init_rad: float, n: int) -> tuple[float, np.ndarray, np.ndarray]:
    """Initial guess: constant body rate along the shortest rotation q_0 -> q_f (feasible for Eq. 41).

    The time is the optimum of ``T^2 + Theta^2 / T`` for the rotation angle Theta, T = (Theta^2/2)^(1/3).
    """
    q0 = initial_attitude(yaw_init_rad)
    qf = final_attitude(yaw_init_rad)
    rel = quat_mul(quat_conj(q0), qf)  # body-frame rotation q_0 -> q_f
    s = float(np.linalg.norm(rel[1:]))
    theta = 2.0 * math.atan2(s, float(rel[0]))
    axis = rel[1:] / s if s > 1e-12 else np.array([1.0, 0.0, 0.0])
    t_f = max((theta ** 2 / 2.0) ** (1.0 / 3.0), 0.3)
    omega = axis * theta / t_f
    tau = np.linspace(0.0, 1.0, n + 1)
    q = np.array([quat_mul(q0, np.concatenate([[math.cos(theta * a / 2)], math.sin(theta * a / 2) * axis]))
                  for a in tau])
    return t_f, np.tile(omega, (n + 1, 1)), q


def solve_ftb(yaw_init_rad: float, bounds: RateBounds, settings: SolverSettings = SolverSettings(),
              guess: FtbSolution | None = None) -> FtbSolution:
    """Solve Eq. (41) for one initial yaw.

    Parameters
    ----------
    yaw_init_rad : float
        Initial heading minus target heading, paper convention (0 north, clockwise), rad, in [-pi, pi].
    bounds : RateBounds
        Body-rate and rate-change bounds (:func:`thor_transition.authority.rate_bounds`).
    settings : SolverSettings
    guess : FtbSolution, optional
        Warm start (resampled if its grid differs); default the geodesic of :func:`geodesic_guess`.

    Returns
    -------
    FtbSolution
        ``converged`` is False when IPOPT did not succeed; the caller must not tabulate it.
    """
    n = settings.n_intervals
    solver, lbg, ubg, lbx, ubx = _build(settings, tuple(bounds.omega_max_rad_s), tuple(bounds.alpha_max_rad_s2))
    q0 = initial_attitude(yaw_init_rad)
    qf = final_attitude(yaw_init_rad)
    if guess is None:
        tf0, w0, qg = geodesic_guess(yaw_init_rad, n)
    else:
        tau = np.linspace(0.0, 1.0, n + 1)
        src = guess.t_s / guess.t_f_s
        tf0 = guess.t_f_s
        w0 = np.column_stack([np.interp(tau, src, guess.omega_rad_s[:, i]) for i in range(3)])
        qg = np.column_stack([np.interp(tau, src, guess.q_wxyz[:, i]) for i in range(4)])
        qg /= np.linalg.norm(qg, axis=1, keepdims=True)
    w0 = np.clip(w0, -np.asarray(bounds.omega_max_rad_s), np.asarray(bounds.omega_max_rad_s))
    if settings.rest_to_rest:
        w0 = w0 * np.sin(np.linspace(0.0, math.pi, n + 1))[:, None] * (math.pi / 2)  # same rotation, zero ends
    x0 = np.concatenate([[tf0], w0.reshape(-1), qg[1:].reshape(-1)])
    t0 = time.perf_counter()
    res = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=np.concatenate([q0, qf]))
    elapsed = time.perf_counter() - t0
    st = solver.stats()
    xs = np.array(res["x"]).ravel()
    t_f = float(xs[0])
    omega = xs[1:1 + 3 * (n + 1)].reshape(n + 1, 3)
    q = np.vstack([q0, xs[1 + 3 * (n + 1):].reshape(n, 4)])
    return FtbSolution(
        yaw_init_rad=float(yaw_init_rad), t_f_s=t_f, t_s=np.linspace(0.0, t_f, n + 1), omega_rad_s=omega,
        q_wxyz=q, cost=float(res["f"]), converged=bool(st["success"]), status=str(st["return_status"]),
        iterations=int(st.get("iter_count", 0)), solve_time_s=elapsed,
        terminal_error_rad=angle_between(q[-1], qf),
    )


def mirror(sol: FtbSolution) -> FtbSolution:
    """The solution for ``-yaw_init`` by the mirror symmetry of Eq. (41) in the target frame.

    Reflecting the world in its x = 0 plane (east <-> west, the target heading north kept)
    and the body in its x = 0 plane (port <-> starboard) maps the attitude
    R -> M R M with M = diag(-1, 1, 1): a rotation about axis a becomes one about
    (a_x, -a_y, -a_z), so q = (w, x, y, z) -> (w, x, -y, -z); body rates, a pseudovector,
    become -M w = (w_x, -w_y, -w_z). q_0(yaw) -> q_0(-yaw), q_f -> q_f, q_z^2 and the cost
    are unchanged, so the image of an optimum is an optimum.
    """
    return FtbSolution(
        yaw_init_rad=-sol.yaw_init_rad, t_f_s=sol.t_f_s, t_s=sol.t_s.copy(),
        omega_rad_s=sol.omega_rad_s * np.array([1.0, -1.0, -1.0]),
        q_wxyz=sol.q_wxyz * np.array([1.0, 1.0, -1.0, -1.0]), cost=sol.cost, converged=sol.converged,
        status=sol.status, iterations=sol.iterations, solve_time_s=sol.solve_time_s,
        terminal_error_rad=sol.terminal_error_rad,
    )
