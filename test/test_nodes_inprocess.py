"""Node logic with several nodes in one executor, in this process (no launcher)."""
from __future__ import annotations

import subprocess
import sys
import time
from collections import defaultdict

import numpy as np
import pytest

import thor_msgs_py.env  # noqa: F401  (before rclpy)
import rclpy
from rclpy.experimental import EventsExecutor

from graph_helpers import env as child_env, spin
from thor_control.controller_node import (
    ControlLoop, ControllerNode, ControllerNodeConfig, build_controller, load_factory,
)
from thor_dynamics.scenarios import OmegaLockController, SCENARIOS, run_scenario
from thor_dynamics import sim_node as sim_node_module
from thor_dynamics.sim_node import (
    LOST_AFTER, LagMeter, SimNode, SimNodeConfig, run_flight, run_realtime, wait_for_first_command, wait_for_graph,
)
from thor_msgs_py import convert, names, topics_ext
from thor_msgs_py.convert import SimTick
from thor_msgs_py.record import RecorderConfig, RecorderNode, drain, payload_stamp_ns, topic_matches
from thor_msgs_py.recording import iter_raw, read_recording
from thor_msgs_py.ros_params import ParameterError
from thor_msgs_py.samples import ImuSample, MagSample, PoseSample

# The project topics (tick, setpoint, diagnostics) have no decoder in read_recording.
pytestmark = pytest.mark.filterwarnings("ignore:.*no decoder for it")


def _fly(ctx, out, sim_cfg, ctl_cfg=ControllerNodeConfig(sensor_qos="reliable"), record=True):
    """Sim + controller (+ recorder) in one EventsExecutor until the sim's duration."""
    ex = EventsExecutor(context=ctx)
    nodes = []
    rec = None
    if record:
        rec = RecorderNode(RecorderConfig(out=str(out), drain_s=0.5), context=ctx)
        nodes.append(rec)
    sim = SimNode(sim_cfg, context=ctx)
    nodes.append(sim)
    ctl = ControllerNode(ctl_cfg, context=ctx) if ctl_cfg is not None else None
    if ctl is not None:
        nodes.append(ctl)
    for n in nodes:
        ex.add_node(n)
    try:
        assert wait_for_graph(sim, ex, lambda: False), "graph did not come up"
        if not sim.lockstep:
            assert wait_for_first_command(sim, ex, lambda: False), "the controller did not answer"
        try:
            run_flight(sim, ex, lambda: False)
        finally:
            if rec is not None:
                drain(rec, ex)
                rec.sink.close()
        return sim, ctl, rec
    finally:
        for n in nodes:
            n.destroy_node()
        ex.shutdown()  # release the DDS endpoints (a latched /thor/mode would outlive the test)


def test_lockstep_graph_reproduces_the_headless_scenario(ctx, tmp_path, spartan):
    """Same seed, same loop: the node graph's recording equals run_scenario's, value by value."""
    sim, ctl, rec = _fly(ctx, tmp_path / "graph", SimNodeConfig(duration_s=1.0, seed=7))
    run_scenario(spartan, "hover", seed=7, out=tmp_path / "headless", duration_s=1.0)
    g = read_recording(tmp_path / "graph")
    h = read_recording(tmp_path / "headless")
    assert sim.timeouts == 0 and ctl.loop.late_ticks == 0
    assert len(g.imu.t) == 500 and len(g.actuators.t) == 250
    for a, b in ((g.imu.stamp_ns, h.imu.stamp_ns), (g.imu.gyro, h.imu.gyro),
                 (g.imu.specific_force, h.imu.specific_force), (g.mag.field, h.mag.field),
                 (g.pose.position, h.pose.position), (g.pose.quaternion, h.pose.quaternion),
                 (g.actuators.stamp_ns, h.actuators.stamp_ns), (g.actuators.positions, h.actuators.positions),
                 (g.ground_truth.position, h.ground_truth.position)):
        np.testing.assert_array_equal(a, b)
    assert g.mode.mode == ["HOVER"] and g.mode.stamp_ns[0] == 0
    # the omega lock drove the throttle up from zero
    assert g.actuators.positions[-1, 0] > 0.1


def _payloads(path):
    out = defaultdict(list)
    for topic, _type, _log, payload in iter_raw(path):
        out[topic].append(bytes(payload))
    return out


