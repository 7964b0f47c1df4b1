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


@pytest.mark.filterwarnings("ignore:invalid value encountered in solve1:RuntimeWarning")
@pytest.mark.parametrize("private", [True, False], ids=["gufunc", "public fallback"])
def test_lu_solve_equals_numpy_solve(private, monkeypatch):
    """The gufunc call of the allocator's LU pass gives np.linalg.solve's values bit for bit,
    one matrix or a stack, and a singular matrix still raises LinAlgError; so does the public
    call it falls back to on a numpy without the private gufunc."""
    from thor_control import ft_a
    from thor_control.ft_a import lu_solve

    assert ft_a._solve1 is not None  # the pinned numpy has it
    if not private:
        monkeypatch.setattr(ft_a, "_solve1", None)

    rng = np.random.default_rng(11)
    for _ in range(200):
        b = rng.normal(size=(4, 4))
        t = rng.normal(size=4)
        assert np.array_equal(lu_solve(b, t), np.linalg.solve(b, t))
        bs, ts = rng.normal(size=(2, 4, 4)), rng.normal(size=(2, 4))
        got = lu_solve(bs, ts)
        assert np.array_equal(got[0], np.linalg.solve(bs[0], ts[0])) and np.array_equal(got[1], np.linalg.solve(bs[1], ts[1]))
    with pytest.raises(np.linalg.LinAlgError):
        lu_solve(np.zeros((4, 4)), np.ones(4))
    with pytest.raises(np.linalg.LinAlgError):
        lu_solve(np.stack([np.eye(4), np.zeros((4, 4))]), np.ones((2, 4)))


def _reference_scheduled_update(al, demand, wing, om, airspeed, throttle=None):
    """SpeedScheduledAllocation.update as it was before the one-pass blend (commit 50fd753):
    per speed the throttle blend, then the bilinear one, 18 numpy operations; each speed's
    allocation solved on its own with np.linalg.solve."""
    from bisect import bisect_left

    def solve(alloc, d, c0, b, certified):  # ControlAllocator._solve of before, verbatim
        st = alloc.status
        lo, hi, sw = alloc._lo, alloc._hi, alloc._sw
        target = np.array(d) - c0
        u = [0.0, 0.0, 0.0, 0.0]
        u_a = None
        free = [True, True, True, True]
        for n_pass in range(4):
            idx = [i for i in range(4) if free[i]]
            if n_pass == 0 and certified:
                sol_a = np.linalg.solve(b, target)
                sol = sol_a.tolist()
                if all(lo_i <= v <= hi_i for v, lo_i, hi_i in zip(sol, lo, hi)):
                    u, u_a = sol, sol_a
                    break
            elif len(idx) == 4:
                sol = np.linalg.lstsq(sw[:, None] * b, sw * target, rcond=1e-6)[0].tolist()
            else:
                fixed = [i for i in range(4) if not free[i]]
                rhs = target - b[:, fixed] @ np.array([u[i] for i in fixed])
                sol = np.linalg.lstsq(sw[:, None] * b[:, idx], sw * rhs, rcond=1e-6)[0].tolist()
            over = []
            for i, v in zip(idx, sol):
                if v < lo[i]:
                    over.append(i)
                    v = lo[i]
                elif v > hi[i]:
                    over.append(i)
                    v = hi[i]
                u[i] = v
            if not over:
                break
            for i in over:
                free[i] = False
            if not any(free):
                break
        if u_a is None:
            u_a = np.array(u)
        achieved = (c0 + b @ u_a).tolist()
        st.command = tuple(u)
        st.achieved = tuple(achieved)
        pos, neg = [False] * 4, [False] * 4
        for i in range(4):
            m = d[i] - achieved[i]
            tol = 1e-6 + 1e-3 * abs(d[i])
            pos[i], neg[i] = m > tol, m < -tol
        st.saturated_pos, st.saturated_neg = tuple(pos), tuple(neg)
        return u_a

    if throttle is not None and math.isfinite(throttle):
        al.last_throttle = float(throttle)
    speeds = al._speed_list
    v = min(max(airspeed, speeds[0]), speeds[-1]) if math.isfinite(airspeed) else speeds[0]
    k = min(max(bisect_left(speeds, v) - 1, 0), len(speeds) - 2)
    a = (v - speeds[k]) / (speeds[k + 1] - speeds[k])
    pairs = [(k, 1.0 - a), (k + 1, a)]
    d = tuple(float(x) for x in demand)
    idx = [i for i, _ in pairs]
    ti, tf, oi, of = al.tables[0][0].cell(wing, om)
    sub = al._stack[idx[0]:idx[-1] + 1, :, ti:ti + 2, oi:oi + 2]
    if len(al._thr_list) == 1:
        key = (ti, oi)
        sub = sub[:, 0]
    else:
        kt, at = al._throttle_bracket(al.last_throttle)
        key = (kt, ti, oi)
        sub = (1.0 - at) * sub[:, kt] + at * sub[:, kt + 1]
    lo = sub[:, 0, 0] * (1 - of) + sub[:, 0, 1] * of
    hi = sub[:, 1, 0] * (1 - of) + sub[:, 1, 1] * of
    vv = lo * (1 - tf) + hi * tf
    u = [0.0, 0.0, 0.0, 0.0]
    sp, sn = [False] * 4, [False] * 4
    for j, (i, wgt) in enumerate(pairs):
        alloc = al.allocators[i]
        alloc.status.invalid_input = False
        ui = solve(alloc, d, vv[j, :4], vv[j, 4:].reshape(4, 4), alloc._certified[key]).tolist()
        u = [u[m] + wgt * ui[m] for m in range(4)]
        if wgt > 0.0:
            st = alloc.status
            sp = [s or b for s, b in zip(sp, st.saturated_pos)]
            sn = [s or b for s, b in zip(sn, st.saturated_neg)]
    al.saturated_pos, al.saturated_neg = tuple(sp), tuple(sn)
    if math.isfinite(u[0]) and math.isfinite(u[1]):
        al.last_throttle = 0.5 * (u[0] + u[1])
    return np.array(u)


