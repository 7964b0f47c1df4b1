"""Simulator core: command guard, plug-ins, integrators, determinism, operating points."""
from __future__ import annotations

import dataclasses as dc
import numpy as np
import pytest

from thor_dynamics.model import ModelOptions, initial_state, wrench
from thor_dynamics.scenarios import run_scenario, trim_throttle
from thor_dynamics.simulator import CommandGuard, ExtraPhysicsError, SimConfig, Simulator, load_extra_physics
from thor_msgs_py.recording import iter_raw, read_recording


def _hover_cmd(p, thr):
    th = p.actuators.hover_wing_angle_rad
    return np.array([thr, thr, 0.0, 0.0, th, th])


def test_command_guard_clamps_and_holds(spartan):
    g = CommandGuard.for_vehicle(spartan)
    a = g.apply([0.5, 0.5, 0.1, -0.1, 0.262, 0.262])
    np.testing.assert_allclose(a, [0.5, 0.5, 0.1, -0.1, 0.262, 0.262])
    b = g.apply([np.nan, 1.7, 1.0, -0.1, np.inf, 0.262])
    np.testing.assert_allclose(b, [0.5, 1.0, np.pi / 8, -0.1, 0.262, 0.262], atol=1e-4)
    rep = g.report()
    assert rep["rejected_nonfinite"] == {"motor_port": 1, "wing_port": 1}
    assert rep["clamped"] == {"motor_starboard": 1, "flap_port": 1}
    c = g.apply({"motor_port": 0.3})
    assert c[0] == 0.3 and c[1] == 1.0
    with pytest.raises(ValueError, match="unknown actuator"):
        g.apply({"rotor": 1.0})
    with pytest.raises(ValueError, match="6 values"):
        g.apply([0.1, 0.2])


def test_nan_commands_never_reach_the_state(spartan):
    sim = Simulator(spartan, x0=initial_state(spartan, position=(0, 0, 0.4), omega_z_rad_s=31.0))
    for k in range(50):
        cmd = _hover_cmd(spartan, 0.45)
        if k % 3 == 0:
            cmd[:2] = np.nan
        sim.step(cmd, 4)
    assert np.all(np.isfinite(sim.x))
    assert sim.guard.report()["rejected_nonfinite"]["motor_port"] == 17


def test_constant_throttle_omega_settles_at_drag_balance(spartan):
    """Eq. (21): omega_z settles where the motors' drive torque equals 2 k_wd C_d omega^2."""
    p = spartan
    opts = ModelOptions(gravity=False, ground_contact=False, ground_effect="off", blade_inflow=False,
                        disc_drag=False, transition_model=False)
    sim = Simulator(p, opts, x0=initial_state(p, position=(0, 0, 10.0)))
    cmd = _hover_cmd(p, 0.45)
    for _ in range(30):
        sim.step(cmd, 1000)
    w_end = sim.x[12]
    assert abs(sim.x[12] - sim.step(cmd, 1000)[0][-1, 12]) < 1e-4  # settled
    parts = wrench(list(sim.x), list(cmd), p, opts).parts
    drive = sum(float(parts[k][1][2]) for k in ("motor_port", "motor_starboard"))
    from thor_dynamics.section import parametric_coefficients_alpha
    cd = parametric_coefficients_alpha(p.actuators.hover_wing_angle_rad, p.section)[1]
    assert drive == pytest.approx(2 * p.hover_aero.k_wd * cd * w_end**2, rel=1e-3)
    assert 20.0 < w_end < 40.0


@pytest.mark.parametrize("integrator, pos_tol, rate_tol", [("rk4", 1e-6, 1e-6), ("rk4-mid", 5e-4, 1e-3),
                                                          ("rk4-hold", 3e-2, 5e-2)])