def test_same_seed_gives_the_same_payloads_and_another_seed_does_not(ctx, tmp_path):
    cfg = SimNodeConfig(duration_s=0.4, seed=3)
    _fly(ctx, tmp_path / "a", cfg)
    _fly(ctx, tmp_path / "b", cfg)
    _fly(ctx, tmp_path / "c", SimNodeConfig(duration_s=0.4, seed=4))
    a, b, c = (_payloads(tmp_path / x) for x in "abc")
    assert set(a) == set(b) and len(a[names.TOPIC_IMU]) == 200
    for topic in a:
        assert a[topic] == b[topic], topic
    assert a[names.TOPIC_IMU] != c[names.TOPIC_IMU]


def test_a_silent_controller_is_lost_after_three_timeouts_and_the_failsafe_ends_the_flight(ctx, tmp_path):
    """A node that offers /thor/actuators but never answers: LOST_AFTER timeouts, then the
    fail-safe (motors cut, no waiting) for failsafe_s of sim time, then the flight ends."""
    mute = rclpy.create_node("mute", context=ctx)
    mute.create_publisher(convert.topic_class(names.TOPIC_ACTUATORS), names.TOPIC_ACTUATORS, 10)
    for topic in (topics_ext.TOPIC_SIM_TICK, names.TOPIC_IMU, names.TOPIC_MAG, names.TOPIC_MOCAP_POSE):
        mute.create_subscription(convert.topic_class(topic), topic, lambda m: None, 10)
    ex = EventsExecutor(context=ctx)
    sim = SimNode(SimNodeConfig(duration_s=2.0, command_timeout_s=0.05, min_subscribers=0, failsafe_s=0.1),
                  context=ctx)
    ex.add_node(sim)
    ex.add_node(mute)
    try:
        assert wait_for_graph(sim, ex, lambda: False)
        t0 = time.monotonic()
        run_flight(sim, ex, lambda: False)
        wall = time.monotonic() - t0
    finally:
        sim.destroy_node()
        mute.destroy_node()
        ex.shutdown()
    assert sim.timeouts == LOST_AFTER == 3
    assert sim.lost_at_ns == 8_000_000  # the third tick unanswered (0, 4, 8 ms)
    assert sim.core.sim.t == pytest.approx(0.008 + 0.1)  # failsafe_s later, not the 2 s duration
    assert sim.failsafe_ticks == 24 and wall < 1.0
    assert np.all(sim.core.sim.applied[:4] == 0.0)  # motors cut, flaps 0
    s = sim.summary()
    assert s["controller_lost_at_s"] == pytest.approx(0.008) and "3 ticks in a row" in s["controller_lost_reason"]


class _Answering:
    """A stand-in controller: answers every tick with a fixed command, stamped with the tick,
    until ``until_ns`` (then it falls silent, as if killed)."""

    def __init__(self, ctx, flight_id="", until_ns=None, name="stand_in"):
        self.node = rclpy.create_node(name, context=ctx)
        self.codec = convert.CommandCodec(flight_id)
        self.until_ns = until_ns
        self.pub = self.node.create_publisher(convert.topic_class(names.TOPIC_ACTUATORS), names.TOPIC_ACTUATORS,
                                              convert_qos())
        for topic in (names.TOPIC_IMU, names.TOPIC_MAG, names.TOPIC_MOCAP_POSE):
            self.node.create_subscription(convert.topic_class(topic), topic, lambda m: None, 10)
        self.node.create_subscription(convert.topic_class(topics_ext.TOPIC_SIM_TICK), topics_ext.TOPIC_SIM_TICK,
                                      self._on_tick, 10, raw=True)
        self.answered = 0

    def _on_tick(self, payload):
        tick = convert.decode_tick(payload)
        if self.until_ns is not None and tick.stamp_ns > self.until_ns:
            return
        self.pub.publish(self.codec.encode(convert.ActuatorSample(tick.stamp_ns, (0.3, 0.3, 0.0, 0.0, 0.26, 0.26))))
        self.answered += 1


FAR_FUTURE_NS = (2**31 - 1) * 1_000_000_000  # the largest builtin_interfaces/Time


def convert_qos():
    from thor_msgs_py import qos

    return qos.COMMAND_PUB


