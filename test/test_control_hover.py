"""Hover stack: azimuth estimator, collective, swashplate, tilt/position loops, closed loop."""
from __future__ import annotations

import math

import numpy as np
import pytest

from thor_control.azimuth import AzimuthEstimator, wrap_angle
from thor_control.collective import AltitudeCollective, CollectiveGains
from thor_control.cyclic import (CyclicChannel, PositionGains, PositionHold, Swashplate, TiltController, TiltGains,
                                 tilt_from_quaternion, tilt_rate_world)
from thor_control.evaluate import fly_hover_box
from thor_control.hover import HoverController, default_hover_config
from thor_control.identify import cyclic_response, free_tilt_mode
from thor_control.scenarios import CONTROL_SCENARIOS, box_extent_m, ground_effect_hover_height, plot_track
from thor_dynamics.scenarios import SensorSnapshot
from thor_msgs_py.samples import ImuSample, MagSample, PoseSample

FIELD = (0.0, 4.0e-5, 1.2e-5)


def _spin_samples(rng, omega=31.0, bias=0.01, duration=3.0, psi0=0.7, mag_noise=3e-7, gyro_noise=0.005):
    """Level craft spinning at omega: (imu list at 500 Hz, mag list at 100 Hz, true psi(t))."""
    imus, mags = [], []
    for k in range(int(duration * 500)):
        t_ns = k * 2_000_000
        imus.append(ImuSample(t_ns, (0.0, 0.0, omega + bias + rng.normal(0, gyro_noise)), (0.0, 0.0, 9.8)))
    for k in range(int(duration * 100)):
        t = k * 0.01
        psi = psi0 + omega * t
        b = (math.sin(psi) * FIELD[1], math.cos(psi) * FIELD[1], FIELD[2])
        mags.append(MagSample(k * 10_000_000, tuple(v + rng.normal(0, mag_noise) for v in b)))
    return imus, mags, (lambda t: psi0 + omega * t)


def _run_estimator(est, imus, mags, tick_s=0.004, duration=3.0):
    errs, bias = [], []
    i_imu = i_mag = 0
    for k in range(int(duration / tick_s)):
        t_ns = int(round(k * tick_s * 1e9))
        while i_imu + 1 < len(imus) and imus[i_imu + 1].stamp_ns <= t_ns:
            i_imu += 1
        while i_mag + 1 < len(mags) and mags[i_mag + 1].stamp_ns <= t_ns:
            i_mag += 1
        psi = est.update(imus[i_imu], mags[i_mag], t_ns)
        errs.append((t_ns * 1e-9, psi))
        bias.append(est.status.gyro_bias_rad_s)
    return errs, bias


def test_azimuth_estimator_locks_with_noise_and_gyro_bias():
    rng = np.random.default_rng(3)
    imus, mags, truth = _spin_samples(rng, bias=0.02, duration=6.0)
    est = AzimuthEstimator(FIELD)
    errs, bias = _run_estimator(est, imus, mags, duration=6.0)
    e = np.array([wrap_angle(psi - truth(t)) for t, psi in errs if t > 2.0])
    assert math.sqrt(np.mean(e**2)) < 0.01
    assert abs(np.mean(bias[-100:]) - 0.02) < 0.01  # the PLL learns the gyro bias


def test_azimuth_estimator_nan_mag_is_flagged_and_held():
    est = AzimuthEstimator(FIELD)
    est.update(ImuSample(0, (0.0, 0.0, 31.0), (0.0, 0.0, 9.8)), MagSample(0, (0.0, 4e-5, 1.2e-5)), 0)
    assert est.locked and abs(est.status.azimuth_rad) < 1e-9  # field along body y: psi = 0
    psi = est.update(None, MagSample(10_000_000, (math.nan, 4e-5, 0.0)), 10_000_000)
    assert est.status.invalid_input and est.status.invalid_count == 1
    assert psi == pytest.approx(wrap_angle(31.0 * 0.01), abs=1e-9)  # propagated by the gyro only


def test_azimuth_estimator_rejects_field_without_horizontal_part():
    with pytest.raises(ValueError, match="horizontal"):
        AzimuthEstimator((0.0, 0.0, 4e-5))


def test_tilt_is_invariant_to_quaternion_sign_and_matches_rotation():
    q = np.array([math.cos(0.05), math.sin(0.05) * 0.6, math.sin(0.05) * 0.8, 0.0])
    assert np.allclose(tilt_from_quaternion(q), tilt_from_quaternion(-q))
    # a rotation about world x by +a tilts body z toward -y
    a = 0.1
    t = tilt_from_quaternion(np.array([math.cos(a / 2), math.sin(a / 2), 0.0, 0.0]))
    assert t == pytest.approx([0.0, -math.sin(a)], abs=1e-12)
    # body rate omega_y at azimuth 0 moves body z toward +x
    assert tilt_rate_world(np.array([0.0, 0.2, 31.0]), 0.0) == pytest.approx([0.2, 0.0])


