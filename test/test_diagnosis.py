"""Model-mismatch diagnosis: the estimator against known answers, concealed effects, nulls,
other vehicles and sensor subsets, bad input."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import lfilter

from thor_dynamics.diagnosis import DiagnosisInputError, diagnose
from thor_dynamics.diagnosis import truth_effects as te
from thor_dynamics.diagnosis.estimation import ArNoise, Basis, Problem, identifiable, levinson, solve, whiten_problem
from thor_dynamics.diagnosis.flight import load
from thor_dynamics.diagnosis.library import by_name
from thor_dynamics.model import ModelOptions
from thor_dynamics.monocopter import from_thor, load_description
from thor_dynamics.scenarios import run_scenario
from thor_dynamics.sensors import SensorSuite
from thor_msgs_py import cdr, names
from thor_msgs_py.recording import RecordingWriter, iter_raw
from thor_msgs_py.samples import ImuSample, JointStateSample, PointSample

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data" / "monocopter-ocp"
DUR = 14.0


def _fly(tmp, p, scenario, seed, plugs=(), options=ModelOptions(), name="rec", duration=DUR):
    out = Path(tmp) / name
    s = run_scenario(p, scenario, seed, out, duration_s=duration, options=options,
                     extra_physics=(("truth", te.Sum(list(plugs))),) if plugs else ())
    assert s.error is None, s.error
    return out


def _seg(res, regime="HOVER"):
    return next(s for s in res.findings["segments"] if s["regime"] == regime)


def _named(res):
    return {n for e in _seg(res)["named"] for n in [e["candidate"], *e.get("ambiguous_with", [])]}


def _value(res, key):
    return {r["name"]: r for r in _seg(res)["final_parameters"]}[key]


# --------------------------------------------------------------------------- estimator, known answers

def test_levinson_recovers_an_ar2_process():
    rng = np.random.default_rng(1)
    e = rng.normal(0, 0.3, 200_000)
    x = lfilter([1.0], [1.0, -1.2, 0.5], e)
    n = ArNoise.fit(x, np.ones(x.size, dtype=bool), pmax=10)
    assert n.order >= 2
    assert n.a[0] == pytest.approx(1.2, abs=0.01) and n.a[1] == pytest.approx(-0.5, abs=0.01)
    assert n.sigma == pytest.approx(0.3, rel=0.01)
    # the recursion gives every lower order too
    a1, s1 = levinson(np.array([1.0, 0.5, 0.25]), 1)[0]
    assert a1[0] == pytest.approx(0.5) and s1 == pytest.approx(0.75)


def test_gls_standard_error_reaches_the_closed_form_cramer_rao_bound():
    """y = theta x + AR(1) noise: the bound is sigma^2 / sum (x_t - phi x_{t-1})^2; the
    whitened fit's standard error must equal it, and its spread over realisations too
    (ordinary least squares is off by the noise colour)."""
    rng = np.random.default_rng(2)
    n, phi, sig, theta = 3000, 0.9, 0.2, 0.05
    t = np.arange(n) * 0.01
    x = np.sin(2 * np.pi * 0.3 * t) + 0.5
    crlb = sig / math.sqrt(np.sum((x[1:] - phi * x[:-1]) ** 2))
    est, bse = [], []
    mask = np.ones(n, dtype=bool)
    for _ in range(300):
        e = lfilter([1.0], [1.0, -phi], rng.normal(0, sig, n))
        y = theta * x + e
        noise = ArNoise.fit(y - theta * x, mask, pmax=5)
        pr = Problem(y[:, None], x[:, None, None], ["theta"], [0], mask)
        f = solve(whiten_problem(pr, {0: noise}), ["theta"])
        est.append(f.params[0])
        bse.append(f.bse[0])
    assert np.mean(bse) == pytest.approx(crlb, rel=0.05)
    assert np.std(est) == pytest.approx(crlb, rel=0.15)
    assert abs(np.mean(est) - theta) < 3 * crlb / math.sqrt(300)


def test_a_trend_in_the_residual_is_not_taken_for_low_frequency_noise():
    """White noise plus a linear drift: the AR fit sees the white noise (sigma and a DC gain
    near 1), not a low-frequency level that would hide the drift under its own error."""
    rng = np.random.default_rng(5)
    n = 4000
    e = rng.normal(0.0, 1.0, n)
    mask = np.ones(n, dtype=bool)
    drift = np.linspace(-3.0, 3.0, n)
    plain, drifted = ArNoise.fit(e, mask), ArNoise.fit(e + drift, mask)
    for m in (plain, drifted):
        assert abs(m.sigma - 1.0) < 0.05
        assert abs(1.0 / abs(1.0 - float(np.sum(m.a))) - 1.0) < 0.3, m.a


def test_a_steady_sinusoid_given_as_structure_is_not_taken_for_a_resonance():
    """AR(1) noise (a = 0.6, sigma 1) plus a sinusoid 30x its level at 5 Hz (120 Hz samples,
    the spin of a hover): fitted with the sinusoid in, the noise model puts a resonance at
    5 Hz and whitens the sinusoid to a fraction of itself; given its sines and cosines as
    structure, it recovers the AR(1) and leaves the sinusoid's whitened energy whole."""
    rng = np.random.default_rng(11)
    n, dt = 4800, 1.0 / 120.0
    e = lfilter([1.0], [1.0, -0.6], rng.normal(0.0, 1.0, n))
    t = np.arange(n) * dt
    psi = 2 * np.pi * 5.0 * t
    sine = 30.0 * np.cos(psi + 0.3)
    mask = np.ones(n, dtype=bool)
    harm = np.column_stack([np.cos(psi), np.sin(psi), np.cos(2 * psi), np.sin(2 * psi)])
    taken_in, given = ArNoise.fit(e + sine, mask), ArNoise.fit(e + sine, mask, structure=harm)
    assert abs(given.sigma - 1.0) < 0.05 and abs(given.a[0] - 0.6) < 0.05, (given.sigma, given.a[:3])
    assert float(np.sum(np.abs(given.a[1:]))) < 0.3, given.a

    def energy(m: ArNoise) -> float:
        rows, _ = m.whiten(sine[:, None], mask)
        return float(np.sum(rows ** 2))

    assert energy(given) > 50.0 * energy(taken_in), (energy(given), energy(taken_in))


