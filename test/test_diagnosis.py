"""Model-mismatch diagnosis (issue 6): the paper's storyline, candidates, null cases, bad input."""
from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from thor_dynamics.model import BASE_HOVER_OPTIONS, ModelOptions
from thor_dynamics.scenarios import run_scenario
from thor_dynamics.diagnosis import LIBRARY, DiagnosisInputError, Diagnoser, Settings, diagnose, load_flight
from thor_dynamics.diagnosis.analysis import window_candidate
from thor_dynamics.diagnosis.candidates import by_name
from thor_dynamics.diagnosis import blind_benchmark as bb
from thor_msgs_py import cdr, names
from thor_msgs_py.recording import RecordingWriter, iter_raw
from thor_msgs_py.samples import ImuSample

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def lift_recording(tmp_path_factory, spartan):
    """A lift test whose truth has disc drag, ground effect (C-B) and climb inflow (ModelOptions())."""
    out = tmp_path_factory.mktemp("diag") / "lift"
    s = run_scenario(spartan, "lift_test", 4, out, duration_s=25.0, options=ModelOptions())
    assert s.error is None
    return out


@pytest.fixture(scope="module")
def storyline(lift_recording, spartan, tmp_path_factory):
    out = tmp_path_factory.mktemp("diag_report")
    return diagnose(lift_recording, spartan, "base", out=out), out


def _param(findings, name):
    return {r["name"]: r for r in findings["final_parameters"]}[name]


def test_storyline_names_disc_drag_and_ground_effect_and_recovers_parameters(storyline, spartan):
    res, out = storyline
    f = res.findings
    families = {e["family"] for e in f["named"]}
    assert "ground_effect" in families and "disc_drag" in families
    assert any(e["candidate"] == "ground_effect_cheeseman_bennett" for e in f["named"])
    # each named candidate improved the held-out 1 s rollouts in its own channels (the gate)
    for e in f["named"]:
        oe = e["output_error"]
        assert oe["ok"] and oe["own_channels"]
        assert all(oe["heldout_rmse_after"][c] < oe["heldout_rmse_before"][c] for c in oe["own_channels"])
    h = spartan.hover_aero
    assert abs(_param(f, "hover_aero.k_wl")["value"] / h.k_wl - 1) < 0.10
    assert abs(_param(f, "hover_aero.k_dd")["value"] / h.k_dd - 1) < 0.10
    assert abs(_param(f, "hover_aero.k_wd")["value"] / h.k_wd - 1) < 0.10
    # the base model alone absorbs the ground effect into k_wl (too high when flying in it)
    recal = {r["name"]: r["value"] for r in f["recalibration"]}
    assert recal["hover_aero.k_wl"] > 1.1 * h.k_wl
    # c_ge: the flight never goes below z = R/2, and the report says so instead of fitting it
    assert not any("c_ge" in r["name"] for r in f["final_parameters"])


def test_storyline_fit_improves_on_held_out_segments_and_writes_the_report(storyline):
    res, out = storyline
    f = res.findings
    sh = f["short_horizon_heldout"]
    assert sh["segments"] >= 5
    for c in ("vel_z", "pos_z", "omega_z"):
        assert sh["after"][c] < 0.3 * sh["before"][c]
    ol = f["open_loop_rmse"]
    assert ol["augmented"]["vel_z"] < 0.5 * ol["base_nominal"]["vel_z"]
    # the residual of the recalibrated base model lives in F_z, and with altitude / climb / spin
    loc = f["location"]["force_z_world"]
    assert loc["slow_rms_weighted"] > 3.0
    assert {c["variable"] for c in loc["correlates_with"]} & {"altitude", "vel_z", "omega_z"}
    assert json.loads((out / "findings.json").read_text())["verdict"] == f["verdict"]
    md = (out / "report.md").read_text()
    assert "ground effect" in md and "disc drag" in md
    assert (out / "overlay.png").stat().st_size > 10000


def test_null_recording_against_its_own_model_names_nothing(lift_recording, spartan):
    res = diagnose(lift_recording, spartan, "full", rollouts=False)
    f = res.findings
    assert f["named"] == [] and f["unexplained"] == [] and f["imu"]["named"] == []
    assert f["verdict"].startswith("nothing missing")
    assert f["plausibility"]["message"] == ""


@pytest.fixture(scope="module")
def null_diagnoser(lift_recording, spartan):
    data = load_flight(lift_recording, spartan.geometry.rest_height_m)
    return Diagnoser(data, spartan, ModelOptions(), Settings())


TRUE_VALUES = {
    "precession_mismatch": [2.0], "thrust_asymmetry": [0.004], "com_offset": [8e-4, -5e-4],
    "products_of_inertia": [2e-4, -1e-4], "constant_wind": [0.03, -0.02, 0.05, 0.1],
}
TRUE_NONLINEAR = {"motor_lag": 0.05, "time_offset": 0.04}