def test_integrators_against_a_fine_reference(spartan, integrator, pos_tol, rate_tol):
    """Each integrator at 1 kHz against full RK4 at 10 kHz over 3 s of perturbed hover.

    (Longer comparisons measure the craft's slow hover instability, not the integrator:
    uncorrected, a perturbed spin grows into the spiral of Sec. 2.4.3 within ~10 s.)
    """
    from thor_dynamics.compiled import compiled_model
    p = spartan
    x0 = initial_state(p, position=(0, 0, 0.4), omega_z_rad_s=31.0)
    x0[10:12] = (0.3, -0.2)
    thr = trim_throttle(p, 31.0, 0.4)
    cmd = np.array([thr * 1.02, thr, 0.05, -0.05, 0.262, 0.262])
    cm = compiled_model(p)
    ref = cm.rollout(x0, cmd, 1e-4, n=30000, integrator="rk4")[0][9::10]
    got = Simulator(p, config=SimConfig(integrator=integrator), x0=x0).step(cmd, 3000)[0]
    d = np.abs(got - ref)
    assert d[:, 0:3].max() < pos_tol
    assert d[:, 10:13].max() < rate_tol


def test_numpy_and_compiled_backends_agree(mini):
    p = mini
    x0 = initial_state(p, position=(0, 0, 1.0), omega_z_rad_s=33.0)
    x0[13:15] = 0.7  # inside the hand-over band: both wing models act
    cmd = np.array([0.6, 0.55, 0.1, -0.05, 0.9, 0.9])
    a = Simulator(p, config=SimConfig(integrator="rk4"), x0=x0).step(cmd, 20)[0]
    b = Simulator(p, config=SimConfig(backend="numpy"), x0=x0).step(cmd, 20)[0]
    np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-10)


def test_extra_physics_adds_its_wrench(spartan):
    p = spartan
    x0 = initial_state(p, position=(0, 0, 5.0), omega_z_rad_s=31.0)
    cmd = _hover_cmd(p, 0.45)
    opts = ModelOptions(disc_drag=False, blade_inflow=False)  # nothing that reacts to the climb
    plain = Simulator(p, opts, x0=x0).step(cmd, 200)[0]
    lifted = Simulator(p, opts, x0=x0, extra_physics=["plugins_for_tests:constant_lift"]).step(cmd, 200)[0]
    dv = lifted[-1, 5] - plain[-1, 5]
    assert dv == pytest.approx(0.5 / p.rigid_body.mass_kg * 0.2, rel=0.05)


@pytest.mark.parametrize("spec, words", [
    ("plugins_for_tests", "expected 'package.module:callable'"),
    ("no_such_module_xyz:f", "cannot import module"),
    ("plugins_for_tests:missing", "has no attribute"),
    ("plugins_for_tests:not_callable", "is not callable"),
])
def test_bad_plugin_specs(spec, words):
    with pytest.raises(ExtraPhysicsError, match=words):
        load_extra_physics(spec)


@pytest.mark.parametrize("plugin, words", [
    ("raises_after_one_second", "sensor fell off"),
    ("nan_after_one_second", "non-finite"),
    ("tries_to_write_state", "read-only"),
    ("wrong_shape", "failed"),
])
def test_failing_plugin_stops_the_run_and_keeps_the_recording(tmp_path, spartan, plugin, words):
    out = tmp_path / "rec"
    s = run_scenario(spartan, "hover", 0, out, duration_s=3.0, extra_physics=(f"plugins_for_tests:{plugin}",))
    assert s.error is not None and f"plugins_for_tests:{plugin}" in s.error and words in s.error
    rec = read_recording(out)
    assert not rec.truncated
    if plugin != "tries_to_write_state" and plugin != "wrong_shape":
        assert 0.9 < rec.imu.t[-1] < 1.01  # everything up to the failure is there
        assert len(rec.imu.t) > 400