def test_a_candidate_tested_on_the_basis_equals_a_refit():
    """Frisch-Waugh-Lovell: the projection gives the likelihood ratio and the estimate of
    refitting the whole model with the candidate's column."""
    rng = np.random.default_rng(3)
    n = 500
    xb = rng.normal(size=(n, 3))
    c = rng.normal(size=(n, 1)) + 0.5 * xb[:, :1]
    y = xb @ [1.0, -2.0, 0.5] + 0.3 * c[:, 0] + rng.normal(size=n)
    mask = np.ones(n, dtype=bool)
    noise = {0: ArNoise(np.zeros(0), 1.0)}
    pr = Problem(y[:, None], xb[:, None, :], ["a", "b", "c"], [0], mask)
    w = whiten_problem(pr, noise)
    base = Basis(w, np.zeros(3, dtype=bool))
    lr, beta, cov = base.test(c)
    pr2 = pr.with_columns(None, c[:, None, :], ["k"])
    f2 = solve(whiten_problem(pr2, noise), pr2.names)
    f1 = solve(w, pr.names)
    assert lr == pytest.approx(f1.chi2 - f2.chi2, rel=1e-9)
    assert beta[0] == pytest.approx(f2.params[3], rel=1e-9)
    assert math.sqrt(cov[0, 0]) == pytest.approx(f2.bse[3], rel=1e-9)


def test_a_parameter_the_data_carry_no_information_about_is_fixed():
    rng = np.random.default_rng(4)
    n = 2000
    a = rng.normal(size=n)
    cols = np.stack([a, a + 1e-6 * rng.normal(size=n), rng.normal(size=n)], axis=1)
    y = cols @ [1.0, 0.0, 2.0] + rng.normal(size=n)
    pr = Problem(y[:, None], cols[:, None, :], ["a", "copy_of_a", "b"], [0], np.ones(n, dtype=bool))
    w = whiten_problem(pr, {0: ArNoise(np.zeros(0), 1.0)})
    fixed = identifiable(w, pr.names, np.array([10.0, 10.0, 10.0]), np.zeros(3, dtype=bool), [0, 1, 2])
    assert list(fixed) == [False, True, False]


# --------------------------------------------------------------------------- flights of THOR

@pytest.fixture(scope="module")
def spartan_desc(spartan):
    return from_thor(spartan)


@pytest.fixture(scope="module")
def hover_null(tmp_path_factory, spartan):
    return _fly(tmp_path_factory.mktemp("null"), spartan, "hover_box", 11)


@pytest.fixture(scope="module")
def hover_null_result(hover_null, spartan):
    return diagnose(hover_null, spartan, "full", rollouts=False)


def test_a_null_hover_names_nothing_and_says_so(hover_null_result):
    res = hover_null_result
    seg = _seg(res)
    assert seg["named"] == [] and seg["unexplained"] == []
    assert res.verdict.startswith("nothing beyond the noise")
    assert seg["plausibility"]["far"] == [] and "recalibrated far" not in res.verdict
    # the recalibration stays at the vehicle's values within a few standard errors
    kwl = _value(res, "hover_aero.k_wl")
    assert abs(kwl["value"] - kwl["nominal"]) < 5 * kwl["sigma"]


def test_a_saturating_flap_is_not_hidden_behind_its_recalibrated_effectiveness(tmp_path, spartan):
    """Flap lift that saturates (delta - kappa delta^3 / 3, kappa 25 /rad^2) in a position hold:
    the swashplate's nearly sinusoidal deflection makes the loss look like a smaller flap
    effectiveness, which the recalibration takes (no library family is it). The verdict must
    not then say only "nothing beyond the noise": the flap effectiveness far from the
    vehicle's is given beside it."""
    res = diagnose(_fly(tmp_path, spartan, "hover_box", 21, [te.FlapSaturation(spartan, 25.0)]), spartan, "full",
                   rollouts=False)
    far = {r["name"]: r["ratio"] for r in _seg(res)["plausibility"]["far"]}
    assert set(far) == {"hover_aero.k_fl"} and far["hover_aero.k_fl"] < 0.6, far
    assert "recalibrated far from the vehicle's values: hover_aero.k_fl" in res.verdict, res.verdict


def test_the_gyro_bias_is_pinned_by_the_attitude_kinematics(hover_null_result, spartan):
    """The simulated gyro's turn-on bias (drawn from the spec with the flight's seed) comes back
    within three standard errors on every axis (the rate-damping Jacobian and the kinematics)."""
    g = _seg(hover_null_result)["imu"]["gyro_bias_rad_s"]
    truth = SensorSuite(spartan, np.random.default_rng(11)).gyro_bias
    err = np.abs(np.array(g["estimate"]) - truth)
    assert np.all(err < 3 * np.array(g["se"]) + 2e-4), (g, truth)


def test_a_com_offset_below_its_limit_does_not_bias_the_reported_gyro_bias(tmp_path, spartan):
    """A CoM offset of 40 um (within a build spec, nothing to name) is a body-fixed torque that
    a roll/pitch gyro bias at constant spin reproduces. The model that holds the bias alone
    reads it as bias, several of its standard errors off; the reported bias (beside an
    unknown body-fixed torque) stays within 2 standard errors of the sensor's true bias."""
    mg = spartan.rigid_body.mass_kg * spartan.environment.gravity_m_s2
    res = diagnose(_fly(tmp_path, spartan, "hover_box", 21, [te.CentreOfMassShift((3e-5, 3e-5), mg, 31.0)]), spartan,
                   "full", rollouts=False)
    seg = _seg(res)
    assert seg["named"] == [], seg["named"]
    truth = SensorSuite(spartan, np.random.default_rng(21)).gyro_bias
    g = seg["imu"]["gyro_bias_rad_s"]
    est, se = np.array(g["estimate"]), np.array(g["se"])
    assert np.all(np.abs(est - truth)[:2] <= 2 * se[:2]), (est, se, truth)
    cond = [_value(res, f"nuisance.gyro_bias_{a}") for a in "xy"]
    assert max(abs(c["value"] - t) / c["sigma"] for c, t in zip(cond, truth)) > 3, (cond, truth)
    assert np.all(se[:2] >= [c["sigma"] for c in cond])


def test_a_com_offset_is_never_named_a_gyro_bias_alone(tmp_path, spartan):
    """A 0.4 mm CoM offset in the model's own forces, in a constant-spin hover: its torque is
    what a roll/pitch gyro bias beyond its spec also makes. The bias has no held-out test (it
    is a prior), the CoM term failed its own here (a coin flip for a DC-like term), and the
    bias used to be named alone: now the body-fixed torques within the ambiguity margin are
    its rivals on the same terms, and a bias is only ever named beside them."""
    plug = te.ForceAtOffset(spartan, ModelOptions(), (3.2e-4, 2.4e-4))
    res = diagnose(_fly(tmp_path, spartan, "hover_box", 31, [plug], duration=20.0), spartan, "full", rollouts=False)
    seg = _seg(res)
    assert seg["named"], res.verdict
    for e in seg["named"]:
        assert {e["candidate"], *e.get("ambiguous_with", [])} & {"com_offset", "products_of_inertia",
                                                                 "precession_mismatch"}, res.verdict