def _stray_publisher(ctx, name="stray"):
    node = rclpy.create_node(name, context=ctx)
    return node, node.create_publisher(convert.topic_class(names.TOPIC_ACTUATORS), names.TOPIC_ACTUATORS,
                                       convert_qos())


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_a_future_stamped_or_foreign_command_is_rejected_counted_and_never_flown(ctx, mode):
    """One command stamped 2**31 - 1 s (the largest stamp) and one of another flight, injected at the start: every
    later valid command is flown, nothing times out, both are counted by reason."""
    stand_in = _Answering(ctx, flight_id="flightA")
    stray, pub = _stray_publisher(ctx)
    sim = SimNode(SimNodeConfig(duration_s=0.5, mode=mode, min_subscribers=0, flight_id="flightA",
                                command_timeout_s=0.5), context=ctx)
    ex = EventsExecutor(context=ctx)
    for n in (sim, stand_in.node, stray):
        ex.add_node(n)
    injected = []

    def inject():
        if not injected and sim.last_tick_ns >= 0:
            wild = (1.0, 1.0, 0.3, -0.3, 1.5, 1.5)
            pub.publish(convert.CommandCodec("flightA").encode(convert.ActuatorSample(FAR_FUTURE_NS, wild)))
            pub.publish(convert.CommandCodec("flightB").encode(convert.ActuatorSample(sim.last_tick_ns, wild)))
            injected.append(True)
    try:
        assert spin(ex, 10, until=lambda: pub.get_subscription_count() >= 1)
        assert wait_for_graph(sim, ex, lambda: False)
        if mode == "realtime":
            inject()
            assert wait_for_first_command(sim, ex, lambda: False)
        t0 = time.monotonic()

        def should_stop():
            inject()
            return False
        run_flight(sim, ex, should_stop)
        wall = time.monotonic() - t0
    finally:
        for n in (sim, stand_in.node, stray):
            n.destroy_node()
        ex.shutdown()
    s = sim.summary()
    print(f"{mode}: rejected {s['rejected_commands']}, accepted {s['commands_accepted']} for {s['ticks']} ticks, "
          f"timeouts {s['command_timeouts']}, {s['sim_time_s']:.1f} s of sim in {wall:.2f} s")
    assert s["rejected_commands"] == {"ahead": 1, "foreign": 1}, s
    assert s["command_timeouts"] == 0 and s["controller_lost_at_s"] is None
    assert s["commands_accepted"] >= (125 if mode == "lockstep" else 100)
    from thor_dynamics.simulator import CommandGuard

    # what the simulator last applied is the stand-in's command (through the guard), never the injected one
    own = CommandGuard.for_vehicle(sim.core.params).apply(np.array([0.3, 0.3, 0.0, 0.0, 0.26, 0.26]))
    assert sim.core.sim.applied.tolist() == own.tolist()
    assert sim.core.sim.guard.report()["clamped"].get("flap_port", 0) == 0  # the injected 0.3 rad flap never came
    assert wall < 5.0


def test_rejected_commands_do_not_reset_the_lost_controller_count(ctx):
    """A mute controller and a stranger spamming commands of another flight and stamped
    ahead: the controller is still lost after LOST_AFTER timeouts."""
    mute = _Answering(ctx, flight_id="flightA", until_ns=-1, name="mute")
    stray, pub = _stray_publisher(ctx)
    sim = SimNode(SimNodeConfig(duration_s=1.0, min_subscribers=0, flight_id="flightA", command_timeout_s=0.05,
                                failsafe_s=0.0), context=ctx)
    ex = EventsExecutor(context=ctx)
    for n in (sim, mute.node, stray):
        ex.add_node(n)
    stamp = [0]

    def spam():
        stamp[0] += 1
        pub.publish(convert.CommandCodec("flightA").encode(convert.ActuatorSample(sim.last_tick_ns + 10**10, (0.5,) * 6)))
        pub.publish(convert.CommandCodec("intruder").encode(convert.ActuatorSample(max(sim.last_tick_ns, 0), (0.5,) * 6)))
    stray.create_timer(0.01, spam)
    try:
        assert wait_for_graph(sim, ex, lambda: False)
        run_flight(sim, ex, lambda: False)
    finally:
        for n in (sim, mute.node, stray):
            n.destroy_node()
        ex.shutdown()
    s = sim.summary()
    print(f"mute controller beside a stranger: rejected {s['rejected_commands']}, timeouts {s['command_timeouts']}, "
          f"lost at {s['controller_lost_at_s']:.3f} s")
    assert s["rejected_commands"]["ahead"] >= 3 and s["rejected_commands"]["foreign"] >= 3
    assert s["command_timeouts"] == LOST_AFTER and s["controller_lost_at_s"] == pytest.approx(0.008)
    assert s["commands_accepted"] == 0 and sim.core.sim.t == pytest.approx(0.012)  # failsafe_s = 0: that step