@pytest.mark.parametrize("name", list(TRUE_VALUES) + list(TRUE_NONLINEAR))
def test_each_extra_candidate_recovers_its_parameters_on_clean_synthetic_data(null_diagnoser, name):
    """Synthetic measurement = the model's prediction + the candidate's own term (+ small noise)."""
    d = null_diagnoser
    cand = by_name(name)
    pr = d.problem(d.opts)
    rng = np.random.default_rng(7)
    base_y = pr.fixed + pr.cols @ pr.theta0
    offset, cols = d.candidate_columns(cand, TRUE_NONLINEAR.get(name))
    y = base_y.copy()
    if offset is not None:
        y += offset
    if name in TRUE_VALUES:
        y += cols @ np.array(TRUE_VALUES[name])
    saved = pr.y
    try:
        pr.y = y + rng.normal(0.0, 0.3, y.shape) / d.weights
        before = d.fit(d.opts)
        _o, extras, fit = d.fit_candidate(d.opts, [], cand)
    finally:
        pr.y = saved
    if name in TRUE_VALUES:
        got = np.array([fit.values[fit.names.index(f"{name}.{p}")] for p in cand.params])
        true = np.array(TRUE_VALUES[name])
        if name == "constant_wind":
            # D and E are seen only through the small horizontal speeds of a lift test (their
            # drag is ~0.04 mN rms here, below the noise) and v_h, |v_h| v_h are nearly
            # collinear: neither is identified; the wind force is, and the fitted drag does
            # not distort it (its force stays a few per cent of the wind's)
            assert got[:2] == pytest.approx(true[:2], rel=0.05)
            drag_got = cols[:, :, 2:4] @ got[2:4]
            ok = d.train | d.test
            assert np.sqrt(np.mean(drag_got[ok] ** 2)) < 0.05 * np.linalg.norm(true[:2])
        else:
            for g, t in zip(got, true):
                assert g == pytest.approx(t, rel=0.05, abs=1e-3 * np.max(np.abs(true)))
    else:
        assert extras[-1][1] == pytest.approx(TRUE_NONLINEAR[name], rel=0.10)
    ok, score = d.passes(before, fit)
    # the precession mismatch (body-x torque proportional to omega_z) has the shape of a
    # residual gyro-y bias through w x I w (Eq. 3); it passes because the nuisance bias is
    # bounded by the mocap check (Settings.gyro_nuisance_bound_se)
    assert ok, score


def test_gyro_nuisance_is_bounded_by_the_mocap_check_and_leaves_a_body_torque_to_its_candidate(null_diagnoser):
    """A body-x torque proportional to omega_z (a precession mismatch of 4 rad/s, ~1.3 mN m,
    i.e. a gyro-y bias of ~17 mrad/s through w x I w) must not be taken by the nuisance gyro
    bias beyond k standard errors of the mocap check; the candidate then improves the held-out
    blocks. Without the bound the nuisance takes it whole and the candidate gains nothing."""
    d = null_diagnoser
    cand = by_name("precession_mismatch")
    pr = d.problem(d.opts)
    rng = np.random.default_rng(3)
    _off, cols = d.candidate_columns(cand, None)
    y = pr.fixed + pr.cols @ pr.theta0 + cols @ np.array([4.0])
    saved = pr.y
    j = pr.free.index("nuisance.gyro_bias_y")
    bound = d.s.gyro_nuisance_bound_se * d.imu["gyro_bias_rad_s"]["se"][1]
    try:
        pr.y = y + rng.normal(0.0, 0.3, y.shape) / d.weights
        before = d.fit(d.opts)
        _o, _e, fit = d.fit_candidate(d.opts, [], cand)
        settings = d.s
        d.s = dataclasses.replace(settings, gyro_nuisance_bound_se=1e6)
        try:
            ub_before = d.fit(d.opts)
            _o, _e, ub_fit = d.fit_candidate(d.opts, [], cand)
            ub_score = d.passes(ub_before, ub_fit)[1]
        finally:
            d.s = settings
    finally:
        pr.y = saved
    assert abs(before.values[j]) <= bound * (1 + 1e-9)
    assert fit.values[fit.names.index("precession_mismatch.dOmega [rad/s]")] == pytest.approx(4.0, rel=0.05)
    ok, score = d.passes(before, fit)
    assert ok and score["heldout_gain"] > 0.5, score
    # the unbounded nuisance swallows the torque: far beyond the mocap bound, nothing left held out
    assert abs(ub_before.values[j]) > 2 * bound
    assert ub_score["heldout_gain"] < 0.1


@pytest.mark.parametrize("name,key,true", [("disc_drag", "hover_aero.k_dd", 3.0)])
def test_options_candidate_recovers_its_parameter_on_synthetic_data(lift_recording, spartan, name, key, true):
    data = load_flight(lift_recording, spartan.geometry.rest_height_m)
    d = Diagnoser(data, spartan, BASE_HOVER_OPTIONS, Settings())
    cand = by_name(name)
    variant = ModelOptions(**{**BASE_HOVER_OPTIONS.__dict__, **cand.options})
    pv = d.problem(variant)
    theta = pv.theta0.copy()
    theta[list(pv.free).index(key)] = true
    pb = d.problem(BASE_HOVER_OPTIONS)
    pb.y = pv.fixed + pv.cols @ theta + np.random.default_rng(3).normal(0.0, 0.3, pb.y.shape) / d.weights
    pv.y = pb.y
    before = d.fit(BASE_HOVER_OPTIONS)
    _o, _e, fit = d.fit_candidate(BASE_HOVER_OPTIONS, [], cand)
    assert fit.values[fit.names.index(key)] == pytest.approx(true, rel=0.05)
    assert d.passes(before, fit)[0]


def test_library_covers_the_required_effects():
    have = {c.name for c in LIBRARY}
    need = {"ground_effect_cheeseman_bennett", "ground_effect_printed", "disc_drag", "climb_inflow",
            "freestream_thrust_loss", "precession_mismatch", "flaps", "motor_lag", "servo_lag", "thrust_asymmetry",
            "constant_wind", "com_offset", "products_of_inertia", "time_offset"}
    assert need <= have
    for c in LIBRARY:
        assert c.formula and c.signature and c.label


def test_blind_cases_wind_and_null(tmp_path, spartan):
    cases = [{"id": "w", "style": "single", "kinds": ["wind"], "seed": 11, "factor": [2.5]},
             {"id": "g", "style": "single", "kinds": ["imu_bias"], "seed": 12, "factor": [2.5]},
             {"id": "n", "style": "null", "kinds": [], "seed": 13, "factor": []}]
    res = [bb.run_case(c, spartan, tmp_path, 16.0, Settings()) for c in cases]
    assert res[0]["hits"] == {"wind": True} and res[0]["false_named"] == []
    assert res[0]["param_error"]["wind"] < 0.3
    assert res[1]["hits"] == {"imu_bias": True}
    assert res[2]["named"] == []
    s = bb.summarise(res)
    assert s["detection_rate"] == 1.0 and s["false_naming_rate_null"] == 0.0


