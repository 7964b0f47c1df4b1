"""FT-b optimisation (Eq. 41): kinematics of Eq. (42), conventions, symmetry, convergence, bounds."""
from __future__ import annotations

import math
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

from thor_dynamics.model import quaternion_derivative
from thor_transition.attitude import (angle_between, cruise_attitude, enu_yaw_from_paper_heading, nearest_upright,
                                      paper_heading_from_enu_yaw, paper_heading_of_upright, quat_about_x, quat_mul,
                                      quaternion_rate, rotate, tilt_of, upright_from_paper_heading, w_matrix, wrap_pi)
from thor_transition.authority import NoTransitionError, RateBounds, rate_bounds
from thor_transition.optimize import SolverSettings, final_attitude, initial_attitude, mirror, solve_ftb
from thor_transition.tables import BuildError, build_table


@pytest.fixture(scope="module")
def bounds(mini):
    return rate_bounds(mini)


def _integrate_piecewise_linear(sol, substeps: int = 50) -> np.ndarray:
    """Integrate the optimal rates with a much finer RK4 than the transcription (independent check)."""
    q = sol.q_wxyz[0].copy()
    for k in range(len(sol.t_s) - 1):
        h = (sol.t_s[k + 1] - sol.t_s[k]) / substeps
        for j in range(substeps):
            def w(s):
                return sol.omega_rad_s[k] + (sol.omega_rad_s[k + 1] - sol.omega_rad_s[k]) * s
            s0, ds = j / substeps, 1.0 / substeps
            f = lambda qq, s: 0.5 * quat_mul(qq, np.concatenate([[0.0], w(s)]))  # noqa: E731
            k1 = f(q, s0)
            k2 = f(q + 0.5 * h * k1, s0 + ds / 2)
            k3 = f(q + 0.5 * h * k2, s0 + ds / 2)
            k4 = f(q + h * k3, s0 + ds)
            q = q + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            q /= np.linalg.norm(q)
    return q


def test_eq42_w_matrix_is_the_hamilton_product_for_body_rates():
    q = ca.SX.sym("q", 4)
    w = ca.SX.sym("w", 3)
    paper = ca.vertcat(*quaternion_rate([q[i] for i in range(4)], [w[i] for i in range(3)]))
    hamilton = ca.vertcat(*quaternion_derivative([q[i] for i in range(4)], [w[i] for i in range(3)]))
    # Both sides are bilinear in (q, w): they are identical iff their mixed second derivative,
    # a constant, is; it must not depend on q or w, and must vanish.
    mixed = ca.jacobian(ca.vec(ca.jacobian(paper - hamilton, w)), q)
    assert not ca.depends_on(mixed, ca.vertcat(q, w))
    assert np.all(np.array(ca.evalf(mixed)) == 0.0)
    assert np.any(np.array(ca.evalf(ca.jacobian(ca.vec(ca.jacobian(paper, w)), q))) != 0.0)
    rng = np.random.default_rng(3)
    for _ in range(20):
        qq = rng.normal(size=4)
        qq /= np.linalg.norm(qq)
        ww = rng.normal(size=3)
        ref = 0.5 * quat_mul(qq, np.concatenate([[0.0], ww]))
        assert np.allclose(quaternion_rate(qq, ww), ref, atol=1e-14)
        # W(q) q = 0: the norm is invariant under Eq. (41)'s dynamics
        assert np.allclose(np.array(w_matrix(qq)) @ qq, 0.0, atol=1e-14)


