"""Parameter files: the paper's values, sources, the strict loader, and where the numbers close."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from thor_dynamics.model import ModelOptions, calibrated_chords, derivative_numpy, initial_state
from thor_dynamics.params import CONFIG_DIR, ParameterError, ParameterWarning, load_vehicle, source_of
from thor_dynamics.scenarios import trim_throttle
from thor_dynamics.section import load_table, parametric_coefficients_alpha

PAPER = {
    "spartan": {
        "rigid_body.mass_kg": 0.504, "control.omega_z_target_rad_s": 31.0, "control.yaw_rate_kp": 0.0820,
        "control.yaw_rate_ki": 0.0400, "control.collective_kp": 0.5, "control.cyclic_kp": 0.3,
        "actuators.hover_wing_angle_rad": 0.262, "hover_aero.k_wd": 0.0079, "hover_aero.k_wl": 0.00170,
        "hover_aero.c_ge": 0.15, "hover_aero.k_dd": 3.889, "hover_aero.k_fl": 2.586e-5, "hover_aero.k_fd": 1.850e-5,
        "actuators.flap_limit_rad": math.pi / 8,
    },
    "mini": {
        "rigid_body.mass_kg": 0.540, "control.omega_z_target_rad_s": 33.0, "control.yaw_rate_kp": 0.0820,
        "control.yaw_rate_ki": 0.0120, "control.collective_kp": 0.5, "control.cyclic_kp": 0.3,
        "actuators.hover_wing_angle_rad": 0.262, "actuators.cruise_wing_angle_rad": math.pi / 2,
    },
}


def _get(p, key):
    g, k = key.split(".")
    return getattr(getattr(p, g), k)


@pytest.mark.parametrize("vehicle", ["spartan", "mini"])
def test_paper_values_and_sources(vehicle):
    p = load_vehicle(vehicle)
    for key, value in PAPER[vehicle].items():
        assert _get(p, key) == pytest.approx(value, rel=1e-4), key
        src = source_of(p, key)
        assert ("Table A." in src or "Eq" in src or "Sec." in src or "INTERFACES" in src), (key, src)
    # every leaf carries a source, either the paper or "assumed: <reason>"
    assert len(p.sources) >= 70
    for key, src in p.sources:
        assert src.startswith("assumed:") or any(w in src for w in ("Table", "Eq", "Sec.", "INTERFACES", "unused")), key
        if src.startswith("assumed:"):
            assert len(src) > len("assumed: ") + 5, f"{key}: an assumed value needs its reason"
    eig = np.linalg.eigvalsh(p.inertia)
    assert np.all(eig > 0)
    assert p.inertia[2, 2] > p.inertia[1, 1] > p.inertia[0, 0], "Sec. 2.2: Izz > Iyy > Ixx"


def _write_modified(tmp_path: Path, edit) -> Path:
    raw = yaml.safe_load((CONFIG_DIR / "spartan.yaml").read_text())
    edit(raw)
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(raw))
    return f


@pytest.mark.parametrize("edit, words", [
    (lambda r: r["rigid_body"].update(extra_key={"value": 1.0, "source": "x"}), ["unknown key", "rigid_body.extra_key"]),
    (lambda r: r["hover_aero"].pop("k_wl"), ["missing key", "hover_aero.k_wl"]),
    (lambda r: r["rigid_body"]["mass_kg"].update(value="heavy"), ["rigid_body.mass_kg", "number"]),
    (lambda r: r["rigid_body"]["mass_kg"].update(value=-0.5), ["rigid_body.mass_kg", "-0.5", "> 0"]),
    (lambda r: r["rigid_body"]["inertia_kg_m2"].update(value=[[0.003, 0, 0], [0, -0.029, 0], [0, 0, 0.03]]),
     ["inertia_kg_m2", "positive definite"]),
    (lambda r: r["rigid_body"]["inertia_kg_m2"].update(value=[[0.003, 0.001, 0], [0, 0.029, 0], [0, 0, 0.03]]),
     ["inertia_kg_m2", "symmetric"]),
    (lambda r: r["actuators"]["flap_limit_rad"].update(value=2.0), ["actuators.flap_limit_rad", "2.0", "pi/2"]),
    (lambda r: r["geometry"]["n_blade_elements"].update(value=20), ["n_blade_elements", "40"]),
    (lambda r: r["hover_aero"]["k_dd"].pop("source"), ["hover_aero.k_dd", "value", "source"]),
    (lambda r: r["motor"]["spin_port"].update(value=0), ["motor.spin_port", "+1 or -1"]),
    (lambda r: r["environment"]["air_density_kg_m3"].update(value=float("nan")), ["air_density_kg_m3", "finite"]),
])
def test_strict_loader_refuses(tmp_path, edit, words):
    f = _write_modified(tmp_path, edit)
    with pytest.raises(ParameterError) as err:
        load_vehicle(f)
    msg = str(err.value)
    assert str(f) in msg
    for w in words:
        assert w in msg, (w, msg)


def test_loader_refuses_missing_file_and_unknown_vehicle(tmp_path):
    with pytest.raises(ParameterError, match="not found"):
        load_vehicle(tmp_path / "nope.yaml")
    with pytest.raises(ParameterError, match="unknown vehicle 'falcon'"):
        load_vehicle("falcon")


def test_bad_vehicle_files_get_one_line_naming_the_file(tmp_path):
    junk = tmp_path / "junk.yaml"
    junk.write_bytes(bytes(range(256)) * 8)
    braces = tmp_path / "braces.yaml"
    braces.write_text("{" * 200_000)
    huge = tmp_path / "huge.yaml"
    huge.write_text("{" * 5_000_000)
    folder = tmp_path / "x.yaml"
    folder.mkdir()
    for f, words in ((junk, "not a text"), (braces, "nested too deeply"), (huge, "too large"), (folder, "is a folder")):
        with pytest.raises(ParameterError) as err:
            load_vehicle(f)
        msg = str(err.value)
        assert str(f) in msg and words in msg and "\n" not in msg, msg


def test_exponent_numbers_without_a_dot_are_numbers(tmp_path):
    # PyYAML's YAML 1.1 resolver reads 5e-7 as a string; the loader reads it as YAML 1.2 does
    f = _write_modified(tmp_path, lambda r: r["motor"]["rotor_inertia_kg_m2"].update(value="__EXP__"))
    f.write_text(f.read_text().replace("__EXP__", "5e-7"))
    assert load_vehicle(f).motor.rotor_inertia_kg_m2 == pytest.approx(5e-7)


def test_a_hover_wing_angle_above_the_hand_over_warns(tmp_path):
    def edit(r):
        r["actuators"]["hover_wing_angle_rad"]["value"] = 0.52
        r["actuators"]["wing_angle_min_rad"]["value"] = 0.52
        r["actuators"]["wing_angle_max_rad"]["value"] = 0.52
    f = _write_modified(tmp_path, edit)
    with pytest.warns(ParameterWarning, match="handover_start_rad"):
        load_vehicle(f)


def test_digest_changes_with_a_value(tmp_path):
    p = load_vehicle("spartan")
    f = _write_modified(tmp_path, lambda r: r["hover_aero"]["k_wl"].update(value=0.0018))
    assert load_vehicle(f).digest() != p.digest()
    assert load_vehicle("spartan").digest() == p.digest()


def test_lift_balance_with_published_section_does_not_close(spartan):
    """docs/model.md: Eq. (23) with k_wl and NACA 0012 data cannot carry the Spartan.

    Sheldahl & Klimas' NACA 0012 (Re 1.6e5) is stalled at the hover wing angle (C_l(15 deg) =
    0.31), so 2 k_wl C_l omega^2 plus the thrust's vertical share is far below the weight.
    """
    p = spartan
    cl_table, _ = load_table().coefficients(p.actuators.hover_wing_angle_rad)
    assert cl_table == pytest.approx(0.3082, abs=1e-3)
    w = p.control.omega_z_target_rad_s
    lift = 2 * p.hover_aero.k_wl * cl_table * w**2
    assert lift < 0.25 * p.rigid_body.mass_kg * p.environment.gravity_m_s2
    cl_assumed = parametric_coefficients_alpha(p.actuators.hover_wing_angle_rad, p.section)[0]
    assert 1.0 < cl_assumed < 1.25


def test_drag_and_lift_constants_imply_different_chords(spartan):
    """docs/model.md: k_wd/k_wl of the paper imply a drag chord ~12x the lift chord."""
    c_lift, c_drag = calibrated_chords(spartan)
    assert c_lift == pytest.approx(spartan.geometry.wing_chord_m, rel=0.01)
    assert 10.0 < c_drag / c_lift < 14.0


@pytest.mark.parametrize("omega", [28.0, 30.0, 31.0, 33.0])
def test_spartan_hover_exists_near_the_ground(spartan, omega):
    """Steady hover exists for omega_z in 28-33 rad/s in ground effect at a plausible throttle."""
    p = spartan
    opts = ModelOptions()

    def az(z):
        thr = trim_throttle(p, omega, z, opts)
        x = initial_state(p, position=(0, 0, z), omega_z_rad_s=omega)
        th = p.actuators.hover_wing_angle_rad
        return derivative_numpy(x, np.array([thr, thr, 0, 0, th, th]), p, opts)[0][5], thr

    heights = np.linspace(0.15, 3.0, 40)
    vals = [az(z) for z in heights]
    signs = np.sign([v[0] for v in vals])
    crossing = np.where(np.diff(signs) < 0)[0]
    assert len(crossing) >= 1, f"no hover equilibrium at {omega} rad/s"
    z_eq = heights[crossing[0]]
    thr = vals[crossing[0]][1]
    assert 0.15 <= z_eq < 2.0
    assert 0.25 < thr < 0.8