# --------------------------------------------------------------------------- bad input

def _copy(src: Path, dst: Path, keep=None, edit=None) -> None:
    with RecordingWriter(dst) as w:
        for topic, type_name, log_ns, payload in iter_raw(src):
            if keep is not None and not keep(topic, log_ns):
                continue
            if edit is not None:
                payload = edit(topic, log_ns, payload)
            w.write_raw(topic, type_name, log_ns, payload)


def _cli(*args):
    env = dict(os.environ, PYTHONPATH=str(ROOT / "test"))
    return subprocess.run([sys.executable, "-m", "thor_dynamics.diagnosis.cli", *args], capture_output=True,
                          text=True, env=env, timeout=120)


def test_missing_topics_are_listed_with_what_is_there(lift_recording, tmp_path):
    bad = tmp_path / "no_mocap"
    _copy(lift_recording, bad, keep=lambda t, _n: t in (names.TOPIC_IMU, names.TOPIC_MAG))
    r = _cli(str(bad), "--no-rollouts")
    assert r.returncode == 3
    assert "missing topics /thor/mocap/pose, /thor/actuators" in r.stderr and "/thor/imu" in r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_short_recording_is_not_identifiable(lift_recording, tmp_path, spartan):
    short = tmp_path / "short"
    _copy(lift_recording, short, keep=lambda _t, n: n < 3_000_000_000)
    with pytest.raises(DiagnosisInputError, match="not identifiable"):
        diagnose(short, spartan, "base", rollouts=False)
    r = _cli(str(short), "--no-rollouts")
    assert r.returncode == 3 and "not identifiable" in r.stderr


def test_gaps_and_nan_are_dropped_and_reported(lift_recording, tmp_path, spartan):
    gappy = tmp_path / "gappy"

    def edit(topic, log_ns, payload):
        if topic == names.TOPIC_IMU and 20_000_000_000 <= log_ns < 20_050_000_000:
            s = cdr.decode_imu(payload)
            return cdr.encode_imu(ImuSample(s.stamp_ns, (math.nan, 0.0, 0.0), s.specific_force_m_s2, None))
        return payload

    _copy(lift_recording, gappy, keep=lambda t, n: not (t == names.TOPIC_MOCAP_POSE and 12e9 <= n < 13e9), edit=edit)
    f = diagnose(gappy, spartan, "full", rollouts=False).findings
    reasons = {d["reason"] for d in f["dropped_segments"]}
    assert "mocap gap or non-finite pose" in reasons and "IMU gap or non-finite sample" in reasons
    gap = [d for d in f["dropped_segments"] if d["reason"].startswith("mocap")][0]
    assert 11.9 <= gap["t0_s"] <= 12.1 and 12.9 <= gap["t1_s"] <= 13.1
    assert f["named"] == []


def test_other_vehicle_is_flagged_as_implausible(lift_recording, spartan):
    f = diagnose(lift_recording, "mini", "full", rollouts=False).findings
    assert "another vehicle" in f["plausibility"]["message"]


def test_cli_rejects_unknown_model_and_vehicle(lift_recording):
    r = _cli(str(lift_recording), "--model", "nonsense")
    assert r.returncode == 2 and "--model" in r.stderr and "Traceback" not in r.stderr
    r = _cli(str(lift_recording), "--vehicle", "/nonexistent.yaml")
    assert r.returncode == 2 and "--vehicle" in r.stderr and "Traceback" not in r.stderr


def test_diagnosis_core_imports_with_rclpy_unimportable():
    mods = ["thor_dynamics.diagnosis", "thor_dynamics.diagnosis.cli", "thor_dynamics.diagnosis.blind_benchmark",
            "thor_dynamics.diagnosis.truth_effects", "thor_dynamics.diagnosis.replay"]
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
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "ok"


def test_printed_ground_effect_truth_is_told_apart_and_c_ge_reported_not_identifiable(tmp_path, spartan):
    """Truth with Eq. (25) as printed: the printed form is named, not C-B; c_ge is not fitted
    because the craft never flies below z = R/2 (below it the lift falls to c_ge = 15 %)."""
    rec = tmp_path / "printed"
    assert run_scenario(spartan, "lift_test", 4, rec, duration_s=20.0,
                        options=ModelOptions(ground_effect="printed")).error is None
    f = diagnose(rec, spartan, "base", rollouts=False).findings
    names_ = {e["candidate"] for e in f["named"]}
    assert "ground_effect_printed" in names_ and "ground_effect_cheeseman_bennett" not in names_
    assert abs(_param(f, "hover_aero.k_wl")["value"] / spartan.hover_aero.k_wl - 1) < 0.10
    assert any(n.startswith("c_ge not identifiable: 0 usable samples below z = R/2") for n in f["notes"])


# --------------------------------------------------------------------------- c_ge from a lift test from the ground

#: The truth's c_ge for the lift test from the ground: the lift on the skids (c_ge x the free
#: lift, Eq. 25 as printed) exceeds the weight at 31 rad/s, so the craft flies below R/2.
GROUND_C_GE = 1.3


@pytest.fixture(scope="module")
def ground_lift(tmp_path_factory, spartan):
    """``ground_lift_test`` (30 s: on the skids, lift-off, hover, landing, lift-off, hover),
    truth Eq. (25) as printed with c_ge = 1.3, disc drag and climb inflow; diagnosed against
    the base model with the table's c_ge = 0.15."""
    truth = dataclasses.replace(spartan, hover_aero=dataclasses.replace(spartan.hover_aero, c_ge=GROUND_C_GE))
    rec = tmp_path_factory.mktemp("diag_ground") / "ground_lift"
    s = run_scenario(truth, "ground_lift_test", 4, rec, duration_s=30.0, options=ModelOptions(ground_effect="printed"))
    assert s.error is None
    return diagnose(rec, spartan, "base", out=tmp_path_factory.mktemp("diag_ground_report")).findings, truth


