"""Golden checks of the force model against the paper's equations."""
from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
import pytest

from thor_dynamics.model import (
    BASE_HOVER_OPTIONS, ModelOptions, derivative_numpy, ground_effect_ratio, handover_weight, initial_state, wrench,
)
from thor_dynamics.section import load_table, parametric_coefficients_alpha


def _parts(p, x, u, opts=ModelOptions()):
    w = wrench(list(x), list(u), p, opts)
    return {k: (np.array([float(a) for a in f]), np.array([float(a) for a in t])) for k, (f, t) in w.parts.items()}


def _hover_u(p, thr=0.45, flap=(0.0, 0.0)):
    th = p.actuators.hover_wing_angle_rad
    return np.array([thr, thr, flap[0], flap[1], th, th])


def test_ground_effect_printed_matches_eq25(spartan):
    """Eq. (25) exactly where it is below the numerical guard; c_ge below z/R = 0.5."""
    p = spartan
    r = p.geometry.wing_tip_radius_m
    cap = p.hover_aero.ground_effect_ratio_max
    for z in np.linspace(0.01, 5.0, 400):
        got = float(ground_effect_ratio(z, p, "printed"))
        if z / r < 0.5:
            assert got == pytest.approx(p.hover_aero.c_ge, abs=1e-15)
        else:
            eq25 = 1.0 / (1.0 - r**2 / (4 * z**2)) if z / r > 0.5 else math.inf
            assert got == pytest.approx(min(eq25, cap), rel=1e-12)
    assert float(ground_effect_ratio(100.0, p, "printed")) == pytest.approx(1.0, abs=1e-4)


def test_ground_effect_cheeseman_bennett(spartan):
    p = spartan
    r = p.geometry.wing_tip_radius_m
    cap = p.hover_aero.ground_effect_ratio_max
    for z in np.linspace(0.01, 5.0, 400):
        got = float(ground_effect_ratio(z, p, "cheeseman_bennett"))
        cb = 1.0 / (1.0 - (r / (4 * z)) ** 2) if z > r / 4 else math.inf
        assert got == pytest.approx(min(cb, cap), rel=1e-12)
    # the printed form is the stronger one at every height above R/2 (singular at R/2, not R/4)
    for z in (0.3, 0.5, 1.0, 2.0):
        assert float(ground_effect_ratio(z, p, "printed")) > float(ground_effect_ratio(z, p, "cheeseman_bennett"))


def test_ground_effect_scales_wing_lift_only(spartan):
    p = spartan
    u = _hover_u(p)
    lo = _parts(p, initial_state(p, position=(0, 0, 0.4), omega_z_rad_s=31.0), u)
    hi = _parts(p, initial_state(p, position=(0, 0, 40.0), omega_z_rad_s=31.0), u)
    ratio = float(ground_effect_ratio(0.4, p, "cheeseman_bennett"))
    # no vertical velocity and pure spin: the blade-element z force is lift only
    assert lo["wing_hover_port"][0][2] / hi["wing_hover_port"][0][2] == pytest.approx(ratio, rel=1e-3)
    np.testing.assert_allclose(lo["motor_port"][0], hi["motor_port"][0], rtol=1e-12)


def test_blade_elements_reproduce_eq21_and_eq23_in_pure_spin(spartan):
    """In pure spin the element sums are k_wl C_l omega^2 (lift) and k_wd C_d omega^2 (torque) per wing."""
    p = spartan
    opts = ModelOptions(ground_effect="off")
    for omega in (20.0, 31.0, 40.0):
        x = initial_state(p, position=(0, 0, 5.0), omega_z_rad_s=omega)
        parts = _parts(p, x, _hover_u(p), opts)
        cl, cd, _ = parametric_coefficients_alpha(p.actuators.hover_wing_angle_rad, p.section)
        for side in ("port", "starboard"):
            f, t = parts[f"wing_hover_{side}"]
            assert f[2] == pytest.approx(p.hover_aero.k_wl * cl * omega**2, rel=1e-9)
            assert t[2] == pytest.approx(-p.hover_aero.k_wd * cd * omega**2, rel=1e-9)
        # the two wings' in-plane forces cancel (2nd-order rotational symmetry, Sec. 2)
        total = parts["wing_hover_port"][0] + parts["wing_hover_starboard"][0]
        assert abs(total[1]) < 1e-9


def test_disc_drag_opposes_vertical_velocity(spartan):
    """Eq. (24): F_DD = k_dd vel_z^2, against vel_z."""
    p = spartan
    for vz in (-1.5, -0.3, 0.2, 1.0):
        x = initial_state(p, position=(0, 0, 2.0), omega_z_rad_s=31.0, velocity=(0, 0, vz))
        f = _parts(p, x, _hover_u(p))["disc_drag"][0]
        assert f[2] == pytest.approx(-np.sign(vz) * p.hover_aero.k_dd * vz**2, rel=1e-12)
        assert np.sign(f[2]) == -np.sign(vz)