def test_realtime_waits_for_the_controller_and_supervises_it(ctx):
    """Realtime: no start before a controller listens and answers the first tick; a
    controller that falls silent at 0.3 s is lost controller_lost_s later, the fail-safe cuts
    the motors and the flight ends failsafe_s after."""
    sim = SimNode(SimNodeConfig(duration_s=5.0, mode="realtime", min_subscribers=0, controller_lost_s=0.1,
                                failsafe_s=0.2), context=ctx)
    ex = EventsExecutor(context=ctx)
    ex.add_node(sim)
    nodes = [sim]
    try:
        assert not spin(ex, 1.0, until=sim.graph_ready)  # nobody answers: no start
        stand_in = _Answering(ctx, until_ns=300_000_000)
        nodes.append(stand_in.node)
        ex.add_node(stand_in.node)
        assert wait_for_graph(sim, ex, lambda: False)
        assert sim.core.sim.step_index == 0
        assert wait_for_first_command(sim, ex, lambda: False)
        assert sim.first_command_wait_s is not None and sim.first_command_wait_s < 5.0
        run_flight(sim, ex, lambda: False)
    finally:
        for n in nodes:
            n.destroy_node()
        ex.shutdown()
    s = sim.summary()
    lost = s["controller_lost_at_s"]
    assert lost is not None and 0.4 <= lost <= 0.45, s  # newest command at <= 0.3 s, lost 0.1 s later
    assert sim.core.sim.t == pytest.approx(lost + 0.2, abs=0.005)
    assert sim.core.sim.applied[:2].tolist() == [0.0, 0.0]
    assert "0.1 s of sim time" in s["controller_lost_reason"]


def test_realtime_mode_publishes_at_the_sensor_rates(ctx, tmp_path):
    sim, ctl, _ = _fly(ctx, None, SimNodeConfig(duration_s=0.4, mode="realtime", min_subscribers=0),
                       ControllerNodeConfig(), record=False)
    s = sim.summary()
    assert s["ticks"] == 100 and s["published"][names.TOPIC_IMU] == 200
    assert s["published"][names.TOPIC_MAG] == 40 and s["published"][names.TOPIC_CLOCK] == 101
    assert ctl.loop.computed >= 50  # realtime: computed on arrival, not waited for
    print(f"realtime 0.4 s: flight wall {s['flight_wall_s']:.3f} s, late steps {s['late_steps']}, "
          f"commands computed {ctl.loop.computed}")



def test_sim_lag_meter_counts_a_stall_once_and_each_step_it_makes_late():
    m = LagMeter(0.004)
    lags = [0.0, 0.001, 0.0092, 0.0084, 0.005, 0.0041, 0.004, 0.0, 0.006, 0.0]
    late = [m.observe(x, 0.001 * i) for i, x in enumerate(lags)]
    assert late == [False, False, True, True, True, True, False, False, True, False]  # 4 ms itself is on time
    assert (m.late_steps, m.late_episodes) == (5, 2) and m.max_lag_s == 0.0092
    # each stall: the sim time its first late step was due, its largest lag
    assert m.stalls == [{"at_s": 0.002, "max_lag_ms": 9.2}, {"at_s": 0.008, "max_lag_ms": 6.0}]


class _FakeClock:
    """time.monotonic of a realtime loop whose waits end exactly at their timeout, whose steps
    cost ``step_s``, and which stalls ``stall_s`` once, in the step after ``stall_at_step``."""

    def __init__(self, node, step_s=0.0002, stall_s=0.010, stall_at_step=50):
        self.now, self.node, self.step_s, self.stall_s, self.stall_at = 100.0, node, step_s, stall_s, stall_at_step

    def monotonic(self):
        return self.now

    def spin_once(self, timeout_sec=None):
        if timeout_sec:  # the loop waits for the next deadline
            self.now += timeout_sec
            return
        self.now += self.step_s  # a step: spin_once(0) then the physics
        if self.node.core.sim.step_index == self.stall_at:
            self.now += self.stall_s


