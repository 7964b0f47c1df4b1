"""The planned back transition cruise -> hover (issue 14, item 3) and the cruise hand-over's
model-derived parts (item 2): sequencer path, flight, node-graph follower, figures."""
from __future__ import annotations

import math

import numpy as np
import pytest

from thor_dynamics.model import ModelOptions
from thor_dynamics.scenarios import find_scenario, run_scenario
from thor_msgs_py.recording import read_recording
from thor_transition.attitude import angle_between, nearest_upright, paper_heading_of_upright, quat_mul, tilt_of
from thor_transition.sequencer import (AbortReason, FtMeasurement, FtPhase, FtSequencer, SequencerConfig,
                                       measurement_from_snapshot)
from thor_transition.tables import FtTable, default_table_path

from test_transition_sequencer import DT, Craft, phases


@pytest.fixture(scope="module")
def table(mini):
    return FtTable.load(default_table_path("mini"), mini)


class SpinningCraft(Craft):
    """The kinematic stand-in, also spinning up to the BT_SPIN target."""

    def step(self, sp, dt=DT):
        if sp.phase == FtPhase.BT_SPIN:
            self.w = np.array([0.0, 0.0, sp.yaw_rate_rad_s * min(1.0, self.t - self.spin_from)])
            angle = float(np.linalg.norm(self.w)) * dt
            self.q = quat_mul(self.q, np.array([math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)]))
            self.t += dt
            return
        self.spin_from = self.t
        super().step(sp, dt)


def _to_cruise(mini, table, cfg=SequencerConfig()):
    seq = FtSequencer(mini, table, cfg)
    craft = SpinningCraft(mini, heading_rad=0.4, altitude_m=10.0)
    seq.request_transition()
    while seq.phase != FtPhase.CRUISE:
        craft.step(seq.update(craft.measure()))
        assert craft.t < 20.0
    return seq, craft


def test_back_transition_path_flare_spin_hover(mini, table):
    seq, craft = _to_cruise(mini, table)
    assert not FtSequencer(mini, table).request_back_transition()  # only from CRUISE
    for _ in range(50):
        craft.step(seq.update(craft.measure()))
    q_cruise = craft.q.copy()
    assert seq.request_back_transition()
    log = []
    for _ in range(int(10.0 / DT)):
        sp = seq.update(craft.measure())
        log.append((craft.t, sp))
        craft.step(sp)
    assert phases(log) == [FtPhase.BT_FLARE, FtPhase.BT_SPIN, FtPhase.HOVER]
    flare = [sp for _, sp in log if sp.phase == FtPhase.BT_FLARE]
    # the reference starts at the cruise attitude and ends on the nearest upright, heading kept
    assert angle_between(flare[0].attitude_wxyz, q_cruise) < 0.02
    assert tilt_of(flare[-1].attitude_wxyz) < 1e-6
    assert angle_between(flare[-1].attitude_wxyz, nearest_upright(q_cruise)) < 1e-6
    assert all(sp.wing_angle_rad == mini.actuators.cruise_wing_angle_rad for sp in flare)
    spin = [sp for _, sp in log if sp.phase == FtPhase.BT_SPIN]
    assert spin[0].attitude_wxyz is None and spin[0].yaw_rate_rad_s == mini.control.omega_z_target_rad_s
    assert spin[0].wing_angle_rad == mini.actuators.hover_wing_angle_rad
    assert spin[0].altitude_m == pytest.approx(10.0)
    assert seq.status.bt_start_altitude_m == pytest.approx(10.0) and seq.status.abort_reason is None


def test_flare_rates_integrate_to_its_reference(mini, table):
    seq, craft = _to_cruise(mini, table)
    seq.request_back_transition()
    m = craft.measure()
    sp0 = seq.update(m)
    q = np.asarray(m.quaternion_wxyz, dtype=float)
    n = 300
    for k in range(n):  # midpoint rule on the feed-forward rates alone
        tau = (k + 0.5) * seq.config.bt_flare_s / n
        _, w = seq._bt_reference(tau)
        a = float(np.linalg.norm(w)) * seq.config.bt_flare_s / n
        ax = w / max(float(np.linalg.norm(w)), 1e-300)
        q = quat_mul(q, np.array([math.cos(a / 2), *(math.sin(a / 2) * ax)]))
    assert sp0.phase == FtPhase.BT_FLARE
    assert angle_between(q, seq._bt_reference(seq.config.bt_flare_s)[0]) < 1e-4


