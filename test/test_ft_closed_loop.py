"""The forward transition closed in the simulator with thor_control's controllers (issues 3, 4).

HOVER (HoverController) -> FT_A (FtAController) -> FT_B (FtBRateFollower on the tables) ->
CRUISE (CruiseController), sequenced by thor_transition's FtSequencer, flown by the compiled
THOR-Mini simulator with sensor noise (run_scenario). The controllers see the sensors only.
"""
from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from thor_control.ft_a import AllocationWeights, EffectivenessTable, quat_integrate
from thor_control.ft_b import FtBRateFollower, SpeedScheduledAllocation
from thor_dynamics.scenarios import SensorSnapshot, run_scenario
from thor_msgs_py.recording import read_recording
from thor_msgs_py.samples import ImuSample, PoseSample
from thor_transition.campaign import CampaignConfig, _SharedParts, draw_cases, fly_case, plot_fig22, plot_fig23
from thor_transition.tables import FtTable, default_table_path

#: A short cruise (3 s to settle + a 2 s window) keeps the test under ~30 s; the bounds are
#: the campaign's own.
SHORT = CampaignConfig(settle_s=3.0, window_s=2.0, reach_cruise_by_s=9.5)

# (initial yaw, target heading, noise seed, the yaw_init it gives). The first two: seed-0
# campaign starts with the target picked for yaw_init values FtAController could not follow
# (-0.83, -1.63 rad, docs/transition.md); the third: case 10 of
# ``python -m thor_transition.campaign --n 64 --seed 0``; the last: case 9 of it, a turn of
# nearly -pi that lost 1.02 m and aborted while the roll damping had the wrong sign in the
# allocation (docs/control.md, "FT-b follower").
CASES = [
    (0.8605556614246863, -1.4714727375963786, 661058651, -0.83),
    (-3.03774645687452, -3.0398503430, 87989972, -1.63),
    (-0.7308754819569288, 3.124062163134476, 1728701086, 2.435),
    (0.9248189764942678, 0.7249860371262926, 1440154963, -3.105),
]


@pytest.fixture(scope="module")
def parts(mini):
    return _SharedParts(mini, FtTable.load(default_table_path("mini"), mini))


def test_ft_b_follower_refuses_a_vehicle_without_collective(spartan):
    with pytest.raises(ValueError, match="collective"):
        FtBRateFollower(spartan)


def test_speed_scheduled_allocation_meets_demands_at_each_speed(mini):
    alloc = SpeedScheduledAllocation(mini, (0.0, 8.0), AllocationWeights((1.0, 100.0, 100.0, 100.0)))
    demand = np.array([5.3, 0.01, -0.05, 0.05])  # thrust N, torques N m about x, y, z
    for v in (0.0, 8.0):
        alloc.update(demand, math.pi / 2, 0.0, v)
        achieved = alloc.allocators[0 if v == 0.0 else 1].status.achieved
        assert np.allclose(achieved, demand, atol=1e-6)
    # between the tables the commands blend linearly
    u0, u8 = alloc.update(demand, math.pi / 2, 0.0, 0.0), alloc.update(demand, math.pi / 2, 0.0, 8.0)
    assert np.allclose(alloc.update(demand, math.pi / 2, 0.0, 4.0), 0.5 * (u0 + u8))
    # beyond authority: saturation is reported on that axis, limits hold
    u = alloc.update(np.array([5.3, 0.0, 0.0, 50.0]), math.pi / 2, 0.0, 4.0)
    assert alloc.saturated_pos[3] and np.all(np.abs(u[2:]) <= mini.actuators.flap_limit_rad + 1e-12)
    with pytest.raises(ValueError, match="increasing"):
        SpeedScheduledAllocation(mini, (8.0, 0.0), AllocationWeights())