def test_sim_realtime_steps_against_absolute_deadlines_so_a_stall_does_not_drift(ctx, monkeypatch):
    sim = SimNode(SimNodeConfig(duration_s=0.2, mode="realtime", min_subscribers=0), context=ctx)
    try:
        clock = _FakeClock(sim)
        monkeypatch.setattr(sim_node_module, "time", clock)
        asked, asked_priority = [], []
        monkeypatch.setattr(sim_node_module, "request_wakeup_slice", lambda s: asked.append(s) or s)
        # a process that may not set SCHED_FIFO: the fair scheduler with the short slice
        monkeypatch.setattr(sim_node_module, "request_realtime_priority", lambda p: asked_priority.append(p) and None)
        t0 = clock.now
        run_realtime(sim, clock, lambda: False)
    finally:
        sim.destroy_node()
    s = sim.summary()
    assert s["sim_time_s"] == pytest.approx(0.2) and asked == [sim_node_module.REALTIME_SLICE_S]
    # 10 ms behind after the stall, 0.8 ms caught up per step: 9.2, 8.4, ..., 4.4 ms: 7 late
    # steps, one stall; then on time again
    assert (s["late_steps"], s["late_episodes"]) == (7, 1), s
    assert s["max_lag_ms"] == pytest.approx(9.2, abs=1e-6)
    # the last step started at its deadline t0 + 199 ms: the stall was not added to sim time's
    # schedule (relative sleeps would end 10 ms later)
    assert clock.now - t0 == pytest.approx(0.1992, abs=1e-9)
    assert s["wakeup_slice_ms"] == pytest.approx(1e3 * sim_node_module.REALTIME_SLICE_S)
    assert asked_priority == [sim_node_module.REALTIME_PRIORITY] and s["realtime_priority"] is None
    # where the stall went: the fake clock spends it (and the step's 0.2 ms) in spin_once(0) of step 50
    top = s["slowest_parts"][0]
    assert top["part"] == "spin_once(0)" and top["ms"] == pytest.approx(10.2, abs=0.01), s["slowest_parts"]
    assert top["at_s"] == pytest.approx(0.050, abs=1e-6) and len(s["slowest_parts"]) == 1


def test_the_slowest_parts_keep_the_longest_only():
    from thor_msgs_py.jitter import SlowParts

    sp = SlowParts(floor_s=0.001, keep=3)
    for i, (part, sec) in enumerate([("a", 0.0005), ("b", 0.004), ("c", 0.002), ("d", 0.009), ("e", 0.003),
                                     ("f", 0.0011)]):
        sp.add(part, sec, 0.1 * i)
    assert [(p["part"], p["ms"]) for p in sp.top()] == [("d", 9.0), ("b", 4.0), ("e", 3.0)]


@pytest.mark.parametrize("stall_s, left", [(0.010, False), (0.700, True)])
def test_sim_realtime_steps_in_sched_fifo_and_leaves_it_when_it_falls_far_behind(ctx, monkeypatch, stall_s, left):
    sim = SimNode(SimNodeConfig(duration_s=0.2, mode="realtime", min_subscribers=0, realtime_priority=7),
                  context=ctx)
    try:
        clock = _FakeClock(sim)
        clock.stall_s = stall_s
        monkeypatch.setattr(sim_node_module, "time", clock)
        calls = []
        monkeypatch.setattr(sim_node_module, "request_realtime_priority", lambda p: calls.append(("fifo", p)) or p)
        monkeypatch.setattr(sim_node_module, "leave_realtime_priority", lambda: calls.append(("leave", clock.now)))
        monkeypatch.setattr(sim_node_module, "request_wakeup_slice", lambda sl: calls.append(("slice", sl)) or sl)
        t0 = clock.now
        run_realtime(sim, clock, lambda: False)
    finally:
        sim.destroy_node()
    s = sim.summary()
    assert s["sim_time_s"] == pytest.approx(0.2) and s["realtime_priority"] == 7
    assert [c[0] for c in calls] == (["fifo", "leave", "slice"] if left else ["fifo", "leave"]), calls
    if left:
        # 0.7 s behind after the stall at step 50: it leaves SCHED_FIFO at once, mid-flight, and only once
        assert s["realtime_left_at_s"] == pytest.approx(0.05, abs=0.002)
        assert s["wakeup_slice_ms"] == pytest.approx(1e3 * sim_node_module.REALTIME_SLICE_S)
    else:
        # a 10 ms stall is not a runaway: the policy is left when the flight ends, no slice asked
        assert s["realtime_left_at_s"] is None and s["wakeup_slice_ms"] is None
        assert calls[-1][1] - t0 >= 0.199

# -- the controller loop (pure) ------------------------------------------------------------

def _imu(t_ns):
    return ImuSample(t_ns, (0, 0, 30.0), (0, 0, 9.8))