@pytest.mark.parametrize("throttles", [(0.5,), (0.2, 0.5, 0.8)])
def test_speed_scheduled_allocation_equals_the_per_speed_reference(mini, throttles):
    """The one-pass blend of both speeds and their one LU call give the commands, saturation
    flags and throttle memory of the per-speed code of before, bit for bit (saturating or not)."""
    from thor_control.ft_a import AllocationWeights
    from thor_control.ft_b import SpeedScheduledAllocation

    speeds = (0.0, 6.0, 12.0)
    weights = AllocationWeights((1.0, 30.0, 30.0, 30.0))
    fast = SpeedScheduledAllocation(mini, speeds, weights, throttles)
    ref = SpeedScheduledAllocation(mini, speeds, weights, throttles)
    wing = mini.actuators.cruise_wing_angle_rad
    rng = np.random.default_rng(7)
    n_sat = 0
    for _ in range(400):
        d = np.array([rng.uniform(0.5, 9.0), *rng.normal(0.0, 0.6, 3)])
        om, v = rng.uniform(-4.0, 4.0), rng.uniform(-1.0, 14.0)
        w = wing + rng.uniform(-0.06, 0.06)
        thr = rng.uniform(0.0, 1.0) if rng.uniform() < 0.3 else None
        got = fast.update(d, w, om, v, thr)
        want = _reference_scheduled_update(ref, d, w, om, v, thr)
        assert np.array_equal(got, want)
        assert fast.saturated_pos == ref.saturated_pos and fast.saturated_neg == ref.saturated_neg
        assert fast.last_throttle == ref.last_throttle
        assert [a.status for a in fast.allocators] == [a.status for a in ref.allocators]
        n_sat += any(fast.saturated_pos) or any(fast.saturated_neg)
    assert n_sat > 20


def test_ft_b_float_cores_equal_the_numpy_calls_they_replace():
    """The FT-b follower's cross product on floats is np.cross bit for bit, its clamp is
    np.clip's (signed zeros and NaN too)."""
    from thor_control.ft_a import _cross3
    from thor_control.ft_b import _clip

    rng = np.random.default_rng(13)
    for _ in range(500):
        a, b = rng.normal(size=3) * 10.0 ** rng.integers(-6, 3), rng.normal(size=3)
        assert np.array_equal(np.array(_cross3(a.tolist(), b.tolist())), np.cross(a, b))
    lim = np.array([4.0, 6.0, 6.0])
    x = np.concatenate([rng.normal(0.0, 8.0, 300), [0.0, -0.0, math.nan, 4.0, -4.0, math.inf, -math.inf]])
    lo, hi = np.resize(-lim, x.size), np.resize(lim, x.size)
    got, want = _clip(x, lo, hi), np.clip(x, lo, hi)
    assert np.array_equal(got, want, equal_nan=True) and np.array_equal(np.signbit(got), np.signbit(want))