def test_swashplate_timing_range_and_zero_input():
    ch = CyclicChannel(gain=0.015, phase_rad=-math.pi / 2, limit=math.pi / 8)
    sw = Swashplate(ch)
    assert sw.update(np.zeros(2), 1.0, 0.0) == (0.0, 0.0, 0.0)
    # a wanted tilt rate along +x needs c = r/b = i |r|/|b| -> phi = +pi/2
    peaks = []
    for psi in np.linspace(-math.pi, math.pi, 361):
        fp, fs, d = sw.update(np.array([0.001, 0.0]), float(psi), 0.0)
        assert fp == pytest.approx(-fs) and d == 0.0
        peaks.append((fs, psi))
    assert max(peaks)[1] == pytest.approx(math.pi / 2, abs=0.02)
    # large demand + flap collective: never beyond pi/8, saturation flagged
    for psi in np.linspace(0, 2 * math.pi, 50):
        fp, fs, _ = sw.update(np.array([1.0, 1.0]), float(psi), 0.3)
        assert abs(fp) <= math.pi / 8 + 1e-12 and abs(fs) <= math.pi / 8 + 1e-12
    assert sw.status.flap_saturated


def test_swashplate_motor_channel_only_takes_what_the_flaps_cannot():
    flaps = CyclicChannel(0.015, -math.pi / 2, math.pi / 8)
    motors = CyclicChannel(6.0, 0.0, 0.05)
    sw = Swashplate(flaps, motors)
    _, _, d = sw.update(np.array([0.001, 0.0]), 0.3, 0.0)
    assert d == 0.0 and not sw.status.flap_saturated
    ds = [sw.update(np.array([0.2, 0.0]), float(psi), 0.0)[2] for psi in np.linspace(0, 2 * math.pi, 100)]
    assert sw.status.flap_saturated and 0.0 < max(ds) <= 0.05 + 1e-12


def test_swashplate_nan_holds_last_output():
    sw = Swashplate(CyclicChannel(0.015, -math.pi / 2, math.pi / 8))
    last = sw.update(np.array([0.001, 0.0]), 0.4, 0.0)
    assert sw.update(np.array([math.nan, 0.0]), 0.4, 0.0) == last
    assert sw.update(np.array([0.001, 0.0]), math.nan, 0.0) == last
    assert sw.status.invalid_count == 2


def test_tilt_controller_edge_cases():
    tc = TiltController(TiltGains(k_tilt_per_s=2.0, k_rate=0.1, max_rate_rad_s=0.05))
    assert np.all(tc.update(np.zeros(2), np.zeros(2), 0.004, np.zeros(2)) == 0.0)
    out = tc.update(np.array([0.01, 0.0]), np.zeros(2), 0.004)
    assert out == pytest.approx([-0.02, 0.0])
    big = tc.update(np.array([1.0, 1.0]), np.zeros(2), 0.004)
    assert np.hypot(*big) == pytest.approx(0.05) and tc.status.saturated
    held = tc.update(np.array([math.nan, 0.0]), np.zeros(2), 0.004)
    assert np.allclose(held, big) and tc.status.invalid_input


def test_position_hold_edge_cases():
    ph = PositionHold(PositionGains(kp_per_s2=0.3, kv_per_s=0.0, ki_per_s3=0.5, max_tilt_rad=0.02))
    assert np.all(ph.update(np.zeros(3), np.zeros(3), 0.01) == 0.0)
    out = ph.update(np.array([0.1, 0.0, 0.3]), np.zeros(3), 0.01)
    assert out[0] < 0 and out[1] == 0.0  # tilt toward the setpoint
    # saturated: the integrator does not grow
    for _ in range(200):
        ph.update(np.array([10.0, 0.0, 0.3]), np.zeros(3), 0.01)
    frozen = ph.status.integral
    assert ph.status.saturated
    ph.update(np.array([10.0, 0.0, 0.3]), np.zeros(3), 0.01)
    assert ph.status.integral == frozen
    # NaN holds the last output; absurd dt is clamped and counted
    last = ph.update(np.array([0.2, 0.0, 0.3]), np.zeros(3), 0.01)
    assert np.allclose(ph.update(np.array([math.nan, 0.0, 0.3]), np.zeros(3), 0.01), last)
    assert ph.status.invalid_input
    n = ph.status.dt_clamped_count
    ph.update(np.array([0.2, 0.0, 0.3]), np.zeros(3), -1.0)
    ph.update(np.array([0.2, 0.0, 0.3]), np.zeros(3), 1e6)
    assert ph.status.dt_clamped_count == n + 2


def test_collective_law(mini):
    c = AltitudeCollective(CollectiveGains(mini.control.collective_kp, mini.actuators.hover_wing_angle_rad))
    assert c.update(1.0, 1.0, 0.01) == pytest.approx(0.262)  # zero error: the hover trim
    assert c.update(0.9, 1.0, 0.01) == pytest.approx(0.262 + 0.05)  # Table A.2 kp = 0.5 rad/m
    assert c.update(-5.0, 1.0, 0.01) == pytest.approx(0.42) and c.status.saturated
    assert c.update(math.nan, 1.0, 0.01) == pytest.approx(0.42) and c.status.invalid_input


