"""The FT sequencer as its own node: converters, the pure loop and follower, the node with
stubs in one executor, and a lockstep flight through the launcher (sim, sequencer,
controller following it, recorder: separate processes)."""
from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import time
from dataclasses import replace

import numpy as np
import pytest

import thor_msgs_py.env  # noqa: F401  (before rclpy)
import rclpy
from rclpy.experimental import EventsExecutor

from graph_helpers import cleanup_shm, env as child_env, launch, shm_files, spin, summary_line
from thor_control.controller_node import ControlLoop, ControllerNodeConfig, PhaseFollower, build_controller
from thor_dynamics.model import ModelOptions
from thor_dynamics.scenarios import SensorSnapshot, run_scenario
from thor_dynamics.sim_node import find_scenario, scenario_start
from thor_msgs_py import convert, names, qos, topics_ext
from thor_msgs_py.convert import PhaseSetpoint, SimTick
from thor_msgs_py.recording import iter_raw, read_recording
from thor_msgs_py.ros_params import ParameterError
from thor_msgs_py.samples import ActuatorSample, ImuSample, PoseSample
from thor_transition.attitude import quat_about_z, wrap_pi
from thor_transition.sequencer import measurement_from_snapshot
from thor_transition.sequencer_node import (
    SequencerLoop, SequencerNode, SequencerNodeConfig, build_sequencer, phase_setpoint,
)
from thor_transition.tables import FtTable, default_table_path

pytestmark = pytest.mark.filterwarnings("ignore:.*no decoder for it")


# -- the message of the sequencer's setpoint -------------------------------------------------

def test_phase_setpoint_round_trips_with_nan_for_no_demand():
    full = PhaseSetpoint(123_456_789_012, "FT_B", (0.9, 0.1, -0.3, 0.3), (-1.2, 0.4, 0.0), None, 1.5708, 2.5,
                         None, None)
    cruise = PhaseSetpoint(5, "CRUISE", (0.5, -0.5, 0.5, -0.5), None, None, 1.57, None, math.pi / 2, 0.0)
    hover = PhaseSetpoint(0, "HOVER", yaw_rate_rad_s=33.0, wing_angle_rad=0.26)
    for s in (full, cruise, hover):
        m = convert.to_msg(s)
        assert list(m.name) == list(convert.PHASE_SETPOINT_NAMES)
        assert convert.phase_setpoint_from_msg(m) == s
    m = convert.to_msg(hover)
    assert math.isnan(m.position[1]) and m.position[0] == names.FLIGHT_MODES.index("HOVER")
    m.position[0] = 7.0
    with pytest.raises(ValueError, match="phase index"):
        convert.phase_setpoint_from_msg(m)
    m.name = m.name[:-1]
    with pytest.raises(ValueError, match="cruise_heading_enu"):
        convert.phase_setpoint_from_msg(m)
    with pytest.raises(ValueError, match="LANDING"):
        PhaseSetpoint(0, "LANDING")
    assert convert.topic_class(topics_ext.TOPIC_SEQUENCER_SETPOINT).__name__ == "JointState"


# -- configuration ---------------------------------------------------------------------------

def test_sequencer_config_checks_ranges_and_maps_to_the_core(mini):
    with pytest.raises(ParameterError, match="hover_min_s"):
        SequencerNodeConfig(hover_min_s=4.0)  # Sec. 3.4.2: at least 5 s
    with pytest.raises(ParameterError, match="target_heading_rad"):
        SequencerNodeConfig(target_heading_rad=10.0)
    with pytest.raises(ParameterError, match="sensor_qos"):
        SequencerNodeConfig(sensor_qos="fast")
    c = SequencerNodeConfig(target_heading_rad=-1.0, hover_min_s=6.0, max_altitude_loss_m=0.5).sequencer_config()
    assert (c.target_heading_rad, c.min_hover_s, c.max_altitude_loss_m) == (-1.0, 6.0, 0.5)
    assert SequencerNodeConfig().table_path() == default_table_path("mini")
    assert build_sequencer(SequencerNodeConfig(), mini).table is not None
    spartan = build_sequencer(SequencerNodeConfig(vehicle="spartan"))
    assert spartan.table is None and not spartan.request_transition()
    assert "ft_table_spartan" in spartan.status.refusal


