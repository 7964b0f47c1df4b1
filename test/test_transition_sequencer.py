"""FT sequencer: phases, hand-overs and aborts driven by synthetic measurement sequences."""
from __future__ import annotations

import math

import numpy as np
import pytest

from thor_msgs_py import names
from thor_msgs_py.samples import ImuSample, PoseSample
from thor_dynamics.scenarios import SensorSnapshot
from thor_transition.attitude import (angle_between, cruise_attitude, paper_heading_of_upright, quat_about_x,
                                      quat_conj, quat_mul, tilt_of, upright_from_paper_heading)
from thor_transition.sequencer import (AbortReason, FtFlightController, FtMeasurement, FtPhase, FtSequencer,
                                       SequencerConfig, measurement_from_snapshot)
from thor_transition.tables import FtTable, default_table_path

DT = 0.01  # 100 Hz: the sequencer does not depend on the rate; the tests stay quick


@pytest.fixture(scope="module")
def table(mini):
    return FtTable.load(default_table_path("mini"), mini)


class Craft:
    """Kinematic stand-in for the craft and its controllers: spins in hover, spins down in FT-a,
    and follows the rate setpoint plus a proportional attitude correction elsewhere."""

    def __init__(self, p, heading_rad: float = 0.4, altitude_m: float = 1.5) -> None:
        self.p = p
        self.q = upright_from_paper_heading(heading_rad)
        self.w = np.array([0.0, 0.0, p.control.omega_z_target_rad_s])
        self.z = altitude_m
        self.t = 0.0

    def measure(self, stamp_lag_s: float = 0.0) -> FtMeasurement:
        s = self.t - stamp_lag_s
        return FtMeasurement(self.t, self.q.copy(), self.w.copy(), self.z, s, s, s)

    def step(self, sp, dt: float = DT) -> None:
        if sp.phase == FtPhase.HOVER or (sp.phase == FtPhase.ABORT and sp.attitude_wxyz is None):
            self.w = np.array([0.0, 0.0, sp.yaw_rate_rad_s])
        elif sp.phase == FtPhase.FT_A:
            self.w = self.w * math.exp(-dt / 0.3)  # the rotation is brought to a halt
        else:
            w = np.zeros(3) if sp.body_rate_rad_s is None else np.asarray(sp.body_rate_rad_s)
            if sp.attitude_wxyz is not None:
                e = quat_mul(quat_conj(self.q), sp.attitude_wxyz)
                w = w + 6.0 * 2.0 * np.sign(e[0] if e[0] != 0 else 1.0) * e[1:]
            self.w = w
        # exact for a rate held over the step: q <- q (x) exp(w dt / 2)
        angle = float(np.linalg.norm(self.w)) * dt
        axis = self.w / max(float(np.linalg.norm(self.w)), 1e-300)
        self.q = quat_mul(self.q, np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis]))
        self.q /= np.linalg.norm(self.q)
        self.t += dt


def fly(seq, craft, seconds, request_at=0.0, disturb=None):
    """Run the loop; ``disturb(craft)`` may alter the craft before each measurement. Returns setpoints."""
    out = []
    requested = False
    for _ in range(int(round(seconds / DT))):
        if not requested and craft.t >= request_at:
            seq.request_transition()
            requested = True
        if disturb is not None:
            disturb(craft)
        sp = seq.update(craft.measure())
        out.append((craft.t, sp))
        craft.step(sp)
    return out


def phases(log):
    seen = []
    for _, sp in log:
        if not seen or seen[-1] != sp.phase:
            seen.append(sp.phase)
    return seen