def test_cruise_wing_tables_look_up_the_signed_roll_rate(mini):
    """With the wings at pi/2 omega_z is the roll rate: its damping changes sign with it."""
    wing = mini.actuators.cruise_wing_angle_rad
    t = EffectivenessTable.build(mini, wing_angles_rad=[wing - 0.05, wing + 0.05], omegas_rad_s=[-3.0, 0.0, 3.0],
                                 airspeed_m_s=6.0)
    w_neg, w_0, w_pos = (t.at(wing, o)[0] for o in (-1.0, 0.0, 1.0))
    # roll damping: the torque about z opposes the rate, the same size both ways (model: 0.36 N m s)
    assert w_pos[3] - w_0[3] < -0.2 and w_neg[3] - w_0[3] > 0.2
    assert w_neg[3] - w_0[3] == pytest.approx(-(w_pos[3] - w_0[3]), rel=0.05)
    # a grid of non-negative spin rates (FT-a's) is still looked up with |omega_z|
    spin = EffectivenessTable.build(mini, wing_angles_rad=[0.3, 0.4], omegas_rad_s=[0.0, 30.0])
    assert np.allclose(spin.at(0.35, -20.0)[0], spin.at(0.35, 20.0)[0])


def test_speed_scheduled_allocation_follows_the_throttle(mini):
    """The flaps' moments grow with the slipstream; the allocation uses the table at the throttle flown."""
    w = AllocationWeights((1.0, 100.0, 100.0, 100.0))
    alloc = SpeedScheduledAllocation(mini, (6.0, 12.0), w, throttles=(0.1, 0.3, 0.5))
    wing = mini.actuators.cruise_wing_angle_rad
    b_lo, b_hi = alloc._at_throttle(1, 0.1).at(wing, 0.0)[1], alloc._at_throttle(1, 0.5).at(wing, 0.0)[1]
    assert 0.2 < b_lo[1, 2] / b_hi[1, 2] < 0.6  # opposite flaps about x: measured 0.9 vs 3.5 N m/rad
    # at a grid throttle the blended table predicts what that throttle's own table does
    u = np.array([0.3, 0.32, 0.05, -0.04])
    t_mid = alloc.tables[0][1]
    w0, b = alloc._at_throttle(0, 0.3).at(wing, 0.5)
    w0m, bm = t_mid.at(wing, 0.5)
    assert np.allclose(w0 + b @ u, w0m + bm @ (u - t_mid.u_ref))
    # the same torque demand takes larger flap deflections at low throttle, and the demand is met
    demand = np.array([1.0, 0.05, 0.0, 0.0])
    u_lo = alloc.update(demand, wing, 0.0, 12.0, throttle=0.1)
    u_hi = alloc.update(demand, wing, 0.0, 12.0, throttle=0.5)
    opp = lambda v: 0.5 * (v[2] - v[3])  # noqa: E731
    assert abs(opp(u_lo)) > 2.0 * abs(opp(u_hi)) > 0.0
    with pytest.raises(ValueError, match="throttles"):
        SpeedScheduledAllocation(mini, (6.0,), w, throttles=(0.5, 0.2))


def test_ft_b_torque_takes_back_the_propeller_precession(mini, parts):
    """Eq. (17): both propellers turn the same way; their momentum lies along body z at the cruise angle."""
    from thor_dynamics.model import motor_rate_rad_s

    f = FtBRateFollower(mini, allocation=parts.ft_b_allocation)
    h = f._rotor_momentum(mini.actuators.cruise_wing_angle_rad)
    h_expected = 2.0 * mini.motor.rotor_inertia_kg_m2 * float(motor_rate_rad_s(0.5, mini))
    assert abs(h[0]) < 1e-12 and abs(h[1]) < 1e-9 and h[2] == pytest.approx(h_expected)
    # at FT-b's 1.3 rad/s about y that is ~0.05 N m about x, 16 rad/s^2 on the 0.0032 kg m^2 axis
    assert abs(np.cross([0.0, 1.3, 0.0], h)[0]) == pytest.approx(0.05, abs=0.01)