def test_ground_lift_test_names_printed_ground_effect_and_disc_drag_and_recovers_c_ge(ground_lift, spartan):
    f, truth = ground_lift
    names_ = [e["candidate"] for e in f["named"]]
    assert "ground_effect_printed" in names_ and "disc_drag" in names_
    assert "ground_effect_cheeseman_bennett" not in names_
    for key in ("k_wl", "c_ge", "k_dd"):
        true = getattr(truth.hover_aero, key)
        assert abs(_param(f, f"hover_aero.{key}")["value"] / true - 1) < 0.10, key
    # c_ge comes from the data: the vehicle's table value the fit starts from is 8.7x off
    assert abs(spartan.hover_aero.c_ge / GROUND_C_GE - 1) > 0.5
    assert any("usable samples there; fitted with the printed form" in n for n in f["notes"])
    # climb inflow, whose rollouts alone got worse, came in together with the ground effect
    joint = {e["candidate"]: e.get("joint_with") for e in f["named"]}
    assert joint.get("climb_inflow") == "ground_effect_printed"
    sh = f["short_horizon_heldout"]
    assert sh["after"]["vel_z"] < 0.5 * sh["before"]["vel_z"]


def test_ground_lift_test_stays_on_the_skids_with_the_table_c_ge(tmp_path, spartan):
    """With c_ge = 0.15 the lift on the skids is 15 % of the free lift: no lift-off, which is
    why a free flight of this vehicle cannot identify c_ge (docs/diagnosis.md)."""
    rest = spartan.geometry.rest_height_m
    s = run_scenario(spartan, "ground_lift_test", 1, tmp_path / "table", duration_s=10.0,
                     options=ModelOptions(ground_effect="printed"), sensor_noise=False)
    assert s.error is None and s.max_height_m < rest + 0.01
    s = run_scenario(spartan, "ground_lift_test", 1, tmp_path / "cb", duration_s=10.0, sensor_noise=False)
    assert s.error is None and s.max_height_m > rest + 0.1  # Cheeseman-Bennett: it lifts off


def test_whole_flight_open_loop_k_wl_is_a_floor_bound_plateau(ground_lift, storyline):
    """The paper's k_wl by "the lowest RMSE across the flight time" (Sec. 2.4.2): every value
    that keeps the simulated craft on the floor has the error of the recorded motion itself
    (bounded); every value that lifts it off climbs away without the ground effect's height
    stability (unbounded). So the lowest RMSE is a plateau that reaches far below the true
    k_wl: from the ground, an order of magnitude and more."""
    for s in (ground_lift[0]["paper_whole_flight_k_wl"], storyline[0].findings["paper_whole_flight_k_wl"]):
        assert s["ground_contact"]
        assert s["best_rest_fraction"] > 0.9
        assert s["best_rmse"] <= 1.01 * s["recorded_rms"]
        above = [r for r in s["scan"] if r["factor"] > s["plateau_ratio"][1]]
        assert above and all(r["rmse"] > 1.1 * s["best_rmse"] for r in above)
        assert max(r["final_height_m"] for r in above) > 5.0
    g = ground_lift[0]["paper_whole_flight_k_wl"]
    assert g["plateau_ratio"][0] <= 0.1 and g["recorded_rest_fraction"] > 0.2


# --------------------------------------------------------------------------- steady cyclic hover (issue 6 finding)

@pytest.fixture(scope="module")
def cyclic_hover(tmp_path_factory, spartan):
    """12 s of hover_box (electronic-swashplate cyclic, flaps once per revolution), truth ModelOptions().

    Seed 8 is one on which the diagnosis before the fix named "motor (ESC) lag" against the
    base model (as on the demo recording), although the truth has no motor lag.
    """
    from thor_control.scenarios import CONTROL_SCENARIOS

    out = tmp_path_factory.mktemp("diag_cyclic") / "hover_box"
    s = run_scenario(spartan, CONTROL_SCENARIOS["hover_box"], 8, out, duration_s=12.0)
    assert s.error is None
    return out


def test_cyclic_hover_against_the_base_model_names_no_physics_and_says_ground_effect_is_not_identifiable(
        cyclic_hover, spartan):
    f = diagnose(cyclic_hover, spartan, "base", rollouts=False).findings
    # what the base model lacks (disc drag, ground effect, blade inflow) is unexcited in a
    # steady hover at one height; nothing else is missing: no name at all
    assert f["named"] == [] and f["unexplained"] == [] and f["imu"]["named"] == []
    assert f["verdict"].startswith("nothing missing")
    assert not any(t["candidate"] == "motor_lag" and t["status"] == "passes" for t in f["tested"])
    # the ground effect is there but absorbed: k_wl recalibrates to the C-B ratio at the height
    assert f["not_identifiable"] == ["ground effect (constant height: absorbed into k_wl)"]
    assert "not identifiable from this flight: ground effect" in f["verdict"]
    recal = {r["name"]: r["value"] for r in f["recalibration"]}
    from thor_dynamics.model import ground_effect_ratio
    z = float(np.median(load_flight(cyclic_hover, spartan.geometry.rest_height_m).position[:, 2]))
    ratio = float(ground_effect_ratio(z, spartan, "cheeseman_bennett"))
    assert ratio > 1.1
    assert recal["hover_aero.k_wl"] / spartan.hover_aero.k_wl == pytest.approx(ratio, rel=0.02)


def test_cyclic_hover_against_its_own_model_names_nothing(cyclic_hover, spartan):
    f = diagnose(cyclic_hover, spartan, "full", rollouts=False).findings
    assert f["named"] == [] and f["unexplained"] == [] and f["imu"]["named"] == []
    assert f["verdict"] == "nothing missing: no candidate improves the held-out fit beyond the noise"
    assert f["not_identifiable"] == []  # the full model has the ground effect