def test_full_sequence_reaches_cruise_at_the_target_heading(mini, table):
    target = math.pi / 2  # east, as in Fig. 23
    seq = FtSequencer(mini, table, SequencerConfig(target_heading_rad=target))
    craft = Craft(mini, heading_rad=0.4)
    log = fly(seq, craft, 12.0, request_at=1.0)
    assert phases(log) == [FtPhase.HOVER, FtPhase.FT_A, FtPhase.FT_B, FtPhase.CRUISE]
    t_a = next(t for t, sp in log if sp.phase == FtPhase.FT_A)
    assert t_a >= 5.0 - 1e-9  # at least 5 s of hover (Sec. 3.4.2), although asked at 1 s
    last = log[-1][1]
    assert last.cruise is not None
    assert last.cruise.heading_rad == pytest.approx(target)
    assert last.cruise.heading_enu_rad == pytest.approx(0.0)
    assert angle_between(craft.q, cruise_attitude(target)) < math.radians(3)
    st = seq.status
    assert st.t_f_s == pytest.approx(table.t_f(st.yaw_init_rad))
    assert all(sp.phase.value in names.FLIGHT_MODES for _, sp in log)


def test_ft_a_setpoint_and_its_exit_condition(mini, table):
    cfg = SequencerConfig()
    seq = FtSequencer(mini, table, cfg)
    craft = Craft(mini)
    log = fly(seq, craft, 8.0, request_at=0.0)
    ft_a = [(t, sp) for t, sp in log if sp.phase == FtPhase.FT_A]
    assert ft_a, phases(log)
    for _, sp in ft_a:
        assert sp.yaw_rate_rad_s == 0.0
        assert sp.wing_angle_rad == mini.actuators.cruise_wing_angle_rad
        assert tilt_of(sp.attitude_wxyz) < 1e-9
        assert sp.altitude_m == pytest.approx(1.5)
    # FT_B only once the rotation has stopped for settle_s
    t_b = next(t for t, sp in log if sp.phase == FtPhase.FT_B)
    assert t_b - ft_a[0][0] > cfg.settle_s
    assert math.exp(-(t_b - cfg.settle_s - ft_a[0][0]) / 0.3) * mini.control.omega_z_target_rad_s < cfg.stop_rate_rad_s + 0.05


def test_ft_b_plays_the_table_for_the_yaw_measured_at_its_start(mini, table):
    target = -2.5
    seq = FtSequencer(mini, table, SequencerConfig(target_heading_rad=target))
    craft = Craft(mini, heading_rad=1.0)
    log = fly(seq, craft, 9.0, request_at=0.0)
    ft_b = [(t, sp) for t, sp in log if sp.phase == FtPhase.FT_B]
    t0 = ft_b[0][0]
    yaw_init = seq.status.yaw_init_rad
    assert -math.pi <= yaw_init <= math.pi
    for t, sp in ft_b[1:-1:10]:
        tau = t - t0
        if tau < seq.status.t_f_s - DT:
            assert np.allclose(sp.body_rate_rad_s, table.rates(tau, yaw_init), atol=0.02)
    # the reference ends on the cruise attitude of the target heading
    assert angle_between(seq._reference(seq.status.t_f_s), cruise_attitude(target)) < math.radians(0.5)


def test_yaw_init_is_heading_minus_target_in_the_paper_convention(mini, table):
    seq = FtSequencer(mini, table, SequencerConfig(target_heading_rad=0.5))
    q = upright_from_paper_heading(2.0)
    seq.request_transition()
    t = 0.0
    while seq.phase != FtPhase.FT_B and t < 10.0:
        seq.update(FtMeasurement(t, q, np.zeros(3), 1.0, t, t, t))
        t += DT
    assert seq.phase == FtPhase.FT_B
    assert seq.status.yaw_init_rad == pytest.approx(1.5)
    assert paper_heading_of_upright(q) == pytest.approx(2.0)


def test_no_valid_table_refuses_the_transition_and_stays_in_hover(mini, tmp_path):
    seq = FtSequencer.from_table_file(mini, tmp_path / "missing.npz")
    assert seq.request_transition() is False
    assert "no valid FT table" in seq.status.refusal and "not found" in seq.status.refusal
    craft = Craft(mini)
    log = fly(seq, craft, 6.0)
    assert phases(log) == [FtPhase.HOVER]
    assert log[-1][1].yaw_rate_rad_s == mini.control.omega_z_target_rad_s
    assert log[-1][1].wing_angle_rad == mini.actuators.hover_wing_angle_rad