def test_a_thrust_asymmetry_is_told_apart_from_a_body_fixed_torque(tmp_path, spartan):
    """A 1 % thrust asymmetry in a constant-spin hover: a CoM offset and a product of inertia
    come within the ambiguity margin of it (LR 58 against its jackknife-limited 53), since much
    of its signature is a body-fixed roll/pitch torque. But it also has its once-per-revolution
    world force and the motors' differential drag torque, which they lack: once either is in,
    the asymmetry still adds evidence held out (LR ~30), while they add nothing on top of it.
    The encompassing test makes it the leader, names it alone and says why."""
    rec = _fly(tmp_path, spartan, "hover_box", 13, [te.MotorMismatch(spartan, 0.01)], duration=20.0)
    res = diagnose(rec, spartan, "full", rollouts=False, out=tmp_path / "rep")
    seg = _seg(res)
    assert [(e["candidate"], e.get("ambiguous_with", [])) for e in seg["named"]] == [("thrust_asymmetry", [])], \
        res.verdict
    apart = {a["rival"]: a for a in seg["told_apart"]}
    assert {"com_offset", "products_of_inertia"} <= set(apart), seg["told_apart"]
    assert all(a["winner_lr_on_top_of_rival"] > 10.8 for a in apart.values())
    eps = _value(res, "thrust_asymmetry.eps [-]")
    assert abs(eps["value"] - 0.01) < 3 * eps["sigma"] + 1e-3, eps
    report = (tmp_path / "rep" / "report.md").read_text()
    assert "told apart: `thrust_asymmetry` over `com_offset`" in report
    # it did not lead on its jackknife-limited LR: the encompassing test made it the leader
    assert "encompassing: thrust_asymmetry leads instead of" in report, report


def test_a_thrust_asymmetry_s_evidence_grows_with_its_size(tmp_path, spartan):
    """The asymmetry's in-plane force is a steady once-per-revolution force in the world. With
    it in the data the noise model used to put a resonance at the spin frequency and whiten it
    away: at 4 % the evidence was no larger than at 1 %, and a CoM offset drew level with it
    (tuning seed 101, 3.9 %: "ambiguous between thrust_asymmetry, com_offset, gyro_bias"). Fitted
    with the revolution's sinusoids taken out, the evidence grows with the square of the size."""
    lr = {}
    for eps in (0.01, 0.04):
        rec = _fly(tmp_path / f"e{eps}", spartan, "hover_box", 13, [te.MotorMismatch(spartan, eps)], duration=20.0)
        seg = _seg(diagnose(rec, spartan, "full", rollouts=False))
        assert [(e["candidate"], e.get("ambiguous_with", [])) for e in seg["named"]] == [("thrust_asymmetry", [])], \
            (eps, seg["named"])
        lr[eps] = seg["named"][0]["lr"]
    assert lr[0.04] > 8.0 * lr[0.01], lr


def test_a_concealed_wind_is_named_with_its_force_only(tmp_path, spartan):
    """A 4 mN steady wind in a position hold (the craft holds position with a 1 mrad tilt):
    named, in its force-only sub-form (a hover cannot identify the drag terms), within 3 se."""
    c = 0.05
    wind = te.SteadyWind((math.sqrt(0.004 / c) * 0.6, math.sqrt(0.004 / c) * 0.8), c)
    res = diagnose(_fly(tmp_path, spartan, "hover_box", 12, [wind]), spartan, "full", rollouts=False)
    e = next(e for e in _seg(res)["named"] if e["candidate"] == "constant_wind")
    assert e["form"] == ["f_x [N]", "f_y [N]"]
    f0 = wind.force_at_rest()
    for k, true in zip(("constant_wind.f_x [N]", "constant_wind.f_y [N]"), f0):
        assert abs(e["values"][k] - true) < 3 * e["se"][k] + 2e-4, (k, e["values"][k], true)
    assert len(_seg(res)["named"]) == 1


def test_a_concealed_com_offset_is_named_as_a_body_fixed_torque(tmp_path, spartan):
    plug = te.CentreOfMassShift((4e-4, 3e-4), spartan.rigid_body.mass_kg * spartan.environment.gravity_m_s2, 31.0)
    res = diagnose(_fly(tmp_path, spartan, "hover_box", 13, [plug]), spartan, "full", rollouts=False)
    named = _named(res)
    assert "com_offset" in named
    assert named <= {"com_offset", "products_of_inertia", "precession_mismatch"}


def test_spin_rate_steps_name_a_com_offset_outright(tmp_path, spartan):
    """A CoM offset in the model's own forces (0.5 mm; the torque follows the thrust and the
    ground effect, not omega_z^2): on the omega_z steps of a lift test its torque no longer
    scales like a product of inertia's or a precession's, and it is named alone."""
    plug = te.ForceAtOffset(spartan, ModelOptions(), (4e-4, 3e-4))
    res = diagnose(_fly(tmp_path, spartan, "lift_test", 31, [plug], duration=20.0), spartan, "full", rollouts=False)
    seg = _seg(res)
    assert [(e["candidate"], e.get("ambiguous_with", [])) for e in seg["named"]] == [("com_offset", [])], res.verdict
    d = _value(res, "com_offset.d_y [m]")
    assert abs(d["value"] - 3e-4) < 0.25 * 3e-4, d


def test_a_held_force_at_offset_is_reevaluated_once_per_period(spartan):
    """``every_s`` holds the torque for that long after an evaluation, then evaluates again."""
    from types import SimpleNamespace

    from thor_dynamics.model import initial_state

    x = np.asarray(initial_state(spartan), dtype=float)
    x[12] = 31.0

    def state(wz: float) -> SimpleNamespace:
        return SimpleNamespace(position=x[0:3], velocity=x[3:6], quaternion=x[6:10],
                               angular_velocity=np.array([0.0, 0.0, wz]), wing_angles=x[13:15])

    cmd = {n: v for n, v in zip(te.names.ACTUATOR_NAMES, (0.45, 0.45, 0.0, 0.0, 0.0, 0.0))}
    exact = te.ForceAtOffset(spartan, ModelOptions(), (4e-4, 3e-4))
    held = te.ForceAtOffset(spartan, ModelOptions(), (4e-4, 3e-4), every_s=0.004)
    t0 = held(0.0, state(31.0), cmd)[1]
    assert np.allclose(t0, exact(0.0, state(31.0), cmd)[1]) and np.linalg.norm(t0) > 0
    # within the period the state changed (the spin rate, hence the lift) but the torque is held
    assert np.array_equal(held(0.003, state(33.0), cmd)[1], t0)
    t1 = held(0.004, state(33.0), cmd)[1]
    assert np.allclose(t1, exact(0.004, state(33.0), cmd)[1]) and not np.allclose(t1, t0)