def _snapshot(q, t_ns=8_000_000):
    return SensorSnapshot(
        imu=ImuSample(t_ns, (0.01, -0.02, 31.0), (0.0, 0.0, 9.8)),
        mag=MagSample(t_ns, (1e-5, 3.8e-5, 1.2e-5)),
        pose=PoseSample(t_ns, (0.1, -0.05, 0.3), tuple(q)),
    )


def test_hover_controller_same_command_for_q_and_minus_q(spartan):
    q = np.array([0.99, 0.01, -0.02, 0.1])
    q /= np.linalg.norm(q)
    a, b = HoverController(spartan, throttle_preload=0.45), HoverController(spartan, throttle_preload=0.45)
    for k in range(3):
        ca = a.update(0.008 + 0.004 * k, _snapshot(q, 8_000_000 + 4_000_000 * k), 0.004)
        cb = b.update(0.008 + 0.004 * k, _snapshot(-q, 8_000_000 + 4_000_000 * k), 0.004)
        assert np.allclose(ca, cb, atol=1e-12)
    assert np.all(np.isfinite(ca)) and abs(ca[2]) > 0  # the cyclic is active


def test_hover_controller_without_sensors_and_with_absurd_dt(spartan):
    c = HoverController(spartan, throttle_preload=0.45)
    cmd = c.update(0.0, SensorSnapshot(), 0.004)
    assert cmd.tolist() == [0.45, 0.45, 0.0, 0.0, 0.262, 0.262]
    cmd = c.update(0.004, _snapshot((1.0, 0.0, 0.0, 0.0)), -3.0)
    assert np.all(np.isfinite(cmd)) and c.status.dt_clamped_count == 1


def test_open_loop_spirals_and_cyclic_response_is_measured(spartan):
    lam = free_tilt_mode(spartan)
    assert lam.real > 0.05  # the slow spiral of Sec. 2.4.3: an uncorrected tilt grows
    r = cyclic_response(spartan, "flaps", n_phases=2, burst_s=1.0)
    assert math.radians(-160) < r.phase_rad < math.radians(-70)  # lags like a gyroscope (-90 deg)
    assert 0.005 < r.gain < 0.05  # rad/s of tilt rate per rad of flap cyclic: tiny authority


def test_ground_effect_hover_height_is_an_equilibrium(spartan):
    h = ground_effect_hover_height(spartan)
    assert 0.2 < h < 0.5


def test_box_extent_and_plot(tmp_path):
    pos = np.array([[0.1, -0.2, 0.3], [-0.5, 0.4, 0.3]])
    assert box_extent_m(pos) == (0.5, 0.4)
    with pytest.raises(ValueError, match="positions"):
        box_extent_m(np.zeros((0, 3)))
    png = plot_track(pos, str(tmp_path / "t.png"))
    assert open(png, "rb").read(8) == b"\x89PNG\r\n\x1a\n"


def test_spartan_hover_box_70s_with_noise_and_gust(spartan, tmp_path):
    """Fig. 12: 70 s of position hold inside the 1.5 m box, sensor noise and a small gust."""
    r = fly_hover_box(spartan, seed=5, out=tmp_path / "box.mcap", duration_s=70.0, gust_scale=1.0,
                      png=tmp_path / "track.png")
    assert r.error is None and r.duration_s == pytest.approx(70.0, abs=0.01)
    assert r.inside_box, r.extent_m
    assert r.height_range_m[0] > 0.25  # never touched down
    assert r.azimuth_rms_rad < 0.01 and r.azimuth_max_rad < 0.05
    assert r.max_tilt_rad < 0.05
    assert (tmp_path / "track.png").stat().st_size > 1000


def test_mini_hover_box_holds_altitude_with_the_collective(mini, tmp_path):
    r = fly_hover_box(mini, seed=2, out=tmp_path / "mini.mcap", duration_s=14.0)
    assert r.error is None and r.inside_box
    z_late = r.positions_m[len(r.positions_m) // 2:, 2]
    assert np.all(np.abs(z_late - 1.0) < 0.05)


def test_control_scenarios_are_scenarios():
    from thor_dynamics.scenarios import Scenario

    assert {"hover_box", "hover_box_motor_cyclic"} <= set(CONTROL_SCENARIOS)
    assert all(isinstance(s, Scenario) and s.controller is not None for s in CONTROL_SCENARIOS.values())
    assert CONTROL_SCENARIOS["hover_box"].duration_s == 70.0


def test_default_config_uses_table_gains(spartan, mini):
    cs, cm = default_hover_config(spartan), default_hover_config(mini)
    assert cs.position.kp_per_s2 == spartan.control.cyclic_kp == 0.3
    assert cs.collective is None  # Spartan: no collective servo
    assert cm.collective is not None and cm.collective.kp_rad_per_m == mini.control.collective_kp == 0.5