def test_control_loop_waits_for_the_samples_the_tick_names(spartan):
    loop = ControlLoop(OmegaLockController(spartan, SCENARIOS["hover"].schedule), 0.004)
    loop.on_tick(SimTick(4_000_000, 2_000_000, 0, 0, True), now_s=0.0)
    loop.on_imu(_imu(0))
    loop.on_mag(MagSample(0, (1e-5, 0, 0)))
    loop.on_pose(PoseSample(0, (0, 0, 0), (1, 0, 0, 0)))
    assert not loop.ready(0.01, wait_s=0.5)  # IMU of 2 ms still missing
    loop.on_imu(_imu(2_000_000))
    assert loop.ready(0.01, wait_s=0.5)
    cmd, changed = loop.compute()
    assert cmd.stamp_ns == 4_000_000 and not changed and loop.pending is None
    assert 0.0 < cmd.positions[0] <= 1.0  # 30 rad/s below the 31 rad/s target: throttle up
    # a tick whose samples never come is computed after the wait, and counted
    loop.on_tick(SimTick(8_000_000, 6_000_000, 0, 0, True), now_s=1.0)
    assert not loop.ready(1.1, wait_s=0.5) and loop.ready(1.6, wait_s=0.5)
    assert loop.late_ticks == 1
    # realtime ticks do not wait; dt comes from the stamps
    loop.compute()
    loop.on_tick(SimTick(12_000_000, 6_000_000, 0, 0, False), now_s=2.0)
    assert loop.ready(2.0, wait_s=0.5)


def test_control_loop_counts_a_skipped_tick(spartan):
    loop = ControlLoop(OmegaLockController(spartan, SCENARIOS["hover"].schedule), 0.004)
    loop.on_tick(SimTick(0, lockstep=True), 0.0)
    loop.on_tick(SimTick(4_000_000, lockstep=True), 0.0)
    assert loop.skipped_ticks == 1 and loop.pending.stamp_ns == 4_000_000


def test_controller_factory_by_import_path(spartan):
    ctrl = build_controller(ControllerNodeConfig(controller="controllers_for_tests:hover_then_abort"))
    assert ctrl.mode == "HOVER"
    with pytest.raises(ValueError, match="package.module:factory"):
        load_factory("no_colon")
    with pytest.raises(ValueError, match="cannot import"):
        load_factory("no_such_module_xyz:f")
    with pytest.raises(ValueError, match="has no attribute"):
        load_factory("controllers_for_tests:nope")
    with pytest.raises(ValueError, match="Controller protocol"):
        build_controller(ControllerNodeConfig(controller="controllers_for_tests:not_a_controller"))


# -- parameters ----------------------------------------------------------------------------

def test_params_file_in_ros_parameters_form_configures_the_sim(tmp_path):
    f = tmp_path / "sim_node.yaml"
    f.write_text("thor_sim:\n  ros__parameters:\n    vehicle: mini\n    seed: 11\n    mode: realtime\n"
                 "    duration_s: 2.5\n    control_rate_hz: 200.0\n"
                 "    extra_physics: ['plugins_for_tests:constant_lift']\n    disable: ['disc_drag']\n")
    context = rclpy.Context()
    rclpy.init(args=["x", "--ros-args", "--params-file", str(f)], context=context)
    try:
        node = SimNode(context=context)
        cfg = node.cfg
        desc = node.describe_parameter("control_rate_hz")
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    assert (cfg.vehicle, cfg.seed, cfg.mode, cfg.duration_s) == ("mini", 11, "realtime", 2.5)
    assert cfg.extra_physics == ("plugins_for_tests:constant_lift",) and cfg.disable == ("disc_drag",)
    assert cfg.model_options().disc_drag is False
    assert desc.read_only and desc.floating_point_range[0].to_value == 1000.0 and "Hz" in desc.description


@pytest.mark.parametrize("arg, word", [("mode:=bogus", "mode"), ("extra_physics:=['nomod_xyz:f']", "nomod_xyz")])
def test_sim_node_cli_rejects_bad_parameters_in_one_line(arg, word):
    proc = subprocess.run([sys.executable, "-m", "thor_dynamics.sim_node", "--ros-args", "-p", arg],
                          capture_output=True, text=True, timeout=60, env=child_env())
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and word in lines[0] and "Traceback" not in proc.stderr


@pytest.mark.parametrize("arg, error, word", [("control_rate_hz:=5000.0", ParameterError, "control_rate_hz"),
                                              ("seed:=-3", ParameterError, "seed"),
                                              ("vehicle:=/no/such.yaml", Exception, "no/such")])
def test_sim_node_rejects_out_of_range_parameters(arg, error, word):
    context = rclpy.Context()
    rclpy.init(args=["x", "--ros-args", "-p", arg], context=context)
    try:
        with pytest.raises(error, match=word):
            SimNode(context=context)
    finally:
        rclpy.shutdown(context=context)