def test_a_motor_lag_is_named_on_the_spin_steps_and_not_on_a_null(tmp_path, spartan):
    res = diagnose(_fly(tmp_path, spartan, "lift_test", 14, [te.LaggingMotors(spartan, 0.03)], name="lag"),
                   spartan, "full", rollouts=False)
    assert "motor_lag" in _named(res)
    tau = _value(res, "motor_lag.tau_motor [s]")["value"]
    assert abs(tau - 0.03) < 0.006
    null = diagnose(_fly(tmp_path, spartan, "lift_test", 14, name="null"), spartan, "full", rollouts=False)
    tested = {t["candidate"]: t for t in _seg(null)["tested"]}
    assert tested["motor_lag"]["status"] == "rejected" and tested["time_offset"]["status"] == "rejected"
    assert _seg(null)["named"] == []


def test_a_lag_that_equation_error_takes_for_a_delay_is_named_a_lag_by_output_error(tmp_path, spartan):
    """Tuning seed 103's lift test of the blind benchmark (its null imperfections: a CoM offset,
    thrust asymmetry, rotor-speed mismatch, aero factors, a mocap misalignment) with a 41.9 ms
    motor lag: equation error gives the time offset the larger LR (the closed loop's noise in
    the command), and without output error the verdict was "actuator topic time offset". The
    1 s rollouts tell the lag apart (Selector._actuators_by_output_error)."""
    from thor_dynamics.diagnosis import blind_benchmark as bb

    rng = np.random.default_rng(103)
    truth_p, plugs, imperf = bb.imperfections(spartan, rng)
    rec, err = bb._fly(truth_p, "lift_test", 103, tmp_path / "lag", list(plugs) + [te.LaggingMotors(spartan, 0.04189)],
                       ModelOptions(), {"mocap_misalignment": tuple(imperf["mocap_misalignment_rad"])}, bb.DURATION_S)
    assert err is None
    seg = _seg(diagnose(rec, spartan, "full", rollouts=False))
    tested = {t["candidate"]: t for t in seg["tested"]}
    assert tested["time_offset"]["lr"] > tested["motor_lag"]["lr"] > tested["motor_lag"]["bar"]
    assert [(e["candidate"], e.get("ambiguous_with", [])) for e in seg["named"]] == [("motor_lag", [])]
    apart = [t for t in seg["told_apart"] if t.get("by") == "output error"]
    assert [(t["winner"], t["rival"]) for t in apart] == [("motor_lag", "time_offset")]
    assert apart[0]["output_error_lr"] > 9.2
    values = {r["name"]: r for r in seg["final_parameters"]}
    assert abs(values["motor_lag.tau_motor [s]"]["value"] - 0.0419) < 0.008


def test_missing_climb_inflow_is_named_with_its_strength(tmp_path, spartan):
    off = replace(ModelOptions(), blade_inflow=False)
    plug = te.ScaledSwitch(spartan, off, ModelOptions(), 0.3)
    res = diagnose(_fly(tmp_path, spartan, "lift_test", 15, [plug], options=off), spartan, off, rollouts=False)
    seg = _seg(res)
    assert [e["candidate"] for e in seg["named"]] == ["climb_inflow"]
    s = _value(res, "climb_inflow.s [-]")
    assert abs(s["value"] - 0.3) < 3 * s["sigma"] + 0.02


def test_a_thrust_fade_is_named_with_its_rate(tmp_path, spartan):
    """Both motors lose 0.015 %/s of thrust (0.2 % over the flight; the closed loop adds throttle
    and nothing looks different): named as thrust drift with the lost fraction, not hidden by
    its own trend in the noise model."""
    rate = 1.5e-4
    res = diagnose(_fly(tmp_path, spartan, "lift_test", 17, [te.ThrustFade(spartan, rate)]), spartan, "full",
                   rollouts=False)
    assert "thrust_drift" in _named(res)
    a = _value(res, "thrust_drift.a [-]")["value"]
    span = _seg(res)["usable_s"] if "usable_s" in _seg(res) else DUR
    assert -1.4 * rate * DUR < a < -0.6 * rate * span, (a, rate, span)


def test_an_actuator_topic_delay_is_named_with_its_value(tmp_path, spartan):
    """The command topic recorded 25 ms early (a logger's clock): named as a time offset of
    -25 ms, within one grid interval."""
    rec = _fly(tmp_path, spartan, "lift_test", 18)
    te.rewrite_recording(rec, tmp_path / "late", actuator_delay_s=0.025)
    res = diagnose(tmp_path / "late", spartan, "full", rollouts=False)
    assert "time_offset" in _named(res)
    d = _value(res, "time_offset.delta [s]")["value"]
    assert abs(d + 0.025) < 0.005, d


def test_a_thrust_asymmetry_is_named_outright(tmp_path, spartan):
    res = diagnose(_fly(tmp_path, spartan, "hover_box", 19, [te.MotorMismatch(spartan, 0.02)]), spartan, "full",
                   rollouts=False)
    seg = _seg(res)
    assert [e["candidate"] for e in seg["named"]] == ["thrust_asymmetry"]
    e = _value(res, "thrust_asymmetry.eps [-]")
    assert abs(e["value"] - 0.02) < 3 * e["sigma"] + 0.002, e


#: The cruise wind of the tests: 0.4 m/s from the direction (0.8, 0.6) (as ``wind_sweep``).
CRUISE_WIND = (0.32, 0.24)


@pytest.fixture(scope="module")
def windy_cruise(tmp_path_factory, mini):
    """THOR-Mini's cruise orbit (seed 20, 20 s) in a 0.4 m/s wind flown through the model's own
    aerodynamics, and its diagnosis by the model that leaves the wind out."""
    plug = te.ModelWind(mini, ModelOptions(), (*CRUISE_WIND, 0.0))
    rec = _fly(tmp_path_factory.mktemp("windy_cruise"), mini, "cruise_orbit", 20, [plug], duration=20.0)
    return plug, diagnose(rec, mini, "full", rollouts=False)


