"""The cheap whole-flight controller (issue 14, item 4) answers as the one before it.

``data/full_flight_controller_trace.npz`` is the recorded input and output of the
``full_flight`` controller at commit 62b8217 (before the speed work): 20 s of the headless
flight, seed 1 (HOVER, FT_A, FT_B, the cruise capture, CRUISE and the orbit switch), made
with ``thor-control-bench --record-trace``. Replayed open loop (the commands act on nothing),
today's controller must give the same commands and modes. The law changed for the cruise
hand-over after that commit is switched back by ``LEGACY_PLAN`` (the gains of then).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from thor_dynamics.model import ModelOptions
from thor_dynamics.params import load_vehicle
from thor_dynamics.scenarios import find_scenario

TRACE = Path(__file__).parent / "data" / "full_flight_controller_trace.npz"


@pytest.fixture(scope="module")
def mini():
    return load_vehicle("mini")


def _legacy_flight(p):
    from thor_control import scenarios as cs
    from thor_control.flight import build_transition_flight, legacy_cruise_plan

    sc = find_scenario("full_flight")
    x0 = sc.initial_state(p)
    return build_transition_flight(p, x0, cs.FULL_FLIGHT_HEADING_RAD,
                                   legacy_cruise_plan(orbit_after_s=cs.FULL_FLIGHT_ORBIT_AFTER_S,
                                                      orbit_radius_m=cs.FULL_FLIGHT_ORBIT_RADIUS_M),
                                   opts=ModelOptions())


def test_full_flight_controller_gives_the_recorded_commands(mini):
    from thor_control.replay import ControllerTrace, replay

    trace = ControllerTrace.load(TRACE)
    assert len(trace.t) == 5000 and set(trace.modes) == {"HOVER", "FT_A", "FT_B", "CRUISE"}
    u, modes, _ = replay(_legacy_flight(mini), trace)
    assert list(modes) == list(trace.modes)
    for m in ("HOVER", "FT_A", "FT_B", "CRUISE"):
        sel = trace.modes == m
        assert np.max(np.abs(u[sel] - trace.commands[sel])) < 1e-9, m


@pytest.mark.parametrize("kind", ["ft_a", "cruise"])
def test_allocator_fast_path_equals_the_least_squares_it_replaces(mini, kind):
    """On random demands (certified cells or not, saturating or not), the allocation equals
    the plain weighted lstsq-with-clipping loop of before."""
    from thor_control.ft_a import AllocationWeights, ControlAllocator, EffectivenessTable

    if kind == "ft_a":
        table = EffectivenessTable.build(mini, wing_angles_rad=[0.262, 0.9, 1.5708], omegas_rad_s=[0.0, 15.0, 33.0])
        weights, spin, thrust = (1.0, 100.0, 100.0, 3.0), 36.0, (2.0, 12.0)
    else:
        table = EffectivenessTable.build(mini, wing_angles_rad=[1.52, 1.62], omegas_rad_s=[-3.0, 0.0, 3.0],
                                         airspeed_m_s=4.0)
        weights, spin, thrust = (1.0, 30.0, 30.0, 30.0), 4.0, (0.2, 8.0)
    alloc = ControlAllocator(table, mini.actuators.flap_limit_rad, AllocationWeights(weights))
    rng = np.random.default_rng(3)
    lo = np.array([0.0, 0.0, -mini.actuators.flap_limit_rad, -mini.actuators.flap_limit_rad])
    hi = -lo
    hi[:2] = 1.0
    sw = np.sqrt(np.array(alloc.weights.weights))
    n_sat = 0
    for _ in range(300):
        wing = rng.uniform(table.wing_angles_rad[0], table.wing_angles_rad[-1])
        om = rng.uniform(-spin, spin)
        d = np.array([rng.uniform(*thrust), *rng.normal(0.0, 0.3 if kind == "ft_a" else 1.0, 3)])
        w0, b = table.at(wing, om)
        target = d - w0 + b @ table.u_ref
        u = np.zeros(4)
        free = np.ones(4, dtype=bool)
        for _ in range(4):  # the loop of before, verbatim
            rhs = target - b[:, ~free] @ u[~free]
            sol, *_ = np.linalg.lstsq(sw[:, None] * b[:, free], sw * rhs, rcond=1e-6)
            u[free] = sol
            over = free & ((u < lo) | (u > hi))
            u = np.clip(u, lo, hi)
            if not np.any(over):
                break
            free &= ~over
            if not np.any(free):
                break
        got = alloc.update(d, wing, om)
        np.testing.assert_allclose(got, u, rtol=0, atol=1e-10)
        n_sat += bool(np.any(np.isclose(u, lo) | np.isclose(u, hi)))
    assert n_sat > 20  # the clipping passes were exercised
    certified = set(alloc._certified.values())
    assert certified == ({False} if kind == "ft_a" else {True})  # the LU path on the cruise table


def test_lookup_stacks_equal_the_bilinear_formula(mini):
    from thor_control.ft_a import EffectivenessTable

    table = EffectivenessTable.build(mini, wing_angles_rad=[1.52, 1.62], omegas_rad_s=[-3.0, 0.0, 3.0], airspeed_m_s=8.0)
    for om in (-4.0, -3.0, -1.2, 0.0, 0.7, 3.0, 5.0):
        w0, b = table.at(1.5708, om)
        c0, b2, _ = table.affine_at(1.5708, om)
        o = min(max(om, -3.0), 3.0)
        i = 0 if o < 0 else 1
        f = (o - table.omegas_rad_s[i]) / 3.0
        g = (1.5708 - 1.52) / 0.1
        bb = table.b
        want_b = ((1 - g) * ((1 - f) * bb[0, i] + f * bb[0, i + 1]) + g * ((1 - f) * bb[1, i] + f * bb[1, i + 1]))
        np.testing.assert_allclose(b, want_b, atol=1e-12)
        np.testing.assert_allclose(b2, want_b, atol=1e-12)
        np.testing.assert_allclose(c0, w0 - b @ table.u_ref, atol=1e-12)


def test_cruise_attitude_scalar_form_matches_the_rotation_matrix(mini):
    from thor_control.cruise import cruise_attitude, quat_from_matrix

    rng = np.random.default_rng(5)
    for _ in range(200):
        course, pitch, bank = rng.uniform(-math.pi, math.pi), rng.uniform(-1.2, 1.2), rng.uniform(-0.6, 0.6)
        f = np.array([math.cos(pitch) * math.cos(course), math.cos(pitch) * math.sin(course), math.sin(pitch)])
        up = np.array([0.0, 0.0, 1.0]) - math.sin(pitch) * f
        up /= np.linalg.norm(up)
        right = np.cross(f, up)
        y_b = -(math.cos(bank) * up + math.sin(bank) * right)
        r = np.column_stack([np.cross(y_b, f), y_b, f])
        q = cruise_attitude(course, pitch, bank)
        assert q[0] >= 0 and abs(np.linalg.norm(q) - 1) < 1e-12
        np.testing.assert_allclose(quat_from_matrix(r), q, atol=1e-12)
        w, x, y, z = q
        r_q = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
        np.testing.assert_allclose(r_q, r, atol=1e-12)