def test_ft_b_follower_rate_setpoint_is_feed_forward_plus_attitude_error(mini, parts):
    f = FtBRateFollower(mini, allocation=parts.ft_b_allocation)
    up = np.array([1.0, 0.0, 0.0, 0.0])
    snap = SensorSnapshot(imu=ImuSample(0, (0.0, 0.0, 0.0), (0.0, 0.0, 9.8)), pose=PoseSample(0, (0.0, 0.0, 5.0), tuple(up)))
    f.update(0.0, snap, up, [0.5, -0.2, 0.1], 0.004, math.pi / 2)
    assert f.status.rate_sp == pytest.approx((0.5, -0.2, 0.1))
    q_ref = quat_integrate(up, np.array([0.0, 0.0, 1.0]), 0.1)  # 0.1 rad about body z ahead
    f.update(0.004, snap, q_ref, None, 0.004, math.pi / 2)
    assert f.status.rate_sp[2] == pytest.approx(4.0 * 0.1, rel=0.02) and abs(f.status.rate_sp[0]) < 1e-9
    # q and -q of the reference give the same setpoint
    f.update(0.008, snap, -q_ref, None, 0.004, math.pi / 2)
    assert f.status.rate_sp[2] == pytest.approx(4.0 * 0.1, rel=0.02)


@pytest.mark.parametrize("yaw0, target, noise, yaw_init", CASES)
def test_transition_reaches_stable_cruise(mini, parts, tmp_path, yaw0, target, noise, yaw_init):
    # the near-pi turn leaves FT-b at ~13 m/s and the cruise ramps its speed setpoint down at
    # 1 m/s^2: it gets the campaign's own 5 s + 5 s of cruise, not the short one
    cfg = SHORT if abs(yaw_init) < 3.0 else replace(SHORT, settle_s=5.0, window_s=5.0)
    r, log = fly_case(mini, 0, yaw0, target, noise, tmp_path / "case.mcap", cfg, parts, keep_log=True)
    print(r)
    assert r.yaw_init_rad == pytest.approx(yaw_init, abs=0.05)  # the case is the one meant
    assert r.modes == ["HOVER", "FT_A", "FT_B", "CRUISE"], r.modes
    assert r.success, r.reason
    assert r.altitude_lost_ft_m < 0.5  # the sequencer's abort bound is 1 m; measured 0.09-0.13 m
    # issue 14: from the hand-over on within 0.5 m of the FT-a altitude (campaigns: at most 0.33 m)
    assert r.handover_deviation_m <= 0.5, r.handover_deviation_m
    assert r.ft_b_duration_s < r.t_f_s + 0.3
    assert r.t_ft_a_s >= 5.0  # hovered >= 5 s first (Sec. 3.4.2)
    # the FT-b rates follow the table: RMS error to the desired rates below 0.45 rad/s on each axis
    # (measured 0.23-0.34 rad/s in the -1.63 case)
    ph = np.array(log["ctl_phase"])
    sel = ph == "FT_B"
    t_ctl = log["ctl_t"][sel]
    w_true = np.column_stack([np.interp(t_ctl, log["t"], log["w"][:, k]) for k in range(3)])
    rms = np.sqrt(np.mean((w_true - log["rate_sp"][sel]) ** 2, axis=0))
    assert np.all(rms < 0.45), rms
    if yaw_init == CASES[1][3]:
        a = plot_fig22(log, tmp_path / "f22.png", r)
        b = plot_fig23(log, tmp_path / "f23.png", r)
        assert a.stat().st_size > 10_000 and b.stat().st_size > 10_000


def test_full_flight_scenario_registered_and_flies(mini, tmp_path):
    from thor_control.scenarios import CONTROL_SCENARIOS

    sc = CONTROL_SCENARIOS["full_flight"]
    assert sc.duration_s >= 5.0 + 20.0
    s = run_scenario(mini, sc, 3, tmp_path / "ff.mcap", duration_s=15.0)
    assert s.error is None
    rec = read_recording(tmp_path / "ff.mcap")
    assert rec.mode.mode == ["HOVER", "FT_A", "FT_B", "CRUISE"]
    assert rec.mode.t[1] >= 5.0
    gt = rec.ground_truth
    late = gt.t > 13.0
    speed = np.linalg.norm(gt.velocity_world[late], axis=1)
    assert np.all(speed > 5.0) and np.all(gt.position[:, 2] > 5.0)
    v = gt.velocity_world[late].mean(axis=0)
    assert v[0] > 4.0  # toward the east (paper heading pi/2)