@pytest.mark.parametrize("fault", ["altitude", "attitude", "spin"])
def test_back_transition_aborts(mini, table, fault):
    seq, craft = _to_cruise(mini, table, SequencerConfig(bt_spin_timeout_s=2.0))
    seq.request_back_transition()
    for _ in range(int(8.0 / DT)):
        if fault == "altitude" and seq.phase == FtPhase.BT_FLARE:
            craft.z -= 0.05
        if fault == "attitude" and seq.phase == FtPhase.BT_FLARE:
            craft.q = quat_mul(craft.q, np.array([math.cos(0.02), math.sin(0.02), 0.0, 0.0]))
        sp = seq.update(craft.measure())
        if fault == "spin" and sp.phase == FtPhase.BT_SPIN:
            sp = type(sp)(FtPhase.BT_SPIN, yaw_rate_rad_s=5.0)  # the craft does not spin up
        craft.step(sp)
        if seq.phase == FtPhase.ABORT:
            break
    assert seq.phase == FtPhase.ABORT
    want = {"altitude": AbortReason.ALTITUDE, "attitude": AbortReason.ATTITUDE, "spin": AbortReason.TIMEOUT}[fault]
    assert seq.status.abort_reason == want
    safe = seq.update(craft.measure())
    assert safe.altitude_m == pytest.approx(seq.status.bt_start_altitude_m)


@pytest.fixture(scope="module")
def back_flight(mini, tmp_path_factory):
    """The headless full_flight_back (35 s), its controller traced."""
    from thor_control.replay import TraceRecorder

    sc = find_scenario("full_flight_back")
    flight = sc.controller(mini, ModelOptions(), sc.initial_state(mini))
    rec = TraceRecorder(flight)
    out = tmp_path_factory.mktemp("bt") / "full_flight_back.mcap"
    summary = run_scenario(mini, sc, 1, out, controller=rec)
    return flight, rec.trace(), read_recording(out), summary


def test_full_flight_back_recovers_a_stable_hover(mini, back_flight):
    from thor_transition.campaign import stable_hover_since

    flight, _, r, summary = back_flight
    assert summary.error is None
    assert r.mode.mode == ["HOVER", "FT_A", "FT_B", "CRUISE", "BT_FLARE", "BT_SPIN", "HOVER"]
    gt = r.ground_truth
    t_bt, t_hover = r.mode.t[4], r.mode.t[6]
    i_bt = int(np.searchsorted(gt.t, t_bt))
    z = gt.position[:, 2]
    assert z[i_bt] - np.min(z[i_bt:]) < 0.5  # altitude lost from the request on
    assert np.max(z[i_bt:]) - z[i_bt] < 3.0
    sel = gt.t >= t_hover
    q = gt.quaternion[sel]
    tilt = np.arccos(np.clip(1 - 2 * (q[:, 1] ** 2 + q[:, 2] ** 2), -1, 1))
    w = mini.control.omega_z_target_rad_s
    ok = (np.abs(gt.angular_velocity_body[sel, 2] - w) <= 0.1 * w) & (tilt < 0.1) \
        & (np.linalg.norm(gt.velocity_world[sel], axis=1) < 0.5)
    assert stable_hover_since(gt.t[sel], ok, 3.0) is not None
    assert flight._spin.capped_ticks > 0  # the spin-up held the throttle back while the thrust pointed up


