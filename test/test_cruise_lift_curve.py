"""The cruise section candidate (``cruise_lift_curve``): its columns against the truth plug-in
that flies the mismatch, a concealed lift-curve mismatch named with its value, silence on the
model's own flight, and the full flight's cruise still quiet."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from thor_dynamics.diagnosis import diagnose
from thor_dynamics.diagnosis import truth_effects as te
from thor_dynamics.diagnosis.blind_benchmark import imprint_metrics, signature
from thor_dynamics.diagnosis.library import by_name, section_stall_angle_rad
from thor_dynamics.scenarios import run_scenario
from thor_dynamics.section import load_table
from thor_msgs_py.names import ACTUATOR_NAMES

SEED = 20
DUR = 20.0
#: The concealed case: 1 % less lift per angle of attack (measured: k_L -0.0089 +- 0.0011, LR 62.7
#: against the bar 15.1). A lift *excess* of the same size is not named on this orbit (held out
#: not consistent at seeds 20, 22, 23; docs/diagnosis.md, known limits).
K_TRUE = -0.01
ERR = 0.25


def _fly(out: Path, p, plugs=(), scenario="cruise_orbit", seed=SEED, duration=DUR) -> Path:
    s = run_scenario(p, scenario, seed, out, duration_s=duration,
                     extra_physics=(("truth", te.Sum(list(plugs))),) if plugs else ())
    assert s.error is None, s.error
    return out


def _cruise(res) -> dict:
    return next(s for s in res.findings["segments"] if s["regime"] == "CRUISE")


@pytest.fixture(scope="module")
def null_cruise(tmp_path_factory, mini):
    """THOR-Mini's cruise orbit flown by the model under test itself, and its diagnosis."""
    rec = _fly(tmp_path_factory.mktemp("cruise_null") / "rec", mini)
    return rec, diagnose(rec, mini, "full", rollouts=False)


def test_the_stall_angle_is_read_from_the_table():
    # Sheldahl & Klimas NACA 0012, Re 160 000: C_l 0.8527 at 9 deg, 0.1325 at 10 deg
    assert math.degrees(section_stall_angle_rad(load_table())) == pytest.approx(9.0)


def test_columns_are_the_truth_plugins_wrench_to_first_order(null_cruise, mini):
    """The candidate's columns (the model's own wrench per unit C_l and C_d of each wing, its
    alpha from the model's lift direction) against the plug-in's exact, separately written
    Eqs. (30)-(40): a 1 % lift-curve scale and a 0.05 deg stall shift along the orbit."""
    _rec, res = null_cruise
    st = next(s for s in res.segments if s.selector is not None and s.selector.setup.regime == "CRUISE").selector.setup
    m = st.mask
    _off, cols = by_name("cruise_lift_curve").columns(st, 0.0)
    alpha = np.degrees(np.abs(st.pred.cruise_section(st.x, st.u).alpha_rad[m]))
    # the orbit trims past the table's stall: the stall shift has a column at the trim
    assert 11.0 < float(np.median(alpha)) < 13.0
    for j, (k, d) in enumerate(((0.01, 0.0), (0.0, math.radians(0.05)))):
        sig = signature(st, te.CruiseSectionMismatch(mini, k, d), ACTUATOR_NAMES)[m].ravel()
        col = (cols[:, :, j] * (k or d))[m].ravel()
        assert float(np.sqrt(np.mean(sig ** 2))) > 0.01  # N: a signature, not zeros
        assert float(sig @ col / (col @ col)) == pytest.approx(1.0, abs=0.02)
        assert np.corrcoef(sig, col)[0, 1] > 0.98


def test_the_model_under_test_on_its_own_cruise_names_nothing(null_cruise):
    _rec, res = null_cruise
    seg = _cruise(res)
    assert seg.get("analysed", True) and seg["named"] == [], res.verdict
    t = next(t for t in seg["tested"] if t["candidate"] == "cruise_lift_curve")
    assert t["status"] == "rejected" and t["lr"] < t["bar"], t
    # only the identifiable sub-form is fitted: the stall shift stays fixed
    assert list(t["values"]) == ["cruise_lift_curve.k_L [-]"], t


@pytest.mark.parametrize("k", [K_TRUE, -K_TRUE])
def test_a_concealed_lift_curve_mismatch_in_cruise_is_named(tmp_path, mini, null_cruise, k):
    """A cruise wing with 1 % less (or more) lift per angle of attack than the model's section
    data: the orbit looks normal (height within 1 m of the model's own flight, no divergence),
    and the diagnosis names ``cruise_lift_curve`` with k_L within ERR of the truth."""
    rec = _fly(tmp_path / "rec", mini, [te.CruiseSectionMismatch(mini, k, 0.0)])
    imp, imp0 = imprint_metrics(rec, mini), imprint_metrics(null_cruise[0], mini)
    assert abs(imp["height"] - imp0["height"]) < 1.0, (imp, imp0)
    res = diagnose(rec, mini, "full", rollouts=False)
    seg = _cruise(res)
    named = {e["candidate"] for e in seg["named"]}
    assert named == {"cruise_lift_curve"}, res.verdict
    e = next(e for e in seg["named"] if e["candidate"] == "cruise_lift_curve")
    assert abs(e["values"]["cruise_lift_curve.k_L [-]"] - k) < ERR * abs(k), e


def test_the_full_flights_cruise_still_says_nothing(tmp_path):
    """``thor-sim run --vehicle mini --scenario full_flight --duration 40 --seed 1`` and
    ``thor-diagnose``: the model's own flight, its cruise after the transition, stays quiet with
    the section candidate in the library."""
    import subprocess
    import sys

    bin_dir = Path(sys.executable).parent
    out = tmp_path / "ff"
    subprocess.run([str(bin_dir / "thor-sim"), "run", "--vehicle", "mini", "--scenario", "full_flight", "--duration",
                    "40", "--seed", "1", "--out", str(out)], check=True, capture_output=True, timeout=300)
    r = subprocess.run([str(bin_dir / "thor-diagnose"), str(out), "--vehicle", "mini"], check=True,
                       capture_output=True, text=True, timeout=300)
    assert "CRUISE: nothing beyond the noise" in r.stdout, r.stdout