def test_stale_sensors_in_hover_delay_the_start(mini, table):
    seq = FtSequencer(mini, table)
    seq.request_transition()
    craft = Craft(mini)
    for _ in range(int(7.0 / DT)):
        lag = 0.5 if 3.0 <= craft.t < 3.2 else 0.0  # a 0.2 s sensor gap restarts the 5 s hover count
        craft.step(seq.update(craft.measure(stamp_lag_s=lag)))
    assert seq.phase == FtPhase.HOVER
    assert "stale" in seq.status.refusal
    for _ in range(int(1.5 / DT)):
        craft.step(seq.update(craft.measure()))
    assert seq.phase == FtPhase.FT_A
    t_a = next(t for t, ph in seq.status.history if ph == "FT_A")
    assert t_a == pytest.approx(3.2 + 5.0, abs=2 * DT)


def test_attitude_error_in_ft_b_aborts_to_level_then_respin(mini, table):
    seq = FtSequencer(mini, table)
    craft = Craft(mini)
    state = {"kicked": False}

    def kick(c):
        if seq.phase == FtPhase.FT_B and not state["kicked"] and c.t - seq.status.phase_since_s > 0.3:
            c.q = quat_mul(c.q, quat_about_x(0.8))  # a gust tips the craft off the reference
            state["kicked"] = True

    log = fly(seq, craft, 12.0, disturb=kick)
    assert phases(log) == [FtPhase.HOVER, FtPhase.FT_A, FtPhase.FT_B, FtPhase.ABORT]
    assert seq.status.abort_reason == AbortReason.ATTITUDE
    aborts = [sp for _, sp in log if sp.phase == FtPhase.ABORT]
    first = aborts[0]
    assert "LEVEL" in first.detail and "attitude_error" in first.detail
    assert tilt_of(first.attitude_wxyz) < 1e-9 and np.allclose(first.body_rate_rad_s, 0.0)
    assert first.wing_angle_rad == mini.actuators.cruise_wing_angle_rad
    last = aborts[-1]
    assert "RESPIN" in last.detail  # upright and still: back to the monocopter hover
    assert last.wing_angle_rad == mini.actuators.hover_wing_angle_rad
    assert last.yaw_rate_rad_s == mini.control.omega_z_target_rad_s
    assert seq.request_transition() is False  # latched
    seq.reset()
    assert seq.phase == FtPhase.HOVER


def test_altitude_loss_aborts(mini, table):
    seq = FtSequencer(mini, table)
    craft = Craft(mini)

    def sink(c):
        if seq.phase == FtPhase.FT_A:
            c.z -= 2.0 * DT  # 2 m/s down

    fly(seq, craft, 8.0, disturb=sink)
    assert seq.phase == FtPhase.ABORT and seq.status.abort_reason == AbortReason.ALTITUDE


def test_ft_a_timeout_while_still_spinning_goes_straight_to_respin(mini, table):
    seq = FtSequencer(mini, table, SequencerConfig(ft_a_timeout_s=2.0))
    craft = Craft(mini)

    def keep_spinning(c):
        if seq.phase == FtPhase.FT_A:
            c.w = np.array([0.0, 0.0, 20.0])

    log = fly(seq, craft, 9.0, disturb=keep_spinning)
    assert seq.phase == FtPhase.ABORT and seq.status.abort_reason == AbortReason.TIMEOUT
    first = next(sp for _, sp in log if sp.phase == FtPhase.ABORT)
    assert "RESPIN" in first.detail and first.attitude_wxyz is None