def test_sim_config_checks_ranges():
    with pytest.raises(ParameterError, match="seed"):
        SimNodeConfig(seed=-1)
    with pytest.raises(ParameterError, match="out"):
        RecorderConfig(out="")


def test_recorder_topic_patterns_and_stamps():
    pats = ("/thor/**", "/clock")
    assert topic_matches("/thor/imu", pats) and topic_matches("/thor/mocap/pose", pats)
    assert topic_matches("/clock", pats) and not topic_matches("/rosout", pats)
    assert not topic_matches("/thorx/imu", pats)
    from thor_msgs_py import cdr
    assert payload_stamp_ns(cdr.encode(_imu(1_234_567_890_123))) == 1_234_567_890_123
    with pytest.raises(ValueError):
        payload_stamp_ns(b"\x00\x01\x00\x00")


def test_the_shipped_params_file_configures_both_nodes():
    from pathlib import Path

    import yaml

    f = Path(__file__).resolve().parents[1] / "src" / "thor_msgs_py" / "thor_msgs_py" / "config" / "flight_nodes.yaml"
    values = yaml.safe_load(f.read_text())
    context = rclpy.Context()
    rclpy.init(args=["x", "--ros-args", "--params-file", str(f)], context=context)
    try:
        sim = SimNode(context=context)
        ctl = ControllerNode(context=context)
        sim_cfg, ctl_cfg = sim.cfg, ctl.cfg
        sim.destroy_node()
        ctl.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    for key, value in values["thor_sim"]["ros__parameters"].items():
        assert getattr(sim_cfg, key) == value, key
    for key, value in values["thor_controller"]["ros__parameters"].items():
        assert getattr(ctl_cfg, key) == value, key


def test_a_transition_request_reaches_the_controller(ctx):
    """/thor/command/transition calls controller.request_transition(); the mode follows."""
    requester = rclpy.create_node("requester", context=ctx)
    pub = requester.create_publisher(convert.topic_class(topics_ext.TOPIC_TRANSITION_REQUEST),
                                     topics_ext.TOPIC_TRANSITION_REQUEST, 10)
    modes = []
    requester.create_subscription(convert.topic_class(names.TOPIC_MODE), names.TOPIC_MODE,
                                  lambda m: modes.append(m.data), 10)
    sent = []

    def send_once():
        if not sent and pub.get_subscription_count() > 0:
            pub.publish(convert.topic_class(topics_ext.TOPIC_TRANSITION_REQUEST)())
            sent.append(True)

    requester.create_timer(0.05, send_once)
    ex = EventsExecutor(context=ctx)
    sim = SimNode(SimNodeConfig(duration_s=1.0, min_subscribers=0), context=ctx)
    ctl = ControllerNode(ControllerNodeConfig(controller="controllers_for_tests:transition_on_request",
                                              sensor_qos="reliable"), context=ctx)
    for n in (sim, ctl, requester):
        ex.add_node(n)
    try:
        assert wait_for_graph(sim, ex, lambda: False)
        run_flight(sim, ex, lambda: False)
        for _ in range(20):
            ex.spin_once(timeout_sec=0.01)
    finally:
        for n in (sim, ctl, requester):
            n.destroy_node()
        ex.shutdown()
    assert sent and ctl.transition_requests == [True]
    assert ctl.loop.controller.mode == "FT_A" and modes[-1] == "FT_A"
    assert ctl.summary()["published"][names.TOPIC_MODE] == 2


def test_scenarios_of_thor_control_are_found_and_unknown_ones_named():
    from thor_dynamics.sim_node import find_scenario

    assert find_scenario("hover").name == "hover"
    with pytest.raises(ParameterError, match="no_such_scenario.*hover"):
        SimNodeConfig(scenario="no_such_scenario")


def test_a_failing_extra_physics_model_stops_the_flight_naming_it(ctx, tmp_path):
    from thor_dynamics.simulator import ExtraPhysicsError

    with pytest.raises(ExtraPhysicsError, match="raises_after_one_second"):
        _fly(ctx, tmp_path / "x", SimNodeConfig(duration_s=2.0, extra_physics=("plugins_for_tests:raises_after_one_second",)))
    r = read_recording(tmp_path / "x")  # what was recorded before the failure stays readable
    assert not r.truncated and r.imu.t[-1] == pytest.approx(1.0, abs=0.01)