def test_output_error_gate_rejects_a_lag_that_fits_closed_loop_noise(cyclic_hover, spartan):
    """The motor lag fitted by equation error lowers the torque_z equation error on the held-out
    blocks (gyro noise fed into the throttle by the rate loop) but predicts omega_z worse."""
    d = Diagnoser(load_flight(cyclic_hover, spartan.geometry.rest_height_m), spartan, BASE_HOVER_OPTIONS, Settings())
    before = d.fit(d.opts)
    o, ex, f = d.fit_candidate(d.opts, [], by_name("motor_lag"))
    assert f.chan_test[5] < before.chan_test[5]  # equation error alone would favour it
    chk = d.output_error_check((d.opts, [], before), (o, ex, f))
    assert chk["own_channels"] == ["omega_z"]
    assert chk["heldout_rmse_after"]["omega_z"] >= chk["heldout_rmse_before"]["omega_z"]
    assert chk["ok"] is False
    # with the equation-error thresholds relaxed so that noise passes them, the gate still
    # names nothing whose held-out rollouts do not improve in its own channels
    res = diagnose(cyclic_hover, spartan, "base", settings=Settings(bic_margin=-100.0, t_min=-100.0,
                                                                    min_gain=0.0), rollouts=False)
    for e in res.findings["named"]:
        oe = e["output_error"]
        assert oe["ok"] and all(oe["heldout_rmse_after"][c] < oe["heldout_rmse_before"][c] for c in oe["own_channels"])
    assert "motor_lag" not in {e["candidate"] for e in res.findings["named"]}


def test_commands_are_averaged_over_the_grid_interval_and_candidates_agree_at_zero(null_diagnoser):
    from thor_dynamics.diagnosis.candidates import lagged_command, shifted_command

    ctx = null_diagnoser.problem(null_diagnoser.opts).ctx
    tf, uf = ctx.fine_command()
    i = ctx.n // 2
    sel = (tf >= ctx.t[i] - 0.5 * ctx.data.dt - 1e-9) & (tf < ctx.t[i] + 0.5 * ctx.data.dt - 1e-9)
    assert np.allclose(ctx.u[i], uf[sel].mean(axis=0))
    # a zero delay and a vanishing lag reproduce the command the fit uses (no spurious offset)
    assert np.allclose(shifted_command(ctx, 0.0), ctx.u)
    assert np.allclose(lagged_command(ctx, [0, 1], 1e-7), ctx.u[:, 0:2], atol=1e-9)


def _spinning_flight(rng, omega=2 * math.pi * 6.0, radius=5e-4, duration=6.0, noise=5e-4):
    """A synthetic mocap track of a craft spinning at ``omega`` whose body-fixed in-plane force
    turns with the spin: a circle of ``radius`` at the spin rate on top of a slow drift, the
    positions sampled at 120 Hz with the Spartan's mocap noise and SG-differentiated as
    :func:`load_flight` does. Returns (data-like namespace, true position, velocity,
    acceleration, and the slow part of the acceleration)."""
    from types import SimpleNamespace

    from thor_dynamics.diagnosis.data import _sg

    dt = 1.0 / 120.0
    t = np.arange(0.0, duration, dt)
    c, s = np.cos(omega * t), np.sin(omega * t)
    slow_a = np.column_stack([0.2 * np.sin(0.7 * t), -0.1 * np.cos(0.4 * t), 0.3 * np.sin(0.5 * t)])
    pos = np.column_stack([0.05 * t - 0.2 * np.sin(0.7 * t) / 0.7**2 + radius * c,
                           -0.02 * t + 0.1 * np.cos(0.4 * t) / 0.4**2 + radius * s,
                           1.0 + 0.01 * t - 0.3 * np.sin(0.5 * t) / 0.5**2])
    vel = np.column_stack([0.05 - 0.2 * np.cos(0.7 * t) / 0.7 - radius * omega * s,
                           -0.02 - 0.1 * np.sin(0.4 * t) / 0.4 + radius * omega * c,
                           0.01 - 0.3 * np.cos(0.5 * t) / 0.5])
    acc = slow_a + np.column_stack([-radius * omega**2 * c, -radius * omega**2 * s, np.zeros_like(t)])
    meas = pos + rng.normal(0.0, noise, pos.shape)
    w = 31  # the SG window load_flight uses at 120 Hz (0.25 s)
    v_sg = np.column_stack([np.convolve(meas[:, j], _sg(w, 3, 1, dt), mode="same") for j in range(3)])
    data = SimpleNamespace(t=t, dt=dt, n=t.size, sg_window=w, position=meas, velocity=v_sg)
    return data, pos, vel, acc, slow_a


def test_rollout_initial_velocity_keeps_the_once_per_revolution_motion():
    """The SG window (0.26 s) is longer than a revolution: the plain SG velocity averages the
    circle of a body-fixed force out, and a model that has the force drifts from it; the
    model-consistent estimate puts it back, and with a model that lacks the force it is the
    SG velocity again (the same rule for base and augmented models)."""
    from types import SimpleNamespace

    from thor_dynamics.diagnosis.replay import initial_velocity

    # without noise the identity v(t0) = v_SG - sum_j c_j D_j is exact
    data, pos, vel, acc, slow_a = _spinning_flight(np.random.default_rng(5), noise=0.0)
    starts = np.arange(60, data.n - 200, 37)
    v_new = initial_velocity(SimpleNamespace(data=data), starts, acc)
    err_sg = np.sqrt(np.mean((data.velocity[starts] - vel[starts]) ** 2))
    assert err_sg > 3e-3  # the circle's 19 mm/s is largely averaged out by the SG velocity
    assert np.sqrt(np.mean((v_new - vel[starts]) ** 2)) < 0.01 * err_sg
    # with the mocap noise: what is left is the SG noise, well below the lost circle
    data, pos, vel, acc, slow_a = _spinning_flight(np.random.default_rng(5))
    diag = SimpleNamespace(data=data)
    v_new = initial_velocity(diag, starts, acc)
    v_sg = data.velocity[starts]
    err_sg = np.sqrt(np.mean((v_sg - vel[starts])[:, :2] ** 2))
    err_new = np.sqrt(np.mean((v_new - vel[starts])[:, :2] ** 2))
    assert err_new < 0.5 * err_sg
    # 1 s rollouts of the model with the force from the true position: v0 s + int int a
    per = 120
    rm = {}
    for label, v0 in (("sg", v_sg), ("new", v_new)):
        e = []
        for b, i in enumerate(starts):
            a = acc[i:i + per + 1]
            dv = np.concatenate([[np.zeros(3)], np.cumsum(0.5 * data.dt * (a[1:] + a[:-1]), axis=0)])
            dp = np.concatenate([[np.zeros(3)], np.cumsum(0.5 * data.dt * (dv[1:] + dv[:-1]), axis=0)])
            pred = pos[i] + v0[b] * data.dt * np.arange(per + 1)[:, None] + dp
            e.append(np.linalg.norm((pred - pos[i:i + per + 1])[:, :2], axis=1))
        rm[label] = float(np.sqrt(np.mean(np.concatenate(e) ** 2)))
    assert rm["new"] < 0.5 * rm["sg"], rm
    # a model without the force: nothing to add back, the estimate stays the SG velocity
    v_base = initial_velocity(diag, starts, slow_a)
    assert np.sqrt(np.mean((v_base - v_sg) ** 2)) < 0.01 * err_sg