def test_the_node_graph_follower_flies_the_same_commands(mini, back_flight):
    """SetpointFlight (the controller node's follower of the sequencer node, --controller
    thor_control.flight:build_setpoint_flight) given the sequencer's setpoints as messages
    answers as the headless flight's own followers, tick for tick."""
    from thor_control.flight import build_setpoint_flight
    from thor_control.replay import replay
    from thor_transition.sequencer_node import phase_setpoint

    _, trace, _, _ = back_flight
    sc = find_scenario("full_flight_back")
    x0 = sc.initial_state(mini)
    follower = build_setpoint_flight(mini, ModelOptions(), x0)
    seq = FtSequencer(mini, follower.flight.sequencer.table,
                      SequencerConfig(target_heading_rad=follower.flight.sequencer.config.target_heading_rad))
    seq.request_transition()
    k_bt = int(np.argmax(trace.modes == "BT_FLARE"))

    class Nodes:  # what the sequencer node and the controller node do per lockstep tick
        k = 0

        @property
        def mode(self):
            return follower.mode

        def update(self, t, sensors, dt_s):
            if self.k == k_bt:
                assert seq.request_back_transition()
            self.k += 1
            sp = seq.update(measurement_from_snapshot(t, sensors))
            follower.set_phase_setpoint(phase_setpoint(int(round(t * 1e9)), sp))
            return follower.update(t, sensors, dt_s)

    sc_flight = sc.controller(mini, ModelOptions(), x0)
    u_ref, _, _ = replay(sc_flight, trace)
    u, modes, _ = replay(Nodes(), trace)
    assert list(modes) == list(trace.modes)
    assert np.max(np.abs(u - u_ref)) < 1e-9


def test_report_gives_the_lowest_altitude_over_the_whole_flight(back_flight):
    from thor_dynamics.report import summarize, to_markdown

    _, _, r, _ = back_flight
    s = summarize(r)
    z = r.pose.position[:, 2]
    assert s["altitude"]["lowest_m"] == pytest.approx(float(np.min(z)))
    i_a = r.pose.t >= r.mode.t[1]
    assert s["altitude"]["lowest_after_transition_start_m"] == pytest.approx(float(np.min(z[i_a])))
    assert "Lowest altitude over the whole flight" in to_markdown(s)


def test_campaign_altitude_figures_span_the_whole_flight():
    from thor_transition.campaign import CaseResult, altitude_figures, stable_hover_since

    t = np.linspace(0.0, 20.0, 2001)
    z = np.full_like(t, 10.0)
    z[(t > 9.0) & (t < 10.0)] = 10.3  # a climb after the hand-over at 8 s
    z[(t > 15.0) & (t < 16.0)] = 9.2  # and a sink long after it
    res = CaseResult(0, 0.0, 0.0, 0)
    altitude_figures(res, t, z, {"FT_A": 5.0, "FT_B": 6.7, "CRUISE": 8.0})
    assert res.altitude_lost_ft_m == pytest.approx(0.0)  # until CRUISE: nothing lost
    assert res.sink_below_ft_m == pytest.approx(0.8) and res.min_altitude_after_ft_m == pytest.approx(9.2)
    assert res.handover_deviation_m == pytest.approx(0.8)
    ok = (t > 3.0) & ~((t > 4.0) & (t < 4.5))
    assert stable_hover_since(t, ok, 3.0) == pytest.approx(4.5, abs=0.011)
    assert stable_hover_since(t, t < 2.0, 3.0) is None


def test_post_stall_trim_balances_the_model_past_the_stall(mini):
    from thor_control.cruise import (SECTION_STALL_RAD, body_alpha_at_local, post_stall_trim, thrust_at_local)

    speeds, alphas, thrusts = post_stall_trim(mini)
    assert speeds[0] == 6.0 and len(speeds) == len(alphas) == len(thrusts)
    assert all(np.diff(alphas) < 0)  # faster: less angle of attack
    for v, a, f in zip(speeds, alphas, thrusts):
        assert a > body_alpha_at_local(mini, SECTION_STALL_RAD, v, f)  # past the stall
        assert 3.0 < f < 7.0  # about the weight (5.3 N): the back of the power curve
    for v, f, a in ((8.0, 5.0, 0.6), (12.0, 1.0, 0.3)):  # the two forms are each other's inverse
        assert body_alpha_at_local(mini, 0.2, v, thrust_at_local(mini, 0.2, v, a)) == pytest.approx(a, abs=1e-9)