def test_flaps_follow_eq26_eq27(spartan):
    p = spartan
    h = p.hover_aero
    omega, delta = 31.0, 0.2
    x = initial_state(p, position=(0, 0, 2.0), omega_z_rad_s=omega)
    parts = _parts(p, x, _hover_u(p, flap=(delta, -delta)))
    fp, tp = parts["flap_port"]
    fs, ts = parts["flap_starboard"]
    assert fp[2] == pytest.approx(h.k_fl * h.c_l_delta_flap * delta * omega**2, rel=1e-12)
    assert fs[2] == pytest.approx(-h.k_fl * h.c_l_delta_flap * delta * omega**2, rel=1e-12)
    # drag torque about the spin axis: r_f * D_flap, opposing the spin for positive deflection
    assert tp[2] == pytest.approx(-p.geometry.flap_radius_m * h.k_fd * h.c_d_delta_flap * delta * omega**2, rel=1e-12)
    # opposite flap lifts at +-x give a cyclic torque about body y (the swashplate's lever)
    assert (tp + ts)[1] == pytest.approx(2 * p.geometry.flap_radius_m * h.k_fl * h.c_l_delta_flap * delta * omega**2, rel=1e-9)


CONFIGS = {  # Table 1: craft, port motor, starboard motor, precession effect
    "A": (+1, +1, +1, 0), "B": (+1, +1, -1, +1), "C": (+1, -1, +1, -1), "D": (+1, -1, -1, 0),
    "E": (-1, +1, +1, 0), "F": (-1, +1, -1, -1), "G": (-1, -1, +1, +1), "H": (-1, -1, -1, 0),
}


def test_precession_cancels_exactly_in_configurations_a_d_e_h(spartan):
    """Eq. (17), Table 1: the wing-angle torque (about body x) cancels in A, D, E, H only.

    The signs of B, C, F, G match Table 1 up to one global sign (the paper's clockwise
    convention for theta versus our right-handed body x).
    """
    signs = {}
    for name, (craft, port, stbd, effect) in CONFIGS.items():
        p = dc.replace(spartan, geometry=dc.replace(spartan.geometry, spin_direction=craft),
                       motor=dc.replace(spartan.motor, spin_port=port, spin_starboard=stbd))
        x = initial_state(p, position=(0, 0, 2.0), omega_z_rad_s=31.0 * craft)
        tau = _parts(p, x, _hover_u(p))["precession"][1]
        if effect == 0:
            assert abs(tau[0]) < 1e-12, name
        else:
            assert abs(tau[0]) > 0.1, name
            # "effect on the starboard wing angle": theta_s increases about +x for craft +, -x for craft -
            signs[name] = np.sign(tau[0]) * craft * effect
    assert len(set(signs.values())) == 1, signs


def test_precession_appears_with_motor_speed_mismatch(spartan):
    """Eq. (17): tau_gyro proportional to (omega_PM - omega_SM) omega."""
    p = spartan
    x = initial_state(p, position=(0, 0, 2.0), omega_z_rad_s=31.0)
    th = p.actuators.hover_wing_angle_rad
    taus = []
    for d in (0.0, 0.05, 0.10):
        u = np.array([0.45 + d, 0.45 - d, 0, 0, th, th])
        taus.append(_parts(p, x, u)["precession"][1][0])
    assert abs(taus[0]) < 1e-12
    assert taus[2] == pytest.approx(2 * taus[1], rel=1e-9)
    m = p.motor
    expected = 31.0 * m.rotor_inertia_kg_m2 * math.cos(th) * 2 * math.pi * m.rps_gain * (-2 * 0.05)
    assert taus[1] == pytest.approx(expected, rel=1e-9)


def test_effects_switch_off(spartan):
    """Each switch removes its part, so base and richer models can be compared."""
    p = spartan
    x = initial_state(p, position=(0, 0, 0.4), omega_z_rad_s=31.0, velocity=(0.1, 0, 0.3))
    x[10:12] = (0.2, -0.1)
    u = _hover_u(p, flap=(0.1, 0.1))
    full = _parts(p, x, u)
    for flag, part in (("disc_drag", "disc_drag"), ("flaps", "flap_port"), ("precession", "precession"),
                       ("transition_model", "wing_transition_port")):
        assert part in full
        less = _parts(p, x, u, dc.replace(ModelOptions(), **{flag: False}))
        assert part not in less, flag
    base = _parts(p, x, u, BASE_HOVER_OPTIONS)
    assert base["wing_hover_port"][0][2] < full["wing_hover_port"][0][2]  # no ground effect in the base model
    ff = _parts(p, x, u, dc.replace(ModelOptions(), freestream_effect=False))
    assert ff["motor_port"][0][1] != pytest.approx(full["motor_port"][0][1], rel=1e-6)
    with pytest.raises(ValueError, match="unknown effect"):
        ModelOptions.from_spec("warp_drive")
    assert ModelOptions.from_spec("disc_drag,ground_effect").ground_effect == "off"