def test_rollout_initial_attitude_averages_the_mocap_noise_through_the_gyro():
    """A coning spin at 6 rev/s: the mocap attitude (2 mrad noise) carried to each sample by the
    gyro (with a residual bias) and averaged is several times closer to the true tilt."""
    from types import SimpleNamespace

    from thor_dynamics.diagnosis.data import quat_mul, rotation_vector
    from thor_dynamics.diagnosis.predictor import rotations
    from thor_dynamics.diagnosis.replay import _exp_quat, initial_attitude

    def attitude(t):
        tilt = 0.05 * np.column_stack([np.cos(0.8 * t), np.sin(0.8 * t), np.zeros_like(t)])
        spin = np.column_stack([np.zeros_like(t), np.zeros_like(t), 2 * math.pi * 6.0 * t])
        return quat_mul(_exp_quat(tilt), _exp_quat(spin))

    rng = np.random.default_rng(9)
    t = np.arange(0.0, 6.0, 1.0 / 120.0)
    ti = np.arange(-0.05, 6.05, 1.0 / 500.0)
    h = 1e-5
    gyro = rotation_vector(quat_mul(attitude(ti - h) * np.array([1, -1, -1, -1]), attitude(ti + h))) / (2 * h)
    gyro += np.array([2e-3, -2e-3, 1e-3]) + rng.normal(0.0, 5e-3, gyro.shape)
    q_true = attitude(t)
    q_meas = quat_mul(q_true, _exp_quat(rng.normal(0.0, 2e-3, (t.size, 3))))
    data = SimpleNamespace(t=t, dt=t[1], n=t.size, sg_window=31, quaternion=q_meas, imu_t=ti, imu_gyro=gyro)
    diag = SimpleNamespace(data=data, imu={"gyro_bias_rad_s": {"estimate": [0.0, 0.0, 0.0]}})
    q_est = initial_attitude(diag)
    inner = slice(100, t.size - 100)
    zt = rotations(q_true)[inner, :, 2]
    tilt_err = {k: float(np.sqrt(np.mean(np.sum((rotations(q)[inner, :, 2] - zt) ** 2, axis=1))))
                for k, q in (("mocap", q_meas), ("estimate", q_est))}
    assert tilt_err["mocap"] > 1e-3
    assert tilt_err["estimate"] < 0.35 * tilt_err["mocap"], tilt_err


def test_rollouts_from_the_consistent_initial_state_track_the_truth_better(null_diagnoser):
    """The lift test diagnosed against its own model: 1 s held-out rollouts from the
    consistent initial state (gyro-averaged attitude, model-consistent velocity) track the
    measured horizontal position better than from the raw mocap attitude and SG velocity."""
    from thor_dynamics.diagnosis.replay import short_horizon

    d = null_diagnoser
    f = d.fit(d.opts)
    sg = short_horizon(d, d.opts, f, initial="sg")
    new = short_horizon(d, d.opts, f, initial="consistent")
    assert new["segments"] == sg["segments"] >= 5
    assert new["horizontal_position"] < 0.7 * sg["horizontal_position"], (new, sg)
    assert new["attitude"] < sg["attitude"]
    with pytest.raises(ValueError):
        short_horizon(d, d.opts, f, initial="oracle")


def test_a_rival_is_ambiguous_only_if_the_rollouts_cannot_tell_it_from_the_winner(null_diagnoser):
    """A rival that misses the output-error gate is listed as ambiguous only when its
    per-segment rollout RMSE in the winner's own channels is within the paired noise."""
    from types import SimpleNamespace

    d = null_diagnoser
    rng = np.random.default_rng(2)
    win = 1e-3 + 1e-4 * rng.standard_normal(12)
    best, close, far = (SimpleNamespace() for _ in range(3))
    saved = dict(d._sh_after)
    try:
        d._sh_after[id(best)] = (best, {"segments": 12, "per_segment": {"attitude": list(win)}})
        # within noise: the paired differences scatter about zero
        d._sh_after[id(close)] = (close, {"segments": 12,
                                          "per_segment": {"attitude": list(win + 2e-5 * rng.standard_normal(12))}})
        # consistently 5 % worse on every segment
        d._sh_after[id(far)] = (far, {"segments": 12, "per_segment": {"attitude": list(win * 1.05)}})
        chk = {"own_channels": ["attitude"]}
        assert d._rollouts_alike(best, close, chk)
        assert not d._rollouts_alike(best, far, chk)
        assert not d._rollouts_alike(best, SimpleNamespace(), chk)  # no rollouts: not ambiguous
    finally:
        d._sh_after.clear()
        d._sh_after.update(saved)