def test_stale_sensors_in_ft_b_abort(mini, table):
    seq = FtSequencer(mini, table)
    craft = Craft(mini)
    seq.request_transition()
    while seq.phase != FtPhase.FT_B and craft.t < 10:
        craft.step(seq.update(craft.measure()))
    assert seq.phase == FtPhase.FT_B
    craft.step(seq.update(craft.measure()))
    sp = seq.update(craft.measure(stamp_lag_s=0.3))
    assert sp.phase == FtPhase.ABORT and seq.status.abort_reason == AbortReason.STALE_SENSORS
    sp = seq.update(FtMeasurement(craft.t + DT, None, None, None))
    assert sp.phase == FtPhase.ABORT and sp.attitude_wxyz is not None  # from the last good values


def test_ft_b_that_does_not_reach_q_f_times_out(mini, table):
    cfg = SequencerConfig()
    seq = FtSequencer(mini, table, cfg)
    craft = Craft(mini)

    def stuck(c):
        if seq.phase == FtPhase.FT_B and c.t - seq.status.phase_since_s >= seq.status.t_f_s:
            c.q = quat_mul(cruise_attitude(cfg.target_heading_rad), quat_about_x(0.3))
            c.w = np.zeros(3)

    log = fly(seq, craft, 10.0, disturb=stuck)
    assert seq.phase == FtPhase.ABORT and seq.status.abort_reason == AbortReason.TIMEOUT
    t_b = next(t for t, sp in log if sp.phase == FtPhase.FT_B)
    t_abort = next(t for t, sp in log if sp.phase == FtPhase.ABORT)
    assert t_abort - t_b == pytest.approx(seq.status.t_f_s + cfg.ft_b_timeout_margin_s, abs=2 * DT)
    after_tf = [sp for t, sp in log if sp.phase == FtPhase.FT_B and t - t_b > seq.status.t_f_s + DT]
    assert after_tf and all(np.allclose(sp.body_rate_rad_s, 0.0) for sp in after_tf)


def test_config_is_validated():
    with pytest.raises(ValueError, match="min_hover_s"):
        SequencerConfig(min_hover_s=2.0)
    with pytest.raises(ValueError, match="sensor_timeout_s"):
        SequencerConfig(sensor_timeout_s=float("nan"))


class Recorder:
    def __init__(self, value):
        self.value = value
        self.seen = []

    def update(self, t, sensors, setpoint, dt_s):
        assert isinstance(sensors, SensorSnapshot)
        self.seen.append(setpoint.phase)
        return np.full(6, self.value)


def test_flight_controller_dispatches_to_plugged_in_followers(mini, table):
    seq = FtSequencer(mini, table)
    hover, other = Recorder(0.1), Recorder(0.2)
    with pytest.raises(ValueError, match="CRUISE"):
        FtFlightController(seq, {FtPhase.HOVER: hover})
    fc = FtFlightController(seq, {FtPhase.HOVER: hover, FtPhase.FT_A: other, FtPhase.FT_B: other,
                                  FtPhase.CRUISE: other, FtPhase.ABORT: other})
    q = upright_from_paper_heading(0.0)
    snap = SensorSnapshot(imu=ImuSample(0, (0.0, 0.0, 0.0), (0.0, 0.0, 9.8), None),
                          pose=PoseSample(0, (0.0, 0.0, 1.0), tuple(q)))
    m = measurement_from_snapshot(0.0, snap)
    assert m.altitude_m == 1.0 and m.attitude_stamp_s == 0.0
    assert fc.mode == "HOVER"
    assert np.allclose(fc.update(0.0, snap, DT), 0.1)
    fc.request_transition()
    cmd = None
    for k in range(1, int(5.1 / DT)):
        stamp = int(round(k * DT * 1e9))
        snap = SensorSnapshot(imu=ImuSample(stamp, (0.0, 0.0, 0.0), (0.0, 0.0, 9.8), None),
                              pose=PoseSample(stamp, (0.0, 0.0, 1.0), tuple(q)))
        cmd = fc.update(k * DT, snap, DT)
    assert fc.mode in ("FT_A", "FT_B")
    assert np.allclose(cmd, 0.2) and other.seen and set(hover.seen) == {FtPhase.HOVER}
    assert not fc.request_back_transition() and "no follower for BT_FLARE" in seq.status.refusal