@pytest.mark.parametrize("plugin, kind", [
    ("system_exit_at_half_a_second", "SystemExit"),
    ("keyboard_interrupt_at_half_a_second", "KeyboardInterrupt"),
    ("base_exception_at_half_a_second", "_Odd"),
])
def test_a_plugin_raising_a_base_exception_is_that_plugins_error(tmp_path, spartan, plugin, kind):
    out = tmp_path / "rec"
    s = run_scenario(spartan, "hover", 0, out, duration_s=2.0, extra_physics=(f"plugins_for_tests:{plugin}",))
    assert s.error is not None and f"plugins_for_tests:{plugin}" in s.error and kind in s.error
    assert s.duration_s == pytest.approx(0.5, abs=0.005)
    rec = read_recording(out)
    assert not rec.truncated and 0.49 < rec.imu.t[-1] < 0.51


def test_a_non_finite_state_names_the_plugin_that_pushed_it(tmp_path, spartan):
    out = tmp_path / "rec"
    s = run_scenario(spartan, "hover", 0, out, duration_s=1.0, extra_physics=("plugins_for_tests:huge_force",))
    assert s.error is not None and "non-finite" in s.error
    print(f"1e200 N plug-in: {s.error}")
    assert "'plugins_for_tests:huge_force' (largest force 1e+200 N" in s.error and "\n" not in s.error
    assert not read_recording(out).truncated


def test_a_slow_plugin_is_reported_once_with_its_cost(spartan):
    said = []
    sim = Simulator(spartan, extra_physics=["plugins_for_tests:takes_5_ms", "plugins_for_tests:constant_lift"])
    sim.on_warning = said.append
    sim.step(np.zeros(6), 30)
    print(f"slow plug-in: {said[0]}")
    assert len(said) == 1 and said == sim.warnings
    assert "'plugins_for_tests:takes_5_ms' takes" in said[0] and "ms a call (mean of 10 calls)" in said[0]
    cost_ms = float(said[0].split(" takes ")[1].split(" ms")[0])
    assert 5.0 <= cost_ms < 50.0
    report = {r["name"]: r for r in sim.plugin_report()}
    assert report["plugins_for_tests:takes_5_ms"]["calls"] == 30
    assert report["plugins_for_tests:takes_5_ms"]["mean_call_ms"] >= 5.0
    assert report["plugins_for_tests:constant_lift"]["mean_call_ms"] < 1.0
    assert report["plugins_for_tests:constant_lift"]["max_force_n"] == pytest.approx(0.5)


def test_same_seed_same_recording(tmp_path, spartan):
    def payloads(path):
        return [(t, ts, pl) for (t, _, ts, pl) in iter_raw(path)]
    for name in ("a", "b", "c"):
        run_scenario(spartan, "hover", 7 if name != "c" else 8, tmp_path / name, duration_s=1.5)
    a, b, c = (payloads(tmp_path / n) for n in "abc")
    assert a == b
    assert a != c and len(a) == len(c)


def test_hover_scenario_lifts_off_and_holds_omega(tmp_path, spartan):
    s = run_scenario(spartan, "hover", 1, tmp_path / "h", duration_s=12.0)
    assert s.error is None
    assert abs(s.mean_omega_z_last_5s - spartan.control.omega_z_target_rad_s) < 0.2
    rec = read_recording(tmp_path / "h")
    z = rec.pose.position[:, 2]
    assert z[0] < 0.07 and 0.2 < z[-1] < 1.5  # took off from the skids into ground effect
    # sensor rates of INTERFACES.md
    for series, rate in ((rec.imu, 500), (rec.mag, 100), (rec.pose, 120)):
        assert len(series.t) == pytest.approx(rate * 12.0, abs=2)
    assert len(rec.actuators.t) == pytest.approx(250 * 12.0, abs=1)
    assert rec.ground_truth is not None and rec.mode.mode[0] == "HOVER"
    # the gyro reads the true rate plus a small bias and noise
    gt_w = np.interp(rec.imu.t, rec.ground_truth.t, rec.ground_truth.angular_velocity_body[:, 2])
    err = rec.imu.gyro[:, 2] - gt_w
    assert abs(err.mean()) < 0.02 and 0.002 < err.std() < 0.02