def test_the_windowed_wind_keeps_its_force_only(null_diagnoser):
    """Over a brief window only the wind's force is fitted (window_params): its drag terms,
    unidentifiable in a few seconds, would only cost BIC; a 6 s gust's force is recovered."""
    d = null_diagnoser
    cand = by_name("constant_wind")
    assert cand.window_params == 2 and cand.params[:2] == ("f_x [N]", "f_y [N]")
    pr = d.problem(d.opts)
    t = d.data.t
    mask = ((t > 8.0) & (t < 14.0)).astype(float)
    wc = window_candidate(cand, mask, 8.0, 14.0)
    _off, cols = d.candidate_columns(cand, None)
    true = np.array([0.01, -0.007])
    rng = np.random.default_rng(5)
    saved = pr.y
    try:
        pr.y = pr.fixed + pr.cols @ pr.theta0 + (cols[:, :, :2] @ true) * mask[:, None]
        pr.y = pr.y + rng.normal(0.0, 0.3, pr.y.shape) / d.weights
        before = d.fit(d.opts)
        _o, _e, fit = d.fit_candidate(d.opts, [], wc)
        _o, _e, full = d.fit_candidate(d.opts, [], window_candidate(dataclasses.replace(
            cand, window_params=None, label=cand.label + " with its drag"),
                                                                    mask, 8.0, 14.0))
    finally:
        pr.y = saved
    assert [n for n in fit.names if n.startswith("constant_wind")] == ["constant_wind.f_x [N]", "constant_wind.f_y [N]"]
    got = np.array([fit.values[fit.names.index(f"constant_wind.{p}")] for p in cand.params[:2]])
    assert np.linalg.norm(got - true) < 0.1 * np.linalg.norm(true)
    score = d.passes(before, fit)[1]
    assert score["delta_bic_eff"] < -d.s.bic_margin
    # the drag terms fit nothing more and cost 2 ln n_eff of BIC
    assert d.passes(before, full)[1]["delta_bic_eff"] > score["delta_bic_eff"] + math.log(before.n_eff)


def test_a_brief_residual_is_unexplained_in_time_and_its_spans_hold_the_peak(null_diagnoser):
    """A body torque active for 6 s whose mean a whole-flight term took (the residual +5.4
    outside, -8.5 inside, as on blind-benchmark seed 11 effect16) correlates with no measured
    variable, only with time: the fallback reports it with variable "time", and the spans for
    the windowed search hold the window (the run with the peak), not only the longest run."""
    d = null_diagnoser
    t = d.data.t
    f = d.fit(d.opts)
    inside = (t >= 8.0) & (t < 14.0)
    c = 4  # torque_y_body
    res = np.array(f.residual, copy=True)
    rng = np.random.default_rng(11)
    res[:, c] = np.where(inside, -8.5, 5.4) + rng.normal(0.0, 1.0, t.size)
    brief = d.fallback(dataclasses.replace(f, residual=res))
    entry = [u for u in brief if u["channel"] == "torque_y_body"]
    assert entry and entry[0]["variable"] == "time", brief
    spans = entry[0]["time_spans_s"]
    # the window itself, not widened: a centred 1 s mean crosses half a step at the step
    assert any(7.6 <= a <= 8.4 and 13.6 <= b <= 14.4 for a, b in spans), spans
    # the plain null residual leaves no such entry
    assert not [u for u in d.fallback(f) if u["variable"] == "time"]


def test_the_spans_of_a_growing_residual_include_its_quarter_peak_run(null_diagnoser):
    """A residual that grows within its window (a brief wind blowing the craft along, seed 7
    effect24) exceeds half its peak over the late part only; the quarter-peak run holding
    the peak is the window."""
    d = null_diagnoser
    t = d.data.t
    inside = (t >= 6.0) & (t < 12.0)
    slow = np.where(inside, 2.0 + (t - 6.0), 0.0)  # 2 at 6 s rising to 8 at 12 s
    spans = d.hot_spans(slow)
    half = [(a, b) for a, b in spans if a > 7.9]
    assert half and all(b <= 12.1 for _a, b in half), spans  # the half-peak run: 8-12 s
    assert any(5.9 <= a <= 6.1 and 11.8 <= b <= 12.1 for a, b in spans), spans
    d2 = Diagnoser(d.data, d.p, d.opts, dataclasses.replace(d.s, window_low_fraction=0.5))
    assert not any(a < 7.5 for a, _b in d2.hot_spans(slow))


def test_a_side_channel_is_worse_only_beyond_the_segment_noise(null_diagnoser):
    """The side-channel rule of the gate: one segment much worse among others unchanged is not
    "worse" (blind-benchmark seed 11 effect13: a wind's omega_z side channel, 3 segments, one
    at 2.7 m/s); consistently worse segments are; under 3 segments there is no spread: worse."""
    d = null_diagnoser
    before = {"per_segment": {"omega_z": [0.008, 0.011, 0.0228]}}
    outlier = {"per_segment": {"omega_z": [0.0092, 0.011, 0.0435]}}
    steady = {"per_segment": {"omega_z": [0.0096, 0.0132, 0.0274]}}
    assert not d._segments_worse(before, outlier, "omega_z")
    assert d._segments_worse(before, steady, "omega_z")
    two = {"per_segment": {"omega_z": [0.008, 0.011]}}
    assert d._segments_worse(two, {"per_segment": {"omega_z": [0.0081, 0.0111]}}, "omega_z")


def test_a_lag_and_a_delay_act_composed_and_are_separate_families(null_diagnoser):
    """Motor lag and a topic time offset are different physics (own families, so both can be
    named); together their wrench change is that of the composed command, not the sum of
    their separate first-order changes."""
    d = null_diagnoser
    lag, delay = by_name("motor_lag"), by_name("time_offset")
    assert lag.family != delay.family
    ctx = d.problem(d.opts).ctx
    t_fine, u_fine = ctx.fine_command()
    dt = float(t_fine[1] - t_fine[0])
    both = delay.command_transform(lag.command_transform(u_fine, 0.026, dt), -0.037, dt)
    want = ctx.observe(np.einsum("nij,nj->ni", ctx.lin.d_u, ctx.grid_average(both) - ctx.u))
    got = d.composed_offset([(delay, -0.037), (lag, 0.026)])
    ok = d.train | d.test
    assert np.allclose(got[ok], want[ok], rtol=1e-4, atol=1e-9)
    summed = d.candidate_columns(delay, -0.037)[0] + d.candidate_columns(lag, 0.026)[0]
    assert np.linalg.norm((summed - want)[ok]) > 0.05 * np.linalg.norm(want[ok])
    # a zero delay composes to the lag alone
    alone = d.composed_offset([(lag, 0.026), (delay, 0.0)])
    assert np.allclose(alone[ok], d.candidate_columns(lag, 0.026)[0][ok], rtol=1e-9, atol=1e-12)