def test_the_cruise_wind_columns_are_the_wind_wrench(windy_cruise):
    """The candidate's columns times the true wind against the wind's exact wrench through the
    model, W(v - w) - W(v), at the same states. The trim's angle of attack sits on the section
    table's nodes (11, 12 deg) and the wind moves it across them, so the tangent at zero wind
    is not that wrench (was 0.11 N rms off of 0.36 in force_y_world and a noise-free fit of it
    gave w_y 0.17 for 0.24); the columns are exact at the flight's wind."""
    plug, res = windy_cruise
    sel = next(s.selector for s in res.segments if s.regime == "CRUISE")
    st = sel.setup
    m = st.mask
    truth = np.array([*CRUISE_WIND, 0.0])
    exact = np.array([np.array(plug.f(st.x[i], st.u[i], truth)).ravel() for i in range(st.n)])
    _off, cols = sel.candidate_columns(by_name("cruise_wind"), None)
    sig = st.observe(exact)[m]
    fit = np.einsum("nck,k->nc", cols, truth[:2])[m]
    for c in range(6):
        rms = float(np.sqrt(np.mean(sig[:, c] ** 2)))
        assert rms > 0, c
        assert float(np.sqrt(np.mean((fit[:, c] - sig[:, c]) ** 2))) < 0.02 * rms, c
    # and the exact wrench, noise-free, fitted on the columns alone gives the wind back
    a = cols[m][:, :3, :].reshape(-1, 2)
    w = np.linalg.lstsq(a, sig[:, :3].ravel(), rcond=None)[0]
    assert np.allclose(w, CRUISE_WIND, atol=0.005), w


def test_a_wind_in_cruise_is_named_with_its_value(windy_cruise):
    """THOR-Mini's cruise orbit (a measured start, no transient) in a 0.4 m/s wind the model
    leaves out: named in CRUISE as the wind in cruise, nothing else named, the value within
    2 standard errors and 5 % of the truth (was 0.282 +- 0.049, 0.055 +- 0.021 for 0.32, 0.24:
    the tangent at zero wind; docs/diagnosis.md, `wind_sweep`)."""
    _plug, res = windy_cruise
    seg = _seg(res, "CRUISE")
    assert seg.get("analysed"), seg
    assert [e["candidate"] for e in seg["named"]] == ["cruise_wind"], res.verdict
    e = seg["named"][0]
    est = [e["values"][f"cruise_wind.w_{a} [m/s]"] for a in "xy"]
    se = [e["se"][f"cruise_wind.w_{a} [m/s]"] for a in "xy"]
    for v, s, t in zip(est, se, CRUISE_WIND):
        assert abs(v - t) < 2 * s, (est, se)
    assert math.hypot(est[0] - CRUISE_WIND[0], est[1] - CRUISE_WIND[1]) < 0.05 * math.hypot(*CRUISE_WIND), est


def test_a_thrust_asymmetry_in_cruise_is_named_for_what_it_is(tmp_path, mini):
    """In cruise the motors are the propulsion: a 0.04 % thrust asymmetry (held-out seed 9410's
    null carried -3.9e-4) was named "cruise wing section data off" when the cruise library had
    no thrust asymmetry. It is named as a thrust asymmetry, with its sign."""
    res = diagnose(_fly(tmp_path, mini, "cruise_orbit", 20, [te.MotorMismatch(mini, -4e-4)], duration=20.0), mini,
                   "full", rollouts=False)
    seg = _seg(res, "CRUISE")
    assert [e["candidate"] for e in seg["named"]] == ["thrust_asymmetry"], res.verdict
    eps = seg["named"][0]["values"]["thrust_asymmetry.eps [-]"]
    assert -6e-4 < eps < -2e-4, eps


@pytest.mark.parametrize("speed", [0.1, 0.8])
def test_a_weak_and_a_strong_wind_in_cruise_are_named(tmp_path, mini, speed):
    """0.1 and 0.8 m/s on the same orbit: both named with their value (were "nothing beyond the
    noise" and "unexplained force_y_world residual" with the tangent at zero wind)."""
    truth = (0.8 * speed, 0.6 * speed)
    plug = te.ModelWind(mini, ModelOptions(), (*truth, 0.0))
    res = diagnose(_fly(tmp_path, mini, "cruise_orbit", 20, [plug], duration=20.0), mini, "full", rollouts=False)
    seg = _seg(res, "CRUISE")
    assert [e["candidate"] for e in seg["named"]] == ["cruise_wind"], res.verdict
    e = seg["named"][0]
    est = [e["values"][f"cruise_wind.w_{a} [m/s]"] for a in "xy"]
    assert math.hypot(est[0] - truth[0], est[1] - truth[1]) < 0.1 * speed, est


def test_physics_outside_the_library_is_located_not_named(tmp_path, spartan):
    res = diagnose(_fly(tmp_path, spartan, "hover_box", 16, [te.WorldFixedTorque((4e-4, 0.0))]), spartan, "full",
                   rollouts=False)
    seg = _seg(res)
    assert seg["named"] == []
    u = [x for x in seg["unexplained"] if any(s["kind"] == "once per revolution" for s in x["structure"])]
    assert u and u[0]["channel"] in ("torque_x_body", "torque_y_body")
    assert "no family in the library explains it" in res.verdict


def test_the_report_is_a_view_of_the_findings(tmp_path, hover_null, spartan):
    res = diagnose(hover_null, spartan, "full", out=tmp_path / "rep")
    f = json.loads((tmp_path / "rep" / "findings.json").read_text())
    assert f["verdict"] == res.verdict
    md = (tmp_path / "rep" / "report.md").read_text()
    assert res.verdict in md and "Recalibration" in md and (tmp_path / "rep" / "residual_hover.png").exists()
    sh = _seg(res)["short_horizon_heldout"]
    assert sh["segments"] >= 3 and all(v is not None and v > 0 for v in sh["before"].values())


# --------------------------------------------------------------------------- the sensors a flight has

def _strip(src: Path, dst: Path, vehicle_names: tuple, rename: dict | None = None, keep=(names.TOPIC_MOCAP_POSE,
           names.TOPIC_ACTUATORS, names.TOPIC_IMU), position_only: bool = False, gyro_z_only: bool = False) -> None:
    with RecordingWriter(dst) as w:
        for topic, type_name, log_ns, payload in iter_raw(src):
            if topic not in keep:
                continue
            if topic == names.TOPIC_MOCAP_POSE and position_only:
                p = cdr.decode_pose(payload)
                w.write(names.TOPIC_MOCAP_POSITION, PointSample(p.stamp_ns, p.position_m), log_time_ns=log_ns)
            elif topic == names.TOPIC_IMU and gyro_z_only:
                s = cdr.decode_imu(payload)
                g = (math.nan, math.nan, s.gyro_rad_s[2])
                w.write(topic, ImuSample(s.stamp_ns, g, (math.nan,) * 3, None), log_time_ns=log_ns)
            elif topic == names.TOPIC_ACTUATORS and rename:
                js = cdr.decode_joint_state(payload)
                nm = tuple(rename.get(n, n) for n in js.name)
                w.write(topic, JointStateSample(js.stamp_ns, nm, js.position), log_time_ns=log_ns)
            else:
                w.write_raw(topic, type_name, log_ns, payload)