def test_malformed_raw_messages_are_dropped_and_counted_not_fatal(ctx):
    """The simulator and the controller subscribe raw: a payload that does not decode is
    dropped, counted and logged, and the next good message is used."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Int64MultiArray

    sim = SimNode(SimNodeConfig(duration_s=0.1, min_subscribers=0), context=ctx)
    ctl = ControllerNode(ControllerNodeConfig(sensor_qos="reliable"), context=ctx)
    try:
        sim.command_handler(b"\x00\x01\x00\x00garbage")
        assert sim.bad_commands == 1 and sim.commands_received == 0
        good = convert.to_wire(convert.ActuatorSample(0, (0.5, 0.5, 0.0, 0.0, 0.26, 0.26)))
        sim.publish_tick()  # a command answers a tick
        sim.command_handler(good)
        assert sim.commands_received == 1 and sim.command_for(0) is not None
        handler = ctl._raw_handler(topics_ext.TOPIC_SIM_TICK, ctl._on_tick)
        handler(serialize_message(Int64MultiArray(data=[1, 2])))
        handler(b"\x00\x01")
        assert ctl.bad_messages == {topics_ext.TOPIC_SIM_TICK: 2}
        assert ctl.loop.pending is None
        handler(convert.to_wire(SimTick(4_000_000, -1, -1, -1, True)))
        assert ctl.loop.computed == 1  # a tick naming no samples is computed at once
        assert ctl.summary()["bad_messages"] == {topics_ext.TOPIC_SIM_TICK: 2}
    finally:
        sim.destroy_node()
        ctl.destroy_node()


def test_lockstep_waits_for_the_command_publisher_itself_on_the_tick(ctx):
    """Another node on the tick (a sequencer) does not stand in for the controller: the flight
    starts only once the node that publishes /thor/actuators listens to the tick."""
    sim = SimNode(SimNodeConfig(duration_s=0.1, min_subscribers=0), context=ctx)
    ctl = rclpy.create_node("would_be_controller", context=ctx)
    seq = rclpy.create_node("would_be_sequencer", context=ctx)
    ex = EventsExecutor(context=ctx)
    for n in (sim, ctl, seq):
        ex.add_node(n)
    try:
        ctl.create_publisher(convert.topic_class(names.TOPIC_ACTUATORS), names.TOPIC_ACTUATORS, 10)
        for topic in (names.TOPIC_IMU, names.TOPIC_MAG, names.TOPIC_MOCAP_POSE):
            ctl.create_subscription(convert.topic_class(topic), topic, lambda m: None, 10)
        seq.create_subscription(convert.topic_class(topics_ext.TOPIC_SIM_TICK), topics_ext.TOPIC_SIM_TICK,
                                lambda m: None, 10)
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
            assert not sim.graph_ready()
        ctl.create_subscription(convert.topic_class(topics_ext.TOPIC_SIM_TICK), topics_ext.TOPIC_SIM_TICK,
                                lambda m: None, 10)
        deadline = time.monotonic() + 10.0
        while not sim.graph_ready() and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        assert sim.graph_ready()
    finally:
        for n in (sim, ctl, seq):
            n.destroy_node()
        ex.shutdown()


def test_controller_listens_to_the_tick_only_once_its_writers_are_matched_with_the_recorders(ctx, tmp_path):
    """min_subscribers: the simulator starts when it sees the recorder's readers, but the
    controller's own writers must be matched with them, or its first commands go unrecorded."""
    ex = EventsExecutor(context=ctx)
    ctl = ControllerNode(ControllerNodeConfig(sensor_qos="reliable", min_subscribers=1), context=ctx)
    sim = SimNode(SimNodeConfig(duration_s=0.1, min_subscribers=0), context=ctx)
    nodes = [ctl, sim]
    try:
        for n in nodes:
            ex.add_node(n)
        spin(ex, 1.5)
        assert ctl._tick_sub is None  # the simulator alone reads /thor/actuators: not enough
        assert not ctl._writers_matched()
        rec = RecorderNode(RecorderConfig(out=str(tmp_path / "rec"), drain_s=0.2), context=ctx)
        nodes.append(rec)
        ex.add_node(rec)
        assert spin(ex, 10, until=lambda: ctl._tick_sub is not None, each=rec.discover)
        assert ctl._writers_matched()
        assert ctl._pubs[names.TOPIC_ACTUATORS].get_subscription_count() >= 2
        rec.sink.close()
    finally:
        for n in nodes:
            n.destroy_node()
        ex.shutdown()


def test_controller_without_min_subscribers_listens_to_the_tick_at_once(ctx):
    ctl = ControllerNode(ControllerNodeConfig(sensor_qos="reliable"), context=ctx)
    try:
        assert ctl._tick_sub is not None
    finally:
        ctl.destroy_node()