def test_the_gyro_bias_standard_error_is_pooled_over_x_and_y(null_diagnoser):
    """The spin turns the body x/y axes through the mocap noise alike: one standard error for
    both (each alone is a 9-dof estimate that can come out half the other)."""
    se = null_diagnoser.imu["gyro_bias_rad_s"]["se"]
    assert se[0] == pytest.approx(se[1], rel=1e-12) and se[0] > 0


def test_held_out_consistency_by_block_share_is_judged_by_its_chance_level(null_diagnoser):
    """3 of 5 held-out blocks better (what a spurious term gives half the time; seed 11 null08's
    CoM offset, t = 0.49) is not consistent; 4 of 5 (chance 0.19) is, as is t > 1."""
    from thor_dynamics.diagnosis.analysis import _chance_at_least

    assert _chance_at_least(3, 5) == pytest.approx(0.5)
    assert _chance_at_least(4, 5) == pytest.approx(0.1875)
    assert _chance_at_least(2, 2) == pytest.approx(0.25)
    d = null_diagnoser
    before = d.fit(d.opts)
    base = np.full(5, 100.0)

    def after(diff):
        return dataclasses.replace(before, sse_train=0.95 * before.sse_train, sse_test=0.99 * before.sse_test,
                                   block_sse=base - np.array(diff, dtype=float), chan_test=0.95 * before.chan_test)

    b5 = dataclasses.replace(before, block_sse=base)
    three = d.passes(b5, after([3, 3, 3, -1, -7]))
    four = d.passes(b5, after([3, 3, 3, 3, -11]))
    assert three[1]["heldout_t"] < 1 and four[1]["heldout_t"] < 1
    assert not three[0]
    assert four[0], four[1]


def test_the_exchange_puts_the_true_torque_in_the_place_a_greedy_step_gave_another(null_diagnoser):
    """Truth: a precession mismatch (roll torque ~ omega_z) and a thrust asymmetry (pitch
    torque ~ throttle). Given products of inertia (two body-fixed torques ~ omega_z^2) in the
    first place and the asymmetry in the second, as the greedy selection of seed 11 effect37
    had it, the exchange takes the first out, searches its place again with the asymmetry in,
    and names the precession mismatch there."""
    d = null_diagnoser
    pr = d.problem(d.opts)
    prec, asym, poi = by_name("precession_mismatch"), by_name("thrust_asymmetry"), by_name("products_of_inertia")
    rng = np.random.default_rng(37)
    y = (pr.fixed + pr.cols @ pr.theta0 + d.candidate_columns(prec, None)[1] @ np.array([5.0])
         + d.candidate_columns(asym, None)[1] @ np.array([0.027]))
    saved, settings = pr.y, d.s
    try:
        pr.y = y + rng.normal(0.0, 0.3, y.shape) / d.weights
        d.s = dataclasses.replace(settings, output_error_gate=False)  # rollouts see the recording, not y
        extras = [(poi, None), (asym, None)]
        cur = d.fit(d.opts, extras)
        named = [{"candidate": "products_of_inertia", "family": poi.family},
                 {"candidate": "thrust_asymmetry", "family": asym.family}]
        new_named, new_extras, new_fit, fams = d._exchange(named, d.opts, extras, cur)
    finally:
        pr.y, d.s = saved, settings
    assert [e["candidate"] for e in new_named] == ["precession_mismatch", "thrust_asymmetry"]
    assert new_named[0]["replaces"] == "products_of_inertia"
    assert new_fit.values[new_fit.names.index("precession_mismatch.dOmega [rad/s]")] == pytest.approx(5.0, rel=0.05)
    assert {"precession_mismatch", "thrust_asymmetry"} <= fams


def test_a_rival_the_data_reject_against_the_winner_is_told_apart_not_ambiguous(null_diagnoser):
    """On clean synthetic data with a 50 ms motor lag, the time offset explains most of it too
    (it would pass alone), but its BIC_eff is worse than the lag's by more than bic_margin:
    told apart. Equal scores are not."""
    d = null_diagnoser
    pr = d.problem(d.opts)
    lag, delay = by_name("motor_lag"), by_name("time_offset")
    rng = np.random.default_rng(50)
    offset, _c = d.candidate_columns(lag, 0.05)
    saved = pr.y
    try:
        pr.y = pr.fixed + pr.cols @ pr.theta0 + offset + rng.normal(0.0, 0.3, pr.y.shape) / d.weights
        before = d.fit(d.opts)
        s_lag = d.passes(before, d.fit_candidate(d.opts, [], lag)[2])
        s_delay = d.passes(before, d.fit_candidate(d.opts, [], delay)[2])
    finally:
        pr.y = saved
    assert s_lag[0] and s_delay[0]
    assert s_delay[1]["heldout_gain"] >= d.s.ambiguity_ratio * s_lag[1]["heldout_gain"]  # a rival by gain
    assert d._told_apart(s_lag[1], s_delay[1], 1, 1)
    # a winner with more parameters may hold the rival with another effect: not told apart
    assert not d._told_apart(s_lag[1], s_delay[1], 2, 1)
    assert not d._told_apart(s_lag[1], s_lag[1], 1, 1)
    assert not d._told_apart(s_delay[1], s_lag[1], 1, 1)  # the better one is never told apart from the worse