COMMANDS_C527B0F = Path(__file__).parent / "data" / "full_flight_commands_c527b0f.npz"


def test_full_flight_controller_gives_the_commands_of_c527b0f(mini):
    """Today's ``full_flight`` controller (the scenario's, not LEGACY_PLAN) replayed on the
    recorded trace gives the commands and modes it gave at commit c527b0f, before the float
    cores of the cruise tick, bit for bit (``data/full_flight_commands_c527b0f.npz``: that
    commit's ``replay(sc.controller(...), trace)``). Bit for bit on the machine that wrote the
    file; elsewhere OpenBLAS may pick other kernels (fused multiply-adds) for the same pinned
    version, so the check is to 1e-9 relative: a change of law must rewrite the file, a speed
    change must not. (Bit-identity of each float core is checked in-run by the tests below.)"""
    from thor_control.replay import ControllerTrace, replay

    trace = ControllerTrace.load(TRACE)
    sc = find_scenario("full_flight")
    u, modes, _ = replay(sc.controller(mini, ModelOptions(), sc.initial_state(mini)), trace)
    with np.load(COMMANDS_C527B0F) as z:
        want, want_modes = z["commands"], z["modes"].astype(str)
    assert list(modes) == list(want_modes)
    bad = np.nonzero(~np.isclose(u, want, rtol=1e-9, atol=1e-12).all(axis=1))[0]
    assert bad.size == 0, (f"{bad.size} ticks differ, first at {bad[0]} ({modes[bad[0]]}): "
                           f"max |diff| {np.max(np.abs(u - want)):.3g}")


def test_cruise_interp_equals_np_interp():
    """cruise.interp gives np.interp's value bit for bit: inside, on the grid points, at and
    past both ends, NaN, a flat segment, the trim schedule's own grid."""
    from thor_control.cruise import interp

    rng = np.random.default_rng(17)
    grids = [(tuple(np.arange(6.0, 16.0)), tuple(rng.uniform(0.4, 0.7, 10))),
             ((0.0, 1.0), (2.0, 2.0)), ((-1.0, 0.5, 3.0), (1e300, -1e300, 0.0))]
    for _ in range(50):
        xp = np.sort(rng.normal(0.0, 5.0, rng.integers(2, 12)))
        if np.all(np.diff(xp) > 0):
            grids.append((tuple(xp.tolist()), tuple(rng.normal(0.0, 3.0, xp.size).tolist())))
    n = 0
    for xp, fp in grids:
        xs = list(rng.uniform(xp[0] - 2.0, xp[-1] + 2.0, 40)) + list(xp) + [math.nan, math.inf, -math.inf]
        for x in xs:
            got, want = interp(float(x), xp, fp), float(np.interp(float(x), xp, fp))
            assert got == want or (math.isnan(got) and math.isnan(want)), (x, xp, fp)
            assert math.copysign(1.0, got) == math.copysign(1.0, want)
            n += 1
    assert n > 2000


@pytest.mark.parametrize("private", [True, False], ids=["gufunc", "public fallback"])
def test_lstsq_solve_equals_numpy_lstsq(private, monkeypatch):
    """ft_a.lstsq_solve (the clipping passes' weighted lstsq) is np.linalg.lstsq's solution bit
    for bit, square, tall and rank-deficient, through the private gufunc or without it."""
    from thor_control import ft_a
    from thor_control.ft_a import lstsq_solve

    assert ft_a._lstsq is not None  # the pinned numpy has it
    if not private:
        monkeypatch.setattr(ft_a, "_lstsq", None)
    rng = np.random.default_rng(19)
    for _ in range(300):
        ncol = int(rng.integers(1, 5))
        a = rng.normal(size=(4, ncol)) * np.sqrt(np.array([1.0, 30.0, 30.0, 30.0]))[:, None]
        if ncol > 1 and rng.uniform() < 0.2:
            a[:, -1] = a[:, 0]  # rank-deficient: rcond truncates
        rhs = rng.normal(size=4)
        assert lstsq_solve(a, rhs, 1e-6) == np.linalg.lstsq(a, rhs, rcond=1e-6)[0].tolist()


