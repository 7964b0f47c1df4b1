"""FT-a: attitude + body-rate cascade, allocation, and the closed-loop spin-down (Sec. 3.2)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from thor_control.evaluate import fly_ft_a
from thor_control.ft_a import (AttitudeController, AttitudeGains, ControlAllocator, EffectivenessTable, FtAController,
                               RateController, RateGains, quat_integrate, quat_mul, quat_rotate)
from thor_dynamics.scenarios import SensorSnapshot
from thor_msgs_py.samples import ImuSample, PoseSample

UP = np.array([1.0, 0.0, 0.0, 0.0])


def _q_axis_angle(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.array([math.cos(angle / 2), *(math.sin(angle / 2) * axis)])


@pytest.fixture(scope="module")
def mini_table(mini):
    return EffectivenessTable.build(mini)


def test_attitude_controller_zero_error_and_sign_flip():
    att = AttitudeController(AttitudeGains(yaw_weight=0.5))
    assert np.all(att.update(UP, UP, 0.004) == 0.0)
    q = _q_axis_angle([0.3, 1.0, 0.2], 0.7)
    qd = _q_axis_angle([0.0, 0.0, 1.0], 0.4)
    a = att.update(q, qd, 0.004)
    b = att.update(-q, -qd, 0.004)
    assert np.allclose(a, b) and np.linalg.norm(a) > 0
    held = att.update(np.array([math.nan, 0, 0, 1.0]), qd, 0.004)
    assert np.allclose(held, b) and att.status.invalid_input


def test_attitude_controller_tilt_has_priority_over_yaw():
    att = AttitudeController(AttitudeGains(kp=(6.0, 6.0, 2.0), yaw_weight=0.0))
    # a pure yaw error is ignored with yaw_weight 0; a tilt error is not
    assert np.allclose(att.update(_q_axis_angle([0, 0, 1], 1.0), UP, 0.004), 0.0, atol=1e-12)
    r = att.update(_q_axis_angle([1, 0, 0], 0.3), UP, 0.004)
    assert r[0] < 0 and abs(r[1]) < 1e-12


def test_attitude_converges_over_a_grid_of_initial_attitudes():
    """8 x 8 (roll, pitch) pairs up to +-157 deg: body z up within 2.5 s (rigid body, Eq. 3)."""
    ixx, iyy, izz = 0.0032, 0.0150, 0.0168  # Table A.2 Mini (mini.yaml)
    angles = np.linspace(-0.875 * math.pi, 0.875 * math.pi, 8)
    dt = 0.01
    worst = 0.0
    for roll in angles:
        for pitch in angles:
            q = quat_mul(_q_axis_angle([0, 1, 0], pitch), _q_axis_angle([1, 0, 0], roll))
            w = np.zeros(3)
            att, rate = AttitudeController(), RateController(RateGains(kp=(6.0, 6.0, 1.0), ki=(2.0, 2.0, 0.0)))
            for _ in range(int(2.5 / dt)):
                a = rate.update(w, att.update(q, UP, dt), dt)
                tau = (ixx * a[0], iyy * a[1], izz * a[2])  # perfect allocation
                # Euler's equations, Eq. (3), for a diagonal inertia
                w = w + dt * np.array([(tau[0] - (izz - iyy) * w[1] * w[2]) / ixx,
                                       (tau[1] - (ixx - izz) * w[2] * w[0]) / iyy,
                                       (tau[2] - (iyy - ixx) * w[0] * w[1]) / izz])
                q = quat_integrate(q, w, dt)
            tilt = math.acos(min(1.0, quat_rotate(q, np.array([0.0, 0.0, 1.0]))[2]))
            worst = max(worst, tilt)
    assert worst < 0.02  # from initial tilts of up to 2.9 rad


def test_rate_controller_edge_cases():
    rc = RateController(RateGains(kp=(1.0, 1.0, 1.0), ki=(1.0, 1.0, 1.0), integral_limit=(0.5, 0.5, 0.5)))
    assert np.all(rc.update(np.zeros(3), np.zeros(3), 0.004) == 0.0)
    # saturated in +x: the x integrator does not grow, y does
    for _ in range(50):
        rc.update(np.zeros(3), np.array([1.0, 1.0, 0.0]), 0.004, (True, False, False), (False, False, False))
    assert rc.status.integral[0] == 0.0 and rc.status.integral[1] > 0.0
    # integral clamped at integral_limit / ki
    for _ in range(2000):
        rc.update(np.zeros(3), np.array([0.0, 1.0, 0.0]), 0.004)
    assert rc.status.integral[1] == pytest.approx(0.5)
    last = rc.update(np.zeros(3), np.array([0.0, 1.0, 0.0]), 0.004)
    assert np.allclose(rc.update(np.array([math.nan, 0, 0]), np.zeros(3), 0.004), last)
    rc.update(np.zeros(3), np.zeros(3), 0.0)
    rc.update(np.zeros(3), np.zeros(3), 10.0)
    assert rc.status.dt_clamped_count == 2


def test_effectiveness_table_matches_the_model_and_allocator_meets_demands(mini, mini_table):
    # hover: common throttle adds thrust and spin torque; cruise config: differential thrust pitches
    _, b_hover = mini_table.at(0.262, 33.0)
    assert b_hover[0, 0] > 0 and b_hover[3, 0] > 0
    w0, b_cruise = mini_table.at(math.pi / 2, 0.0)
    assert b_cruise[2, 0] == pytest.approx(-b_cruise[2, 1]) and abs(b_cruise[2, 0]) > 1.0
    alloc = ControlAllocator(mini_table, mini.actuators.flap_limit_rad)
    demand = np.array([5.3, 0.01, -0.02, 0.0])
    u = alloc.update(demand, math.pi / 2, 0.0)
    assert np.allclose(alloc.status.achieved, demand, atol=1e-6)
    assert np.all(u[:2] >= 0) and np.all(u[:2] <= 1) and np.all(np.abs(u[2:]) <= mini.actuators.flap_limit_rad)
    # impossible demand: limits hold and saturation is reported on that axis
    alloc.update(np.array([5.3, 0.0, 50.0, 0.0]), math.pi / 2, 0.0)
    assert alloc.status.saturated_pos[2]
    assert np.all(np.array(alloc.status.command[:2]) <= 1.0)


def test_ft_a_refuses_a_vehicle_without_collective(spartan):
    with pytest.raises(ValueError, match="collective"):
        FtAController(spartan)


def test_ft_a_accepts_body_rate_setpoints(mini, mini_table):
    ft = FtAController(mini, table=mini_table, wing_angle_rad=math.pi / 2)
    with pytest.raises(ValueError, match="rate setpoint"):
        ft.set_rate_setpoint([math.nan, 0, 0])
    ft.set_rate_setpoint([0.0, 0.5, 0.0])
    snap = SensorSnapshot(imu=ImuSample(0, (0.0, 0.0, 0.0), (0.0, 0.0, 9.8)),
                          pose=PoseSample(0, (0.0, 0.0, 2.0), (1.0, 0.0, 0.0, 0.0)))
    ft.update(0.0, snap, 0.004)
    assert ft.status.attitude_from_rates and ft.status.rate_sp == (0.0, 0.5, 0.0)
    assert ft.rates.status.error[1] == pytest.approx(0.5)


def test_ft_a_closed_loop_stops_the_spin_and_rotates_the_wings(mini, tmp_path):
    """From steady hover at 33 rad/s: omega_z to 0 within ~2 s, body z stays up, wings at pi/2."""
    r = fly_ft_a(mini, seed=3, out=tmp_path / "fta.mcap")
    assert r.error is None
    assert r.time_to_stop_s < 2.0
    assert r.max_tilt_rad < 0.1
    assert r.final_wing_angle_rad == pytest.approx(mini.actuators.cruise_wing_angle_rad, abs=0.01)
    assert np.all(np.abs(r.final_omega_rad_s) < 0.2)
    assert r.altitude_lost_m < 0.5