def test_position_and_commands_alone_assess_the_vertical_channel(tmp_path, hover_null, spartan):
    rec = tmp_path / "pos_only"
    _strip(hover_null, rec, (), keep=(names.TOPIC_MOCAP_POSE, names.TOPIC_ACTUATORS, names.TOPIC_IMU),
           position_only=True, gyro_z_only=True)
    res = diagnose(rec, spartan, "full", rollouts=False)
    seg = _seg(res)
    assert seg["channels_assessed"] == ["force_z_world", "torque_z_body"]
    assert set(seg["not_assessable"]) == {"force_x_world", "force_y_world", "torque_x_body", "torque_y_body"}
    assert "not assessed" in res.verdict and seg["named"] == []
    assert res.findings["channels_present"]["attitude"] is False
    assert res.findings["channels_present"]["gyro_axes"] == ["z"]


def test_no_magnetometer_and_no_imu_are_needed(tmp_path, hover_null, spartan):
    rec = tmp_path / "no_imu"
    _strip(hover_null, rec, (), keep=(names.TOPIC_MOCAP_POSE, names.TOPIC_ACTUATORS))
    res = diagnose(rec, spartan, "full", rollouts=False)
    seg = _seg(res)
    assert res.findings["channels_present"]["rates_from"] == "mocap attitude"
    assert "force_z_world" in seg["channels_assessed"]


def test_jitter_is_counted_apart_from_gaps(tmp_path, hover_null, spartan_desc):
    """Every tenth position stamp moved by 55-90 % of an interval is jitter, kept; a 0.5 s hole
    is a gap."""
    rng = np.random.default_rng(5)
    rec = tmp_path / "jitter"
    k = 0
    with RecordingWriter(rec) as w:
        for topic, type_name, log_ns, payload in iter_raw(hover_null):
            if topic == names.TOPIC_MOCAP_POSE:
                p = cdr.decode_pose(payload)
                k += 1
                if 6e9 <= p.stamp_ns < 6.5e9:
                    continue
                if k % 10 == 5:
                    shift = rng.uniform(0.55, 0.9) * 8.33e6 * rng.choice([-1, 1])
                    p = type(p)(p.stamp_ns + int(shift), p.position_m, p.quaternion_wxyz)
                w.write(topic, p, log_time_ns=log_ns)
            elif topic in (names.TOPIC_ACTUATORS, names.TOPIC_IMU):
                w.write_raw(topic, type_name, log_ns, payload)
    f = load(rec, spartan_desc)
    st = f.stamps["position"]
    assert st["gaps"] == 1 and st["jitter_intervals"] > 50
    assert any(r == "position gap" and 5.9 < a < 6.1 for a, _b, r in f.dropped)


# --------------------------------------------------------------------------- any monocopter

def test_a_vehicle_with_other_actuator_names_must_match_the_recording(tmp_path, hover_null, spartan):
    rec = tmp_path / "renamed"
    _strip(hover_null, rec, (), rename={n: "x_" + n for n in names.ACTUATOR_NAMES})
    with pytest.raises(DiagnosisInputError, match="none of the vehicle's"):
        diagnose(rec, spartan, "full", rollouts=False)


def test_the_sam_description_loads_and_warns_about_its_pitch():
    with pytest.warns(UserWarning, match="hands over"):
        d = load_description("sam-short")
    assert d.summary().startswith("SAM-short (1 wing, 1 motor, no flaps, no collective")
    assert d.actuator_names == ("motor",) and not d.is_thor


def test_the_lumped_model_jacobians_match_finite_differences(tmp_path, hover_null):
    """The lumped model of THOR-Spartan's own description: its parameter Jacobians equal a
    central difference of its wrench, with a measured spin rate and with the integrated one."""
    from thor_dynamics.diagnosis.predictors import LumpedPredictor
    from thor_dynamics.diagnosis.setup import Setup

    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = load_description("sam-short")
    d = replace(d, actuator_names=("motor_port",), motors=(replace(d.motors[0], actuator="motor_port"),))
    f = load(hover_null, d)
    pred = LumpedPredictor(d)
    st = Setup(f, d, pred, "HOVER")
    names_ = st.calib_names
    lin = st.lin
    for j, k in enumerate(names_):
        th = dict(zip(names_, st.theta0))
        for sgn, store in ((1, "hi"), (-1, "lo")):
            th2 = dict(th)
            th2[k] = th[k] + sgn * 1e-4
            w = pred.linearise(f, st.u, names_, np.array([th2[n] for n in names_]), command_jacobians=False).wrench
            if store == "hi":
                hi = w
            else:
                lo = w
        fd = (hi - lo) / 2e-4
        assert np.allclose(lin.d_theta[:, :, j], fd, rtol=1e-5, atol=1e-9), k
    # without a spin-rate measurement the spin is integrated and sits at its torque balance
    f2 = replace(f, rates=np.full_like(f.rates, np.nan))
    wz = pred.spin(f2, st.u, dict(zip(names_, st.theta0)))
    tz = pred._wrench(st.u, wz, {})[:, 5]
    assert np.all(np.isfinite(wz)) and abs(np.median(tz)) < 0.05 * np.max(np.abs(pred._parts(st.u, wz, {})["lumped.drag_scale"][:, 5]))


@pytest.mark.skipif(not SHARED.exists(), reason="the SAM development logs (../shared/data/monocopter-ocp) are absent")
def test_a_real_sam_log_goes_through_import_and_diagnosis(tmp_path):
    src = SHARED / "OCP_MPC/paper_plots/short_traj_data/circle1.5/NMPC/MPC_short_circle_1.5_ms20250906_212033.mat"
    rec = tmp_path / "sam"
    maps = ROOT / "src/thor_msgs_py/thor_msgs_py/importers/maps"
    imp = subprocess.run([sys.executable, "-m", "thor_msgs_py.importers.cli", str(src), "--map",
                          str(maps / "sam_g4_short.yaml"), "--out", str(rec)], capture_output=True, text=True, timeout=120)
    assert imp.returncode == 0, imp.stderr
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = diagnose(rec, "sam-short", rollouts=False)
    seg = _seg(res)
    assert seg["channels_assessed"] == ["force_z_world", "torque_z_body"]
    assert res.findings["provenance"]["source_format"] == "mat"
    lift = _value(res, "lumped.lift_scale")
    assert lift["fitted"] and 0.2 < lift["value"] < 5 and lift["sigma"] < 0.1 * lift["value"]
    assert "not assessed" in res.verdict