def test_parameters_are_declared_with_description_and_range():
    context = rclpy.Context()
    rclpy.init(args=["x", "--ros-args", "-p", "target_heading_rad:=0.3", "-p", "hover_min_s:=7.0"], context=context)
    try:
        node = SequencerNode(context=context)
        cfg, desc = node.cfg, node.describe_parameter("target_heading_rad")
        hover = node.describe_parameter("hover_min_s")
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    assert cfg.target_heading_rad == 0.3 and cfg.hover_min_s == 7.0
    assert "north" in desc.description and "clockwise" in desc.description and desc.read_only
    assert hover.floating_point_range[0].from_value == 5.0


@pytest.mark.parametrize("arg, word", [("hover_min_s:=3.0", "hover_min_s"), ("vehicle:=/no/such.yaml", "no/such")])
def test_sequencer_node_cli_rejects_bad_parameters_in_one_line(arg, word):
    proc = subprocess.run([sys.executable, "-m", "thor_transition.sequencer_node", "--ros-args", "-p", arg],
                          capture_output=True, text=True, timeout=60, env=child_env())
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and word in lines[0] and "Traceback" not in proc.stderr


@pytest.mark.parametrize("args, word", [(["--ft-table", "t.npz"], "only with --sequencer"),
                                        (["--sequencer", "--ft-table", "/no/such.npz"], "/no/such.npz"),
                                        (["--sequencer", "--target-heading", "9"], "--target-heading")])