def test_motor_freestream_reduces_thrust(spartan):
    """Sec. 2.3.1, Fig. 6: at a fixed command, thrust falls with the freestream through the propeller."""
    from thor_dynamics.model import motor_thrust
    p = spartan
    thrusts = [float(motor_thrust(0.5, v, p, True)) for v in (0.0, 5.0, 10.0, 13.0)]
    assert all(a > b for a, b in zip(thrusts, thrusts[1:]))
    # linear in the command at a fixed freestream (Eq. 12)
    f = [float(motor_thrust(u, 12.0, p, True)) for u in (0.3, 0.5, 0.7)]
    assert f[2] - f[1] == pytest.approx(f[1] - f[0], rel=1e-12)


def test_handover_is_continuous_and_the_jump_is_documented(mini):
    """The two wing models are blended over the wing angle; the blend is continuous.

    docs/model.md gives the size of the disagreement at the hover point: the Sec. 3.1 model
    (whole wing in the slipstream) carries ~3x the lift of the Sec. 2 model there.
    """
    p = mini
    x = initial_state(p, position=(0, 0, 3.0), omega_z_rad_s=33.0)
    thetas = np.linspace(0.2, 1.6, 1401)
    forces = []
    for th in thetas:
        xx = x.copy()
        xx[13:15] = th
        w = wrench(list(xx), [0.57, 0.57, 0, 0, th, th], p)
        forces.append([float(a) for a in w.force_body] + [float(a) for a in w.torque_body])
    steps = np.abs(np.diff(np.array(forces), axis=0))
    assert steps.max() < 0.15  # N or N m per 1e-3 rad: no jump anywhere
    assert float(handover_weight(p.transition_aero.handover_start_rad, p)) == 0.0
    assert float(handover_weight(p.transition_aero.handover_end_rad, p)) == 1.0
    hover = wrench(list(x), [0.57, 0.57, 0, 0, 0.262, 0.262], p, ModelOptions(transition_model=False))
    p2 = dc.replace(p, transition_aero=dc.replace(p.transition_aero, handover_start_rad=0.0, handover_end_rad=0.01))
    trans = wrench(list(x), [0.57, 0.57, 0, 0, 0.262, 0.262], p2)
    ratio = float(trans.force_body[2]) / float(hover.force_body[2])
    assert 2.5 < ratio < 4.0


def test_naca0012_table_is_the_published_data():
    t = load_table()
    assert "Sheldahl" in t.source and "160,000" in t.source
    cl, cd = t.coefficients(np.deg2rad(45.0))
    assert (cl, cd) == pytest.approx((1.085, 1.075), abs=1e-9)
    cl90, cd90 = t.coefficients(np.pi / 2)
    assert cd90 == pytest.approx(1.80)
    # odd / even extension
    cln, cdn = t.coefficients(-np.deg2rad(45.0))
    assert (cln, cdn) == pytest.approx((-1.085, 1.075))


def test_parametric_section_is_close_to_published_data_after_stall(spartan):
    """The flat-plate branch of the hover section agrees with NACA 0012 data from 30 to 90 deg."""
    t = load_table()
    for deg in (30, 45, 60, 75, 90):
        a = np.deg2rad(deg)
        cl, cd, _ = parametric_coefficients_alpha(a, spartan.section)
        cl_t, cd_t = t.coefficients(a)
        assert abs(cd - cd_t) < 0.25, deg
        assert abs(cl - cl_t) < 0.3, deg


def test_hover_trim_is_an_equilibrium(spartan):
    """At the trim throttle and the ground-effect equilibrium height all rates of change vanish."""
    from scipy.optimize import brentq
    from thor_dynamics.scenarios import trim_throttle
    p = spartan

    def az(z):
        thr = trim_throttle(p, 31.0, z)
        return derivative_numpy(initial_state(p, position=(0, 0, z), omega_z_rad_s=31.0), _hover_u(p, thr), p)[0][5]

    z_eq = brentq(az, 0.2, 1.5, xtol=1e-10)
    thr = trim_throttle(p, 31.0, z_eq)
    xd, _ = derivative_numpy(initial_state(p, position=(0, 0, z_eq), omega_z_rad_s=31.0), _hover_u(p, thr), p)
    assert np.abs(xd[3:6]).max() < 1e-6  # accelerations
    assert np.abs(xd[10:13]).max() < 1e-5  # angular accelerations