# --------------------------------------------------------------------------- bad input

def _cli(*args):
    return subprocess.run([sys.executable, "-m", "thor_dynamics.diagnosis.cli", *args], capture_output=True, text=True,
                          timeout=300)


def test_missing_topics_are_listed_with_what_is_there(tmp_path, hover_null):
    bad = tmp_path / "no_mocap"
    _strip(hover_null, bad, (), keep=(names.TOPIC_IMU, names.TOPIC_MAG))
    r = _cli(str(bad), "--no-rollouts")
    assert r.returncode == 3 and "no position" in r.stderr and "/thor/imu" in r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_a_short_recording_is_not_identifiable_and_says_why(tmp_path, hover_null, spartan):
    short = tmp_path / "short"
    with RecordingWriter(short) as w:
        for topic, type_name, log_ns, payload in iter_raw(hover_null):
            if log_ns < 3e9:
                w.write_raw(topic, type_name, log_ns, payload)
    with pytest.raises(DiagnosisInputError, match="not identifiable"):
        diagnose(short, spartan, "full", rollouts=False)


def test_cli_rejects_unknown_model_and_vehicle(hover_null):
    r = _cli(str(hover_null), "--model", "nonsense")
    assert r.returncode == 2 and "--model" in r.stderr and "Traceback" not in r.stderr
    r = _cli(str(hover_null), "--vehicle", "/nonexistent.yaml")
    assert r.returncode == 2 and "--vehicle" in r.stderr and "Traceback" not in r.stderr


def test_diagnosis_core_imports_with_rclpy_unimportable():
    mods = ["thor_dynamics.diagnosis", "thor_dynamics.diagnosis.cli", "thor_dynamics.diagnosis.blind_benchmark",
            "thor_dynamics.diagnosis.truth_effects", "thor_dynamics.monocopter"]
    code = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'rclpy' or name.startswith('rclpy.'):\n"
        "            raise ImportError('rclpy is blocked in this test')\n"
        "sys.meta_path.insert(0, Block())\n"
        f"for m in {mods!r}:\n"
        "    __import__(m)\n"
        "assert not any(k == 'rclpy' or k.startswith('rclpy.') for k in sys.modules)\n"
        "print('ok')\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                          env=dict(os.environ))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "ok"


# --------------------------------------------------------------------------- the benchmark itself

def test_the_benchmark_runs_a_seed_and_scores_it(tmp_path):
    from thor_dynamics.diagnosis import blind_benchmark as bb

    rs = bb.run_seed(7, "hover_box", ("constant_wind",), str(tmp_path), duration_s=14.0)
    null, case = rs
    assert null["style"] == "null" and "named_any" in null
    assert case["family"] == "constant_wind" and case["dl"] > 0 and 1.0 <= case["dl_units"] <= 10.0
    assert case["named"] is True and case["param_error"] is not None and case["param_error"] < 0.5
    # what the recalibration took, beside the null twin's: the same parameters, near the vehicle's
    assert set(null["recalibration"]) == set(case["recalibration"]) and "hover_aero.k_wl" in null["recalibration"]
    assert abs(null["recalibration"]["hover_aero.k_wl"] / 0.0017 - 1) < 0.05
    assert bb.TUNING_SEEDS and bb.HELDOUT_SEEDS and not set(bb.TUNING_SEEDS) & set(bb.HELDOUT_SEEDS)
    assert not set(bb.SPENT_HELDOUT_SEEDS) & (set(bb.HELDOUT_SEEDS) | set(bb.TUNING_SEEDS))


def test_an_effect_flight_that_cannot_be_analysed_is_its_own_error_case(tmp_path, monkeypatch):
    """An effect that grounds the craft leaves a recording the diagnosis refuses: that case is an
    error, the seed's null twin and other cases stand (one such case lost a whole scenario)."""
    from thor_dynamics.diagnosis import blind_benchmark as bb

    real, calls = bb.diagnose, []

    def refuse_effects(rec, *a, **k):
        calls.append(rec)
        if len(calls) > 1 and "_constant_wind" in str(rec):
            raise DiagnosisInputError("not identifiable: 1.0 s of usable flight (need 4 s); dropped: 1 ground contact")
        return real(rec, *a, **k)

    monkeypatch.setattr(bb, "diagnose", refuse_effects)
    rs = bb.run_seed(7, "hover_box", ("constant_wind", "thrust_asymmetry"), str(tmp_path), duration_s=14.0)
    assert [r["family"] for r in rs] == [None, "constant_wind", "thrust_asymmetry"]
    assert "verdict" in rs[0] and "ground contact" in rs[1]["error"] and "named" in rs[2], rs


def test_a_thrust_fade_is_scored_on_the_span_the_diagnosis_analysed():
    """The drift candidate's time is normalised by the analysed segment's span, so a fade of
    rate r is a = -r x span there, not -r x the flight's length."""
    from types import SimpleNamespace

    from thor_dynamics.diagnosis import blind_benchmark as bb

    t = np.arange(0.0, 20.0, 0.01)
    mask = (t > 1.5) & (t < 19.0)
    st = SimpleNamespace(flight=SimpleNamespace(t=t), mask=mask)
    res = SimpleNamespace(segments=[SimpleNamespace(selector=None), SimpleNamespace(selector=SimpleNamespace(setup=st))])
    assert bb.drift_truth(res, 1e-3) == pytest.approx(-1e-3 * (18.99 - 1.51))


def test_the_com_sweep_refuses_bad_input(capsys):
    from thor_dynamics.diagnosis import com_sweep

    assert com_sweep.main(["--seeds", "1,x"]) == 2
    assert com_sweep.main(["--scenarios", "cruise_orbit"]) == 2
    assert com_sweep.main(["--offset-mm", "-1"]) == 2
    err = capsys.readouterr().err
    assert "--seeds" in err and "--scenarios" in err and "--offset-mm" in err and "Traceback" not in err