def _reference_rate_update(rc, rate, rate_sp, dt_s, saturated_pos, saturated_neg):
    """RateController.update as it was at c527b0f (the per-axis loop), verbatim."""
    g, st = rc.gains, rc.status
    w = tuple(float(v) for v in rate)
    sp = tuple(float(v) for v in rate_sp)
    if not all(map(math.isfinite, w + sp)):
        st.invalid_input = True
        st.invalid_count += 1
        return np.array(st.output)
    st.invalid_input = False
    if not math.isfinite(dt_s) or dt_s < g.dt_min_s or dt_s > g.dt_max_s:
        st.dt_clamped_count += 1
        dt_s = g.dt_min_s if not math.isfinite(dt_s) or dt_s < g.dt_min_s else g.dt_max_s
    last = rc._last_rate
    rc._last_rate = w
    integ = rc._i
    out = [0.0, 0.0, 0.0]
    e = [0.0, 0.0, 0.0]
    per_axis = tuple(zip(g.kp, g.ki, g.kd, g.ff, [lim / ki if ki > 0 else 0.0 for lim, ki in zip(g.integral_limit, g.ki)]))
    for i, (kp, ki, kd, ff, lim) in enumerate(per_axis):
        ei = sp[i] - w[i]
        e[i] = ei
        di = ei * dt_s
        if (di > 0 and saturated_pos[i]) or (di < 0 and saturated_neg[i]):
            di = 0.0
        integ[i] = min(max(integ[i] + di, -lim), lim)
        acc = 0.0 if last is None else (w[i] - last[i]) / dt_s
        out[i] = kp * ei + ki * integ[i] - kd * acc + ff * sp[i]
    st.output = (out[0], out[1], out[2])
    st.integral = (integ[0], integ[1], integ[2])
    st.error = (e[0], e[1], e[2])
    return np.array(out)


def _reference_attitude_update(ac, q, q_sp, dt_s, yaw_rate_ff=0.0):
    """AttitudeController.update as it was at c527b0f (the rate setpoint on a list), verbatim."""
    from thor_control.ft_a import _from_two, _qmul, _qrot

    st, g = ac.status, ac.gains
    qa, qb = tuple(map(float, q)), tuple(map(float, q_sp))
    na = math.sqrt(qa[0] * qa[0] + qa[1] * qa[1] + qa[2] * qa[2] + qa[3] * qa[3])
    nb = math.sqrt(qb[0] * qb[0] + qb[1] * qb[1] + qb[2] * qb[2] + qb[3] * qb[3])
    if not (math.isfinite(na) and math.isfinite(nb) and math.isfinite(yaw_rate_ff) and na > 0 and nb > 0):
        st.invalid_input = True
        st.invalid_count += 1
        return np.array(st.rate_sp)
    st.invalid_input = False
    qa = (qa[0] / na, qa[1] / na, qa[2] / na, qa[3] / na)
    qd = (qb[0] / nb, qb[1] / nb, qb[2] / nb, qb[3] / nb)
    qd_red = _qmul(_from_two(_qrot(qa, (0.0, 0.0, 1.0)), _qrot(qd, (0.0, 0.0, 1.0))), qa)
    m = _qmul((qd_red[0], -qd_red[1], -qd_red[2], -qd_red[3]), qd)
    if m[0] < 0:
        m = (-m[0], -m[1], -m[2], -m[3])
    wz = min(max(m[0], -1.0), 1.0)
    zz = min(max(m[3], -1.0), 1.0)
    qd = _qmul(qd_red, (math.cos(g.yaw_weight * math.acos(wz)), 0.0, 0.0, math.sin(g.yaw_weight * math.asin(zz))))
    qe = _qmul((qa[0], -qa[1], -qa[2], -qa[3]), qd)
    sgn = -2.0 if qe[0] < 0 else 2.0
    err = (sgn * qe[1], sgn * qe[2], sgn * qe[3])
    kp, lim = g.kp, g.max_rate_rad_s
    rate = [kp[0] * err[0], kp[1] * err[1], kp[2] * err[2]]
    if yaw_rate_ff != 0.0:
        zb = _qrot((qa[0], -qa[1], -qa[2], -qa[3]), (0.0, 0.0, 1.0))
        rate = [rate[i] + zb[i] * yaw_rate_ff for i in range(3)]
    r = (min(max(rate[0], -lim[0]), lim[0]), min(max(rate[1], -lim[1]), lim[1]), min(max(rate[2], -lim[2]), lim[2]))
    st.rate_sp = r
    st.error = err
    return np.array(r)