def test_heading_conventions_and_cruise_attitude():
    # paper 0 = north, pi/2 = east; ENU yaw from east counter-clockwise
    assert enu_yaw_from_paper_heading(0.0) == pytest.approx(math.pi / 2)
    assert enu_yaw_from_paper_heading(math.pi / 2) == pytest.approx(0.0)
    for h in np.linspace(-3.0, 3.0, 13):
        assert paper_heading_from_enu_yaw(enu_yaw_from_paper_heading(h)) == pytest.approx(h)
        assert paper_heading_of_upright(upright_from_paper_heading(h)) == pytest.approx(h)
    qf = cruise_attitude(math.pi / 2)  # toward east (Fig. 23's target)
    assert np.allclose(rotate(qf, [0, 0, 1]), [1, 0, 0], atol=1e-12)  # roll axis forward = east
    assert np.allclose(rotate(qf, [1, 0, 0]), [0, -1, 0], atol=1e-12)  # starboard = south
    assert np.allclose(rotate(qf, [0, 1, 0]), [0, 0, -1], atol=1e-12)  # body y down
    # pitching forward about body x from upright at the same heading gives q_f (the FT-b rotation)
    for h in (-2.0, 0.3, 1.7):
        q = quat_mul(upright_from_paper_heading(h), quat_about_x(-math.pi / 2))
        assert angle_between(q, cruise_attitude(h)) < 1e-12
    assert wrap_pi(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    tilted = quat_mul(upright_from_paper_heading(0.8), quat_about_x(0.4))
    assert tilt_of(tilted) == pytest.approx(0.4)
    up = nearest_upright(tilted)
    assert tilt_of(up) < 1e-9 and paper_heading_of_upright(up) == pytest.approx(0.8)


def test_rate_bounds_from_the_mini_actuators(mini, spartan):
    b = rate_bounds(mini)
    assert all(w > 1.0 for w in b.omega_max_rad_s)
    assert 0.2 < b.trim_throttle < 0.8
    # the bang-bang bound: omega_max^2 = alpha * pi/2
    assert np.allclose(np.square(b.omega_max_rad_s), np.array(b.alpha_max_rad_s2) * math.pi / 2)
    half = rate_bounds(mini, share=0.25)
    assert all(h < f for h, f in zip(half.omega_max_rad_s, b.omega_max_rad_s))
    with pytest.raises(NoTransitionError, match="no collective servo"):
        rate_bounds(spartan)


@pytest.mark.parametrize("yaw", [0.0, 0.9, 2.4, math.pi])
def test_solution_converges_and_reaches_q_f_when_integrated(yaw, bounds):
    sol = solve_ftb(yaw, bounds)
    assert sol.converged, sol.status
    assert np.allclose(np.linalg.norm(sol.q_wxyz, axis=1), 1.0, atol=1e-12)
    q_end = _integrate_piecewise_linear(sol)
    assert math.degrees(angle_between(q_end, final_attitude(yaw))) < 0.05
    assert np.all(np.abs(sol.omega_rad_s) <= np.array(bounds.omega_max_rad_s) + 1e-7)
    assert 0.5 < sol.t_f_s < 3.0
    # starting upright, the attitude of a yaw-only deviation needs yaw rate; a pure pitch needs none
    if yaw == 0.0:
        assert np.max(np.abs(sol.omega_rad_s[:, 1:])) < 1e-6 and np.all(sol.omega_rad_s[:, 0] < 0)


def test_directly_solved_negative_yaw_matches_its_mirror(bounds):
    pos = solve_ftb(1.1, bounds)
    neg = solve_ftb(-1.1, bounds)
    m = mirror(pos)
    assert neg.converged and pos.converged
    assert m.yaw_init_rad == -1.1
    assert neg.t_f_s == pytest.approx(m.t_f_s, rel=1e-6)
    assert neg.cost == pytest.approx(m.cost, rel=1e-8)
    assert np.allclose(neg.omega_rad_s, m.omega_rad_s, atol=1e-5)
    assert np.allclose(neg.q_wxyz, m.q_wxyz, atol=1e-6)
    assert np.max(np.abs(pos.omega_rad_s[:, 2])) > 0.3  # not trivially symmetric


@pytest.mark.parametrize("yaw", [0.6, 2.6])
def test_halving_the_step_changes_the_optimum_by_less_than_one_percent(yaw, bounds):
    coarse = solve_ftb(yaw, bounds, SolverSettings(n_intervals=40))
    fine = solve_ftb(yaw, bounds, SolverSettings(n_intervals=80))
    assert coarse.converged and fine.converged
    assert abs(coarse.cost - fine.cost) / fine.cost < 0.01
    assert abs(coarse.t_f_s - fine.t_f_s) / fine.t_f_s < 0.01


def test_an_active_rate_bound_is_respected_and_costs_time(bounds):
    free = solve_ftb(0.3, bounds)
    tight = RateBounds((0.9, *bounds.omega_max_rad_s[1:]), bounds.alpha_max_rad_s2)
    limited = solve_ftb(0.3, tight)
    assert limited.converged
    assert np.max(np.abs(limited.omega_rad_s[:, 0])) <= 0.9 + 1e-7
    assert np.max(np.abs(free.omega_rad_s[:, 0])) > 1.2
    assert limited.t_f_s > free.t_f_s + 0.3


def test_a_solve_that_does_not_converge_is_reported_by_yaw(mini):
    with pytest.raises(BuildError) as exc:
        build_table(mini, n_yaw=3, settings=SolverSettings(n_intervals=10, max_iter=1))
    assert len(exc.value.failed_yaws_rad) >= 1
    assert "did not converge" in str(exc.value) and "no table written" in str(exc.value)
    assert f"{exc.value.failed_yaws_rad[0]:.4f} rad" in str(exc.value)


def test_initial_and_final_attitudes_in_the_target_frame():
    assert np.allclose(initial_attitude(0.0), [1, 0, 0, 0])
    # yaw_init > 0: the craft faces clockwise of the target (e.g. east of a north target)
    assert np.allclose(rotate(initial_attitude(math.pi / 2), [0, 1, 0]), [1, 0, 0], atol=1e-12)
    assert np.dot(initial_attitude(3.0), final_attitude(3.0)) >= 0
    assert angle_between(final_attitude(1.0), cruise_attitude(0.0)) < 1e-12


def test_cores_import_without_rclpy():
    code = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'rclpy' or name.startswith('rclpy.'):\n"
        "            raise ImportError('blocked')\n"
        "sys.meta_path.insert(0, Block())\n"
        "import thor_transition.sequencer, thor_transition.tables, thor_transition.optimize, thor_transition.plots\n"
        "import thor_transition.tables_cli, thor_transition.bench\n"
        "print('ok')\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "ok"


def test_rest_to_rest_option_starts_and_ends_at_rest_within_the_rate_change_bound(bounds):
    sol = solve_ftb(1.2, bounds, SolverSettings(rest_to_rest=True))
    assert sol.converged, sol.status
    assert np.allclose(sol.omega_rad_s[[0, -1]], 0.0)
    slope = np.abs(np.diff(sol.omega_rad_s, axis=0)) / np.diff(sol.t_s)[:, None]
    assert np.all(slope <= np.array(bounds.alpha_max_rad_s2) + 1e-6)
    assert math.degrees(angle_between(_integrate_piecewise_linear(sol), final_attitude(1.2))) < 0.05
    assert sol.t_f_s > solve_ftb(1.2, bounds).t_f_s  # starting from rest costs time


def test_q_f_toward_east_is_the_documented_quaternion():
    assert np.allclose(cruise_attitude(math.pi / 2), [0.5, -0.5, 0.5, -0.5])