def test_launcher_rejects_bad_sequencer_options_in_one_line(tmp_path, capsys, args, word):
    from thor_msgs_py import launch as launcher

    assert launcher.main(["flight", "--out", str(tmp_path / "x"), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and word in err[0]
    assert not (tmp_path / "x.logs").exists()  # nothing started


# -- the pure parts ----------------------------------------------------------------------------

def _snap(t_ns, q=(1.0, 0.0, 0.0, 0.0), gyro=(0.0, 0.0, 33.0), z=2.0):
    return (ImuSample(t_ns, tuple(gyro), (0.0, 0.0, 9.8)), PoseSample(t_ns, (0.0, 0.0, z), tuple(q)))


def test_sequencer_loop_waits_for_gyro_and_pose_and_requests_at_its_time(mini):
    loop = SequencerLoop(build_sequencer(SequencerNodeConfig(request_transition_at_s=0.008), mini), 0.008)
    imu, pose = _snap(0)
    loop.on_imu(imu)
    loop.on_tick(SimTick(4_000_000, 2_000_000, 0, 0, True), now_s=0.0)
    assert not loop.ready(0.1, wait_s=0.5)  # the pose and the 2 ms gyro are missing (the mag is not read)
    loop.on_imu(replace(imu, stamp_ns=2_000_000))
    loop.on_pose(pose)
    assert loop.ready(0.1, wait_s=0.5)
    sp, changed, timed = loop.compute()
    assert (sp.stamp_ns, sp.phase, changed, timed) == (4_000_000, "HOVER", False, None)
    assert sp.yaw_rate_rad_s == mini.control.omega_z_target_rad_s and sp.attitude_wxyz is None
    loop.on_tick(SimTick(8_000_000, 2_000_000, 0, 0, True), now_s=1.0)
    _, _, timed = loop.compute()
    assert timed is not None and timed.accepted and timed.source == "request_transition_at_s"
    assert loop.sequencer.status.transition_requested
    loop.on_tick(SimTick(12_000_000, 10_000_000, 0, 0, True), now_s=2.0)
    assert not loop.ready(2.1, wait_s=0.5) and loop.ready(2.6, wait_s=0.5) and loop.late_ticks == 1


def test_sequencer_loop_goes_to_abort_when_the_controller_stops_answering(mini):
    loop = SequencerLoop(build_sequencer(SequencerNodeConfig(), mini), controller_timeout_s=0.1)
    cmd = ActuatorSample(0, (0.5, 0.5, 0.0, 0.0, 0.26, 0.26))

    def tick(t_ns):
        imu, pose = _snap(t_ns)
        loop.on_imu(imu)
        loop.on_pose(pose)
        loop.on_tick(SimTick(t_ns, t_ns, 0, t_ns, True), now_s=0.0)
        return loop.compute()[0]

    # before the controller's first command: no fault, however long (it starts after this node)
    for k in range(1, 60):
        assert tick(4_000_000 * k).phase == "HOVER"
    assert loop.controller_lost_at_s is None
    loop.on_command(replace(cmd, stamp_ns=240_000_000))
    loop.on_command(replace(cmd, stamp_ns=236_000_000))  # an older one changes nothing
    assert loop.command_ns == 240_000_000
    assert tick(340_000_000).phase == "HOVER"  # 0.100 s after the command: not yet
    assert loop.controller_lost_at_s is None
    sp = tick(344_000_000)
    assert sp.phase == "ABORT" and loop.controller_lost_at_s == pytest.approx(0.344)
    st = loop.sequencer.status
    assert st.abort_reason.value == "controller_lost"
    values = dict(loop.status_values())
    assert values["abort_reason"] == "controller_lost" and values["controller_lost_at_s"] == "0.344"
    assert not loop.sequencer.controller_lost(0.4, "again")  # already in ABORT: once


def test_a_far_future_command_does_not_keep_a_lost_controller_alive(mini):
    """A command stamped 2**31 - 1 s (a stray node, a bad clock) is ignored and counted: the
    controller that stops answering is still found lost controller_timeout_s later."""
    loop = SequencerLoop(build_sequencer(SequencerNodeConfig(), mini), controller_timeout_s=0.1)
    cmd = ActuatorSample(0, (0.5, 0.5, 0.0, 0.0, 0.26, 0.26))

    def tick(t_ns):
        imu, pose = _snap(t_ns)
        loop.on_imu(imu)
        loop.on_pose(pose)
        loop.on_tick(SimTick(t_ns, t_ns, 0, t_ns, True), now_s=0.0)
        return loop.compute()[0]

    tick(4_000_000)
    loop.on_command(replace(cmd, stamp_ns=4_000_000))
    loop.on_command(replace(cmd, stamp_ns=(2**31 - 1) * 1_000_000_000))
    assert loop.command_ns == 4_000_000 and loop.commands_ahead == 1
    for k in range(2, 28):
        tick(4_000_000 * k)
    assert loop.controller_lost_at_s == pytest.approx(0.108)


def test_control_loop_following_waits_for_the_setpoint_of_the_tick(mini):
    class Recorder:
        mode = "HOVER"

        def __init__(self):
            self.got = []

        def set_phase_setpoint(self, sp):
            self.got.append(sp)

        def update(self, t, sensors, dt_s):
            return np.zeros(6)

    ctrl = Recorder()
    loop = ControlLoop(ctrl, 0.004, follow_setpoint=True)
    imu, pose = _snap(0)
    loop.on_imu(imu)
    loop.on_pose(pose)
    loop.on_tick(SimTick(4_000_000, 0, -1, 0, True), now_s=0.0)
    loop.on_phase_setpoint(PhaseSetpoint(0, "HOVER"))
    assert not loop.ready(0.1, wait_s=0.5)  # the setpoint of the previous tick is not enough
    loop.on_phase_setpoint(PhaseSetpoint(4_000_000, "FT_A"))
    loop.on_phase_setpoint(PhaseSetpoint(0, "HOVER"))  # an older one arriving late is ignored
    assert loop.ready(0.1, wait_s=0.5)
    loop.compute()
    assert [s.phase for s in ctrl.got] == ["FT_A"]
    # not following: the setpoint is not waited for (the existing behaviour)
    plain = ControlLoop(ctrl, 0.004)
    plain.on_imu(imu)
    plain.on_pose(pose)
    plain.on_tick(SimTick(4_000_000, 0, -1, 0, True), now_s=0.0)
    assert plain.ready(0.0, wait_s=0.5)


class _Stub:
    def __init__(self, mode, value):
        self.mode, self.value, self.calls, self.rate_sp, self.wing_from = mode, value, 0, "unset", None

    def update(self, t, sensors, dt_s):
        self.calls += 1
        return np.full(6, self.value)

    def set_rate_setpoint(self, r):
        self.rate_sp = None if r is None else np.array(r)

    def start_from_wing_angle(self, w):
        self.wing_from = w


def test_phase_follower_hands_over_per_phase(mini):
    hover, ft_a, cruises = _Stub("HOVER", 0.3), _Stub("FT_A", 0.5), []

    def cruise(heading_enu, z):
        cruises.append((heading_enu, z))
        return _Stub("CRUISE", 0.7)

    f = PhaseFollower(mini, hover, ft_a, cruise, k_attitude_per_s=4.0)
    q = quat_about_z(0.3)
    imu, pose = _snap(0, q=q)
    snap = SensorSnapshot(imu=imu, pose=pose)
    assert f.mode == "HOVER" and f.update(0.0, snap, 0.004)[0] == 0.3  # no setpoint yet: hover
    f.set_phase_setpoint(PhaseSetpoint(4, "FT_A", tuple(q), None, 0.0, 1.57, 2.0))
    assert f.update(0.004, snap, 0.004)[0] == 0.5 and ft_a.wing_from == 0.3 and ft_a.rate_sp is None
    # FT_B: the table rate plus k * the attitude error; zero error -> the feed-forward alone
    f.set_phase_setpoint(PhaseSetpoint(8, "FT_B", tuple(q), (-1.0, 0.2, 0.1), None, 1.57, 2.0))
    f.update(0.008, snap, 0.004)
    np.testing.assert_allclose(ft_a.rate_sp, [-1.0, 0.2, 0.1], atol=1e-12)
    f.set_phase_setpoint(PhaseSetpoint(12, "FT_B", tuple(quat_about_z(0.4)), (0.0, 0.0, 0.0), None, 1.57, 2.0))
    f.update(0.012, snap, 0.004)
    np.testing.assert_allclose(ft_a.rate_sp, [0.0, 0.0, 4.0 * 2.0 * math.sin(0.05)], atol=1e-9)
    f.set_phase_setpoint(PhaseSetpoint(16, "CRUISE", (0.5, -0.5, 0.5, -0.5), None, None, 1.57, None, 1.57, 0.0))
    assert f.update(0.016, snap, 0.004)[0] == 0.7 and cruises == [(0.0, 2.0)] and f.mode == "CRUISE"
    f.set_phase_setpoint(PhaseSetpoint(20, "ABORT", tuple(q), (0.0, 0.0, 0.0), 0.0, 1.57, 2.0))  # LEVEL
    assert f.update(0.02, snap, 0.004)[0] == 0.5 and ft_a.rate_sp is None
    f.set_phase_setpoint(PhaseSetpoint(24, "ABORT", None, None, 33.0, 0.26, 2.0))  # RESPIN
    assert f.update(0.024, snap, 0.004)[0] == 0.3
    assert [w for _, w in f.handovers] == ["ft_a", "cruise", "ft_a", "hover"]


def test_controller_config_builds_the_follower_and_rejects_a_foreign_one():
    ctrl = build_controller(ControllerNodeConfig(vehicle="mini", scenario="ft_a", follow_sequencer=True))
    assert isinstance(ctrl, PhaseFollower) and ctrl.mode == "HOVER"
    with pytest.raises(ValueError, match="set_phase_setpoint"):
        build_controller(ControllerNodeConfig(controller="controllers_for_tests:hover_then_abort",
                                              follow_sequencer=True))


# -- the node with stubs, in one executor -------------------------------------------------------

class Bench:
    """A stub simulator (tick, gyro, pose) and a listener (setpoint, mode, diagnostics)."""

    def __init__(self, ctx, seq_node):
        self.node = rclpy.create_node("seq_bench", context=ctx)
        self.seq = seq_node
        pub = self.node.create_publisher
        self.pubs = {t: pub(convert.topic_class(t), t, qos.publisher_qos(t))
                     for t in (names.TOPIC_IMU, names.TOPIC_MOCAP_POSE, topics_ext.TOPIC_SIM_TICK,
                               topics_ext.TOPIC_TRANSITION_REQUEST)}
        self.setpoints, self.modes, self.diagnostics = [], [], []
        sub = self.node.create_subscription
        sub(convert.topic_class(topics_ext.TOPIC_SEQUENCER_SETPOINT), topics_ext.TOPIC_SEQUENCER_SETPOINT,
            lambda m: self.setpoints.append(convert.phase_setpoint_from_msg(m)), qos.COMMAND)
        sub(convert.topic_class(names.TOPIC_MODE), names.TOPIC_MODE, lambda m: self.modes.append(m.data), qos.LATCHED)
        sub(convert.topic_class(topics_ext.TOPIC_DIAGNOSTICS), topics_ext.TOPIC_DIAGNOSTICS,
            lambda m: self.diagnostics.extend(convert.diagnostics_from_msg(m)), qos.DIAGNOSTICS)
        self.ex = EventsExecutor(context=ctx)
        self.ex.add_node(self.node)
        self.ex.add_node(seq_node)
        deadline = time.monotonic() + 20.0
        while not (all(p.get_subscription_count() >= 1 for p in self.pubs.values()) and self.modes
                   and self.seq._pubs[topics_ext.TOPIC_SEQUENCER_SETPOINT].get_subscription_count() >= 1):
            assert time.monotonic() < deadline, "the bench and the sequencer did not match"
            self.ex.spin_once(timeout_sec=0.05)

    def spin_until(self, cond, what, timeout_s=10.0):
        deadline = time.monotonic() + timeout_s
        while not cond():
            assert time.monotonic() < deadline, what
            self.ex.spin_once(timeout_sec=0.01)

    def request(self):
        self.pubs[topics_ext.TOPIC_TRANSITION_REQUEST].publish(convert.topic_class(topics_ext.TOPIC_TRANSITION_REQUEST)())
        n = len(self.seq.loop.requests)
        self.spin_until(lambda: len(self.seq.loop.requests) > n, "the request did not reach the sequencer")
        return self.seq.loop.requests[-1]

    def step(self, t_ns, q, gyro, z=2.0):
        """Gyro and pose at ``t_ns``, then the tick naming them; wait for the setpoint."""
        imu, pose = _snap(t_ns, q, gyro, z)
        self.pubs[names.TOPIC_IMU].publish(convert.to_msg(imu))
        self.pubs[names.TOPIC_MOCAP_POSE].publish(convert.to_msg(pose))
        self.pubs[topics_ext.TOPIC_SIM_TICK].publish(convert.to_msg(SimTick(t_ns, t_ns, -1, t_ns, True)))
        self.spin_until(lambda: self.setpoints and self.setpoints[-1].stamp_ns >= t_ns, f"no setpoint for {t_ns}")
        return self.setpoints[-1]

    def close(self):
        self.ex.shutdown()  # else the executor keeps the nodes' DDS endpoints (the latched mode) alive
        self.node.destroy_node()
        self.seq.destroy_node()


def test_sequencer_node_runs_the_phases_and_publishes_their_setpoints(ctx, mini):
    """Synthetic hover, stop, tilt: HOVER -> FT_A (after 5 s) -> FT_B -> ABORT, on every topic."""
    target = 1.0
    seq = SequencerNode(SequencerNodeConfig(target_heading_rad=target, sensor_qos="reliable"), context=ctx)
    bench = Bench(ctx, seq)
    try:
        assert bench.request().accepted
        psi = 0.4  # ENU yaw of body x: paper heading -0.4
        q_up = tuple(quat_about_z(psi))
        dt_ns, k, phases = 20_000_000, 0, {}
        while k * dt_ns < 6_000_000_000 and "FT_A" not in phases:
            sp = bench.step(k * dt_ns, q_up, (0.0, 0.0, 33.0))
            phases.setdefault(sp.phase, sp)
            k += 1
        ft_a = phases["FT_A"]
        assert 5.0 - 1e-9 <= ft_a.stamp_ns * 1e-9 <= 5.04  # Sec. 3.4.2: 5 s of hover first
        np.testing.assert_allclose(ft_a.attitude_wxyz, q_up, atol=1e-9)  # the nearest upright
        assert ft_a.yaw_rate_rad_s == 0.0 and ft_a.altitude_m == 2.0
        assert ft_a.wing_angle_rad == mini.actuators.cruise_wing_angle_rad
        while "FT_B" not in phases:  # stopped and upright: FT_B after settle_s
            sp = bench.step(k * dt_ns, q_up, (0.0, 0.0, 0.0))
            phases.setdefault(sp.phase, sp)
            k += 1
        ft_b = phases["FT_B"]
        yaw_init = wrap_pi(-psi - target)
        assert seq.loop.sequencer.status.yaw_init_rad == pytest.approx(yaw_init)
        table = FtTable.load(default_table_path("mini"), mini)
        np.testing.assert_allclose(ft_b.body_rate_rad_s, table.rates(0.0, yaw_init), atol=1e-6)
        sp = bench.step(k * dt_ns, tuple(quat_about_z(psi + 0.8)), (0.0, 0.0, 0.0))  # far off the reference
        assert sp.phase == "ABORT" and sp.attitude_wxyz is not None  # LEVEL: not spinning
        bench.spin_until(lambda: bench.modes[-1:] == ["ABORT"], "no ABORT on /thor/mode")
        assert bench.modes == ["HOVER", "FT_A", "FT_B", "ABORT"]
        assert [m for _, m in seq.mode_log] == ["HOVER", "FT_A", "FT_B", "ABORT"]
        assert seq.mode_log[1][0] == ft_a.stamp_ns and seq.mode_log[2][0] == ft_b.stamp_ns
        stamps = [s.stamp_ns for s in bench.setpoints]
        assert stamps == [i * dt_ns for i in range(k + 1)]  # one setpoint per tick, stamped with it
        bench.spin_until(lambda: len(bench.diagnostics) >= 6, "no diagnostics at 1 Hz of sim time")
        assert {d.name for d in bench.diagnostics} == {topics_ext.NODE_SEQUENCER}
        assert [dict(d.values)["phase"] for d in bench.diagnostics[:6]] == ["HOVER"] * 5 + ["FT_A"]
        assert dict(bench.diagnostics[0].values)["table"] == "ok"
        summary = seq.summary()
        assert [m for _, m in summary["history"]] == ["FT_A", "FT_B", "ABORT"]
        assert summary["abort_reason"] == "attitude_error"
    finally:
        bench.close()


def test_a_stale_table_refuses_the_transition_and_the_craft_stays_in_hover(ctx, tmp_path, mini):
    src = default_table_path("mini")
    stale = tmp_path / src.name
    shutil.copy(src, stale)
    meta = json.loads(src.with_suffix(".json").read_text())
    meta["vehicle_digest"] = "0" * 16  # built for other parameters
    stale.with_suffix(".json").write_text(json.dumps(meta))
    seq = SequencerNode(SequencerNodeConfig(table=str(stale), sensor_qos="reliable"), context=ctx)
    bench = Bench(ctx, seq)
    from std_srvs.srv import Trigger

    client = bench.node.create_client(Trigger, topics_ext.SERVICE_REQUEST_TRANSITION)
    try:
        bench.spin_until(client.service_is_ready, "no transition service")
        future = client.call_async(Trigger.Request())
        bench.spin_until(future.done, "the service did not answer")
        assert future.result().success is False and "stale" in future.result().message
        assert bench.request().accepted is False  # the topic too
        dt_ns = 50_000_000
        for k in range(121):  # 6 s of fresh hover
            sp = bench.step(k * dt_ns, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 33.0))
            assert sp.phase == "HOVER" and sp.wing_angle_rad == mini.actuators.hover_wing_angle_rad
            assert sp.yaw_rate_rad_s == mini.control.omega_z_target_rad_s
        assert bench.modes == ["HOVER"] and seq.mode_log == [(0, "HOVER")] and seq.summary()["mode"] == "HOVER"
        assert [r["source"] for r in seq.summary()["requests"]] == ["service", "topic"]
    finally:
        bench.close()


def test_the_sequencer_node_drops_malformed_raw_messages_and_goes_on(ctx):
    """Its sensors and tick come raw: a payload that does not decode is counted and logged, and
    the next good tick is computed."""
    seq = SequencerNode(SequencerNodeConfig(sensor_qos="reliable"), context=ctx)
    try:
        tick = seq._raw_handler(topics_ext.TOPIC_SIM_TICK, seq._on_tick)
        imu = seq._raw_handler(names.TOPIC_IMU, seq.loop.on_imu)
        tick(b"\x00\x01\x00\x00garbage")
        imu(b"\x00\x01")
        assert seq.summary()["bad_messages"] == {topics_ext.TOPIC_SIM_TICK: 1, names.TOPIC_IMU: 1}
        published = seq.published.get(topics_ext.TOPIC_SEQUENCER_SETPOINT, 0)
        tick(convert.to_wire(SimTick(4_000_000, -1, -1, -1, True)))  # names no samples: computed at once
        assert seq.published[topics_ext.TOPIC_SEQUENCER_SETPOINT] == published + 1
    finally:
        seq.destroy_node()


# -- the current controllers against a yawing FT-b (headless: the graph equals it in lockstep) --

def _fly_headless(mini, tmp_path, target, duration_s, extra_physics=(), **sequencer_params):
    sc = find_scenario("ft_a")
    x0, _ = scenario_start(mini, sc, ModelOptions())
    seq = build_sequencer(SequencerNodeConfig(target_heading_rad=target, **sequencer_params), mini)
    follower = PhaseFollower.build(mini, ModelOptions(), x0)

    class SequencerThenFollower:  # what the two nodes do per lockstep tick, in one object
        @property
        def mode(self):
            return seq.phase.value

        def update(self, t, sensors, dt_s):
            sp = seq.update(measurement_from_snapshot(t, sensors))
            follower.set_phase_setpoint(phase_setpoint(int(round(t * 1e9)), sp))
            return follower.update(t, sensors, dt_s)

    seq.request_transition()
    run_scenario(mini, sc, seed=5, out=tmp_path / "headless.mcap", duration_s=duration_s,
                 controller=SequencerThenFollower(), extra_physics=extra_physics)
    return seq, read_recording(tmp_path / "headless.mcap")


def test_the_node_followers_fly_a_yawing_ft_b_to_cruise(mini, tmp_path):
    """Target north from where FT-a stops (yaw_init ~ -1.48 rad: FT-b pitches and yaws).

    The controller node's FT_B follower is thor_control's FtBRateFollower, the one the
    headless transition flight uses: the sequencer goes on to CRUISE.
    """
    seq, r = _fly_headless(mini, tmp_path, 0.0, 9.0)
    st = seq.status
    assert r.mode.mode == ["HOVER", "FT_A", "FT_B", "CRUISE"]
    assert abs(st.yaw_init_rad) > 1.2
    assert 0.9 < r.mode.t[3] - r.mode.t[2] < 2.0  # FT-b lasts about t_f


def test_a_transition_from_near_pi_reaches_cruise(mini, tmp_path):
    """Target east: yaw_init ~ -3.05 rad, the hardest case (FT-b turns the craft almost pi;
    docs/transition.md: the campaign's failures were all near pi before the FT-b allocation
    followed the throttle). The node followers fly it to CRUISE within the altitude bound."""
    seq, r = _fly_headless(mini, tmp_path, math.pi / 2, 9.0)
    st = seq.status
    assert abs(st.yaw_init_rad) > 2.5
    assert r.mode.mode == ["HOVER", "FT_A", "FT_B", "CRUISE"], st.abort_reason


def test_a_downdraft_in_ft_b_aborts_to_the_level_safe_stage(mini, tmp_path):
    """The same near-pi flight hit by a 4 N downdraft from just after FT-b starts (6.74 s): it
    sinks more than the 1 m bound, and the sequencer aborts (the spin has stopped) to its
    LEVEL safe stage instead of flying on."""
    seq, r = _fly_headless(mini, tmp_path, math.pi / 2, 9.0,
                           extra_physics=("plugins_for_tests:downdraft_from_6_8_s",))
    st = seq.status
    assert r.mode.mode == ["HOVER", "FT_A", "FT_B", "ABORT"]
    assert st.abort_reason.value == "altitude_loss"
    assert st.safe_stage == "LEVEL"


# -- the graph in separate processes, through the launcher --------------------------------------

DURATION_S = 8.3
# The heading FT-a stops at with seed 5 is paper -1.4831 rad (west): this target makes FT-b a
# pure pitch (yaw_init ~ 0), the case the current followers fly to CRUISE.
TARGET = -1.4831


@pytest.fixture(scope="module")
def sequenced_flight(tmp_path_factory):
    before = shm_files()
    out = tmp_path_factory.mktemp("seqgraph") / "flight"
    # A domain of its own: no endpoint of another test (in this process or lingering) joins the graph.
    domain = (int(os.environ.get("ROS_DOMAIN_ID", "0")) + 66) % 233
    proc = launch(out, "--vehicle", "mini", "--scenario", "ft_a", "--duration", DURATION_S, "--seed", 5,
                  "--domain-id", domain,
                  "--sequencer", "--target-heading", TARGET, "--request-transition-at", 0, "--timeout", 120)
    stdout, stderr = proc.communicate(timeout=180)
    cleanup_shm(before)
    assert proc.returncode == 0, stderr
    return out, summary_line(stdout, "thor-launch")


def test_launcher_flight_with_the_sequencer_node_records_hover_to_cruise(sequenced_flight, mini):
    out, summary = sequenced_flight
    nodes = summary["nodes"]
    assert summary["exit_codes"] == {topics_ext.NODE_RECORDER: 0, topics_ext.NODE_SIM: 0,
                                     topics_ext.NODE_SEQUENCER: 0, topics_ext.NODE_CONTROLLER: 0}
    sim, seq, ctl = (nodes[n] for n in (topics_ext.NODE_SIM, topics_ext.NODE_SEQUENCER, topics_ext.NODE_CONTROLLER))
    assert sim["command_timeouts"] == 0 and ctl["late_ticks"] == 0 and seq["late_ticks"] == 0
    r = read_recording(out)
    assert r.mode.mode == ["HOVER", "FT_A", "FT_B", "CRUISE"]
    assert r.mode.t[0] == 0.0 and r.mode.t[1] == pytest.approx(5.004, abs=1e-6)  # 5 s of hover from t = 0.004
    assert abs(seq["yaw_init_rad"]) < 0.05 and seq["requests"][0]["accepted"]
    # one setpoint per tick; its phase changes exactly where /thor/mode does
    sps = [convert.phase_setpoint_from_msg(_decode(payload))
           for topic, _ty, _log, payload in iter_raw(out, topics=[topics_ext.TOPIC_SEQUENCER_SETPOINT])]
    ticks = round(DURATION_S * 250)
    assert len(sps) == ticks == ctl["computed"] == r.topics[names.TOPIC_ACTUATORS][1]
    changes = [(s.stamp_ns * 1e-9, s.phase) for i, s in enumerate(sps) if i == 0 or sps[i - 1].phase != s.phase]
    assert [p for _, p in changes] == r.mode.mode
    np.testing.assert_allclose([t for t, _ in changes], r.mode.t, atol=1e-9)
    # every message the nodes published is in the bag
    published = {}
    for node in (sim, seq, ctl):
        for topic, n in node["published"].items():
            published[topic] = published.get(topic, 0) + n
    assert {t: n for t, (_ty, n) in r.topics.items()} == published
    # in cruise the wings are at the cruise angle and the craft flies along the target heading
    after = r.actuators.t > r.mode.t[3] + 0.2
    assert np.allclose(r.actuators.positions[after, 4:6], mini.actuators.cruise_wing_angle_rad)
    p = r.pose.position
    d = p[-1, :2] - p[np.searchsorted(r.pose.t, r.mode.t[3]), :2]
    assert d @ np.array([math.sin(TARGET), math.cos(TARGET)]) > 2.0  # paper heading -> ENU (east, north)
    print(f"sequenced lockstep flight {DURATION_S} s: sim-time factor {sim['sim_time_factor']:.2f}, "
          f"launcher wall {summary['wall_time_s']:.1f} s, modes {list(zip(np.round(r.mode.t, 3), r.mode.mode))}")


def _decode(payload):
    from rclpy.serialization import deserialize_message

    return deserialize_message(bytes(payload), convert.topic_class(topics_ext.TOPIC_SEQUENCER_SETPOINT))


def test_sequencer_node_listens_to_the_tick_only_once_its_writers_are_matched(tmp_path):
    """min_subscribers: the setpoint (controller + recorders) and diagnostics writers are
    matched before the node takes ticks, so its first setpoints are recorded."""

    from thor_msgs_py.record import RecorderConfig, RecorderNode

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    ex = EventsExecutor(context=ctx)
    seq = SequencerNode(SequencerNodeConfig(min_subscribers=1), context=ctx)
    nodes = [seq]
    try:
        ex.add_node(seq)
        spin(ex, 1.0)
        assert seq._tick_sub is None  # nobody reads its setpoint yet
        ctl = rclpy.create_node("stand_in_controller", context=ctx)
        nodes.append(ctl)
        ctl.create_subscription(convert.topic_class(topics_ext.TOPIC_SEQUENCER_SETPOINT),
                                topics_ext.TOPIC_SEQUENCER_SETPOINT, lambda _m: None, qos.COMMAND)
        ex.add_node(ctl)
        spin(ex, 1.0)
        assert seq._tick_sub is None  # the controller alone: the recorder is still missing
        rec = RecorderNode(RecorderConfig(out=str(tmp_path / "rec"), drain_s=0.2), context=ctx)
        nodes.append(rec)
        ex.add_node(rec)
        assert spin(ex, 10, until=lambda: seq._tick_sub is not None, each=rec.discover)
        rec.sink.close()
    finally:
        for n in nodes:
            n.destroy_node()
        ex.shutdown()
        rclpy.shutdown(context=ctx)