def test_rate_and_attitude_float_cores_equal_the_code_of_before():
    """The unrolled rate PI and the attitude loop's float core (update_floats) give the outputs
    and status of the per-axis code of c527b0f bit for bit, over sequences (the integrator and
    the last rate carried), with saturation flags, dt past its clamps, feed-forward, a D term,
    non-finite inputs, and the quaternion sign flip."""
    from thor_control.ft_a import AttitudeController, AttitudeGains, RateController, RateGains

    rng = np.random.default_rng(23)
    gains = RateGains(kp=(30.0, 25.0, 6.0), ki=(30.0, 10.0, 0.0), kd=(0.0, 0.2, 0.05), ff=(0.0, 0.1, 0.3),
                      integral_limit=(200.0, 0.05, 3.0))
    fast, ref = RateController(gains), RateController(gains)
    n_sat = 0
    for _ in range(600):
        w, sp = tuple(rng.normal(0.0, 2.0, 3).tolist()), tuple(rng.normal(0.0, 2.0, 3).tolist())
        if rng.uniform() < 0.03:
            w = (math.nan, w[1], w[2])
        dt = float(rng.choice([0.004, 0.004, 1e-6, 0.2, math.inf]))
        sat_p, sat_n = tuple(bool(b) for b in rng.uniform(size=3) < 0.2), tuple(bool(b) for b in rng.uniform(size=3) < 0.2)
        n_sat += any(sat_p) or any(sat_n)
        got = fast.update_floats(w, sp, dt, sat_p, sat_n)
        want = _reference_rate_update(ref, w, sp, dt, sat_p, sat_n)
        assert np.array_equal(np.array(got), want)
        assert fast.status == ref.status and fast._i == ref._i and fast._last_rate == ref._last_rate
        assert np.array_equal(fast.update(w, sp, 0.004), _reference_rate_update(ref, w, sp, 0.004, (False,) * 3, (False,) * 3))
    assert n_sat > 100 and fast.status.invalid_count > 5 and fast.status.dt_clamped_count > 100

    for weight in (0.0, 1.0, 0.4):
        ag = AttitudeGains(kp=(5.0, 5.0, 4.0), yaw_weight=weight, max_rate_rad_s=(2.0, 2.0, 3.0))
        fast_a, ref_a = AttitudeController(ag), AttitudeController(ag)
        for _ in range(300):
            q, q_sp = rng.normal(size=4), rng.normal(size=4)
            if rng.uniform() < 0.2:
                q_sp = -q  # the sign flip: the same attitude
            if rng.uniform() < 0.02:
                q = np.zeros(4)
            ff = float(rng.choice([0.0, 0.0, 1.3, -2.0]))
            got = fast_a.update_floats(tuple(q.tolist()), tuple(q_sp.tolist()), 0.004, ff)
            want = _reference_attitude_update(ref_a, q, q_sp, 0.004, ff)
            assert np.array_equal(np.array(got), want) and fast_a.status == ref_a.status


def test_slipstream_helpers_equal_the_formulas_of_before(mini):
    """body_alpha_at_local / thrust_at_local (now on the density and disc area, as the cruise
    tick calls them) give the values of their formulas of c527b0f bit for bit."""
    from thor_control.cruise import body_alpha_at_local, thrust_at_local

    p = mini
    rng = np.random.default_rng(29)
    for _ in range(300):
        local, v, f, a = rng.uniform(0.05, 0.3), rng.uniform(-1.0, 20.0), rng.uniform(-2.0, 12.0), rng.uniform(-0.2, 1.2)
        a_prop = math.pi * (0.5 * p.geometry.propeller_diameter_m) ** 2
        c = max(f, 0.0) / (p.environment.air_density_kg_m3 * a_prop)
        v2 = max(v, 0.5) ** 2
        k = math.tan(local)
        want_alpha = math.asin(min(1.0, math.sqrt(k * k * (v2 + c) / (v2 * (1.0 + k * k)))))
        s2 = math.sin(max(a, 0.0)) ** 2
        want_thrust = max(v2 * (1.0 + k * k) * s2 / (k * k) - v2, 0.0) * p.environment.air_density_kg_m3 * a_prop
        assert body_alpha_at_local(p, local, v, f) == want_alpha
        assert thrust_at_local(p, local, v, a) == want_thrust