def test_the_wind_sweep_refuses_bad_speeds(capsys):
    from thor_dynamics.diagnosis import wind_sweep

    assert wind_sweep.main(["--speeds", "0.1,fast"]) == 2
    assert wind_sweep.main(["--speeds", "-1"]) == 2
    err = capsys.readouterr().err
    assert "--speeds" in err and "Traceback" not in err
    assert wind_sweep.main(["--lift-curve=-0.01,steep"]) == 2
    assert wind_sweep.main(["--lift-curve", "0.7"]) == 2
    err = capsys.readouterr().err
    assert err.count("--lift-curve") == 2 and "Traceback" not in err


def test_the_null_ablation_variants_take_away_what_they_say():
    """``all`` is the benchmark's null (same draws); a single variant keeps one imperfection."""
    from dataclasses import asdict

    from thor_dynamics.diagnosis import blind_benchmark as bb
    from thor_dynamics.diagnosis import null_ablation as na
    from thor_dynamics.params import load_vehicle

    p0 = load_vehicle("spartan")
    truth_p, plugs, imp = bb.imperfections(p0, np.random.default_rng(9302))
    p, pl, edit, sensors = na.variant_inputs(p0, 9302, "all")
    assert asdict(p) == asdict(truth_p) and len(pl) == 3 and sensors == (True, True)
    assert edit == {"mocap_misalignment": tuple(imp["mocap_misalignment_rad"])}
    p, pl, edit, sensors = na.variant_inputs(p0, 9302, "none-ideal-sensors")
    assert asdict(p) == asdict(p0) and pl == [] and edit == {} and sensors == (False, False)
    p, pl, _, sensors = na.variant_inputs(p0, 9302, "all-no-sensor-noise")
    assert asdict(p) == asdict(truth_p) and len(pl) == 3 and sensors == (False, True)
    assert na.variant_inputs(p0, 9302, "com-no-sensor-biases")[3] == (True, False)
    p, pl, edit, _ = na.variant_inputs(p0, 9302, "k_wd")
    assert p.hover_aero.k_wd == pytest.approx(p0.hover_aero.k_wd * imp["k_wd_factor"]) and p.hover_aero.k_wd != p0.hover_aero.k_wd
    assert p.hover_aero.k_wl == p0.hover_aero.k_wl and pl == [] and edit == {}
    _, pl, edit, _ = na.variant_inputs(p0, 9302, "rotor")
    assert len(pl) == 1 and pl[0] is not plugs[2] and type(pl[0]) is type(plugs[2]) and edit == {}
    _, pl, edit, _ = na.variant_inputs(p0, 9302, "align")
    assert pl == [] and edit == {"mocap_misalignment": tuple(imp["mocap_misalignment_rad"])}
    with pytest.raises(ValueError, match="unknown variant"):
        na.variant_inputs(p0, 9302, "k_xx")


def test_sensor_biases_and_noise_switch_off_separately_with_the_same_draws(spartan):
    from thor_dynamics.model import initial_state

    x = np.asarray(initial_state(spartan), dtype=float)
    f = np.array([0.0, 0.0, 9.81])
    full = SensorSuite(spartan, np.random.default_rng(5))
    biases_only = SensorSuite(spartan, np.random.default_rng(5), noise=False, biases=True)
    noise_only = SensorSuite(spartan, np.random.default_rng(5), biases=False)
    assert np.array_equal(biases_only.gyro_bias, full.gyro_bias) and np.any(full.gyro_bias != 0)
    assert not np.any(noise_only.gyro_bias) and not np.any(noise_only.accel_bias)
    a, b, c = (s.imu(0, x, f).gyro_rad_s for s in (full, biases_only, noise_only))
    # full = truth + bias + noise; biases only = truth + bias; noise only = truth + the same noise
    assert np.allclose(np.subtract(a, b), np.subtract(c, x[10:13])) and np.allclose(np.subtract(b, x[10:13]), full.gyro_bias)


def test_the_null_ablation_refuses_bad_input(capsys):
    from thor_dynamics.diagnosis import null_ablation

    assert null_ablation.main(["--seed", "1", "--variants", "all,bogus"]) == 2
    assert null_ablation.main(["--seed", "1", "--scenario", "orbit"]) == 2
    assert null_ablation.main(["--seed", "1", "--candidate", "nope"]) == 2
    assert null_ablation.main(["--seed", "1", "--scenario", "hover_box", "--variants", "cd0"]) == 2
    err = capsys.readouterr().err
    assert "bogus" in err and "--scenario" in err and "--candidate" in err and "section imperfections" in err
    assert null_ablation.main(["--seed", "1", "--launch-velocities", "0.1,x"]) == 2
    assert null_ablation.main(["--seed", "1", "--scenario", "hover_box", "--launch-velocities", "0.1"]) == 2
    err2 = capsys.readouterr().err
    assert err2.count("--launch-velocities") == 2 and "Traceback" not in err + err2


def test_a_hand_launch_can_throw_the_craft_sideways(tmp_path, spartan):
    """The lift test released at 0.2 m/s along x has moved ~0.2 m after 1 s; released still, ~0."""
    from thor_dynamics.scenarios import run_scenario

    moved = []
    for vx in (0.0, 0.2):
        s = run_scenario(spartan, "lift_test", 3, tmp_path / f"l{vx}", duration_s=1.0, sensor_noise=False,
                         launch_velocity_m_s=(vx, 0.0, 0.0))
        assert s.error is None
        moved.append(float(s.final_state[0]))
    assert abs(moved[0]) < 0.02 and 0.12 < moved[1] < 0.21, moved


def test_the_null_ablation_takes_the_cruise_section_apart():
    """On THOR-Mini ``all`` carries the benchmark's section factors (same generator); ``cd0``
    keeps that one alone."""
    from dataclasses import asdict

    from thor_dynamics.diagnosis import blind_benchmark as bb
    from thor_dynamics.diagnosis import null_ablation as na
    from thor_dynamics.params import load_vehicle

    mini = load_vehicle("mini")
    truth_p, _plugs, _imp = bb.imperfections(mini, np.random.default_rng(9410))
    truth_p, sec = bb.section_imperfections(truth_p, np.random.default_rng([9410, 0x5EC]))
    p, pl, _edit, _noise = na.variant_inputs(mini, 9410, "all")
    assert asdict(p) == asdict(truth_p) and len(pl) == 3
    p, pl, edit, _ = na.variant_inputs(mini, 9410, "cd0")
    assert p.section.cd0 == pytest.approx(mini.section.cd0 * sec["section_cd0_factor"]) and p.section.cd0 != mini.section.cd0
    assert p.section.cl_delta == mini.section.cl_delta and p.hover_aero == mini.hover_aero and pl == [] and edit == {}