def test_full_flight_refuses_the_spartan(spartan):
    from thor_control.scenarios import CONTROL_SCENARIOS
    from thor_dynamics.model import ModelOptions

    sc = CONTROL_SCENARIOS["full_flight"]
    with pytest.raises(ValueError, match="collective servo"):
        sc.controller(spartan, ModelOptions(), sc.initial_state(spartan))


def test_draw_cases_prefix_stable_and_cli_rejects_bad_input(tmp_path):
    assert draw_cases(3, 5) == draw_cases(7, 5)[:3]
    assert draw_cases(3, 5) != draw_cases(3, 6)
    for args, word in ((["--n", "0"], "--n"), (["--seed", "-1"], "--seed"), (["--vehicle", "spartan"], "--vehicle"),
                       (["--vehicle", str(tmp_path / "none.yaml")], "--vehicle")):
        r = subprocess.run([sys.executable, "-m", "thor_transition.campaign", "--out", str(tmp_path / "o"), *args],
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and word in lines[0] and "Traceback" not in r.stderr, r.stderr


def test_new_cores_import_with_rclpy_unimportable():
    code = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'rclpy' or name.startswith('rclpy.'):\n"
        "            raise ImportError('rclpy is blocked in this test')\n"
        "sys.meta_path.insert(0, Block())\n"
        "import thor_control.ft_b, thor_control.flight, thor_control.scenarios, thor_transition.campaign\n"
        "assert not any(k == 'rclpy' or k.startswith('rclpy.') for k in sys.modules)\n"
        "print('ok')\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "ok"


def test_abort_level_then_respin_back_to_the_monocopter_hover(mini, parts, tmp_path):
    """A forced FT-b abort (0.02 rad attitude bound): LEVEL, then RESPIN flies a fresh hover controller."""
    from thor_control.flight import build_transition_flight
    from thor_dynamics.model import initial_state
    from thor_dynamics.scenarios import Scenario, Setpoints
    from thor_transition.sequencer import SequencerConfig

    x0 = initial_state(mini, position=(0.0, 0.0, 10.0), yaw_rad=-2.0, omega_z_rad_s=mini.control.omega_z_target_rad_s)
    fl = build_transition_flight(mini, x0, math.pi / 2, table=parts.table, ft_a_table=parts.ft_a_table,
                                 ft_b_allocation=parts.ft_b_allocation,
                                 sequencer_config=SequencerConfig(ft_b_max_attitude_error_rad=0.02))
    sc = Scenario("respin", "forced abort", 20.0, lambda t, p: Setpoints(), initial_state=lambda p: x0)
    s = run_scenario(mini, sc, 1, tmp_path / "respin.mcap", controller=fl)
    assert s.error is None
    stages = [m for _, m in fl.sequencer.status.history]
    assert stages == ["FT_A", "FT_B", "ABORT", "ABORT/RESPIN"], stages
    assert not fl.respin_unavailable
    gt = read_recording(tmp_path / "respin.mcap").ground_truth
    t_respin = fl.sequencer.status.history[-1][0]
    after = gt.t > t_respin
    z0 = float(np.interp(t_respin, gt.t, gt.position[:, 2]))
    last = gt.t > gt.t[-1] - 2.0
    wz = gt.angular_velocity_body[last, 2]
    print(f"RESPIN at {t_respin:.2f} s from {z0:.2f} m: max {gt.position[after, 2].max():.2f} m, "
          f"end {gt.position[-1, 2]:.2f} m, omega_z {wz.min():.1f}-{wz.max():.1f} rad/s")
    assert np.all(np.abs(wz - mini.control.omega_z_target_rad_s) < 3.0)  # spinning again at the hover rate
    assert abs(gt.position[-1, 2] - z0) < 1.0 and gt.position[after, 2].min() > z0 - 1.0
    assert gt.position[after, 2].max() < z0 + 8.0  # measured +6.2 m: full throttle before the spin builds
    assert abs(gt.position[-1, 0]) < 3.0 and abs(gt.position[-1, 1]) < 3.0
