"""Simulator node ``thor_sim``: steps :class:`~thor_dynamics.simulator.Simulator`, publishes
the sensors, ground truth and ``/clock``, applies ``/thor/actuators``.

A thin adapter: :class:`SimCore` (no ROS) holds the simulator, the sensor models of
:mod:`thor_dynamics.sensors` and their sample clocks, and is the same loop as
:func:`thor_dynamics.scenarios.run_scenario`, so that the same seed gives the same samples
(tested). :class:`SimNode` turns its samples into messages (:mod:`thor_msgs_py.convert`).

Two modes (parameter ``mode``; docs/nodes.md, "Lockstep protocol"):

* ``lockstep``: sim time. At each control tick (4 ms at 250 Hz) the node publishes
  ``/clock`` and a :class:`~thor_msgs_py.convert.SimTick` on ``/thor/sim/tick`` naming the
  stamps of the last sensor samples, then waits for the ``/thor/actuators`` message whose
  ``header.stamp`` is that tick; only then does it step the physics to the next tick. A
  command that has not come within ``command_timeout_s`` (wall) is replaced by the last
  one, and counted.
* ``realtime``: physics at 1 kHz of wall time, sensors at their rates, ``/clock`` and the
  tick at the control rate; the latest command received is applied. Sim time starts only
  once the controller has answered the first tick.

Commands are judged (:meth:`SimNode.judge_command`): one of another flight (its
``header.frame_id`` is not this node's ``flight_id``) or stamped after the newest tick
published (no controller can answer a tick it has not had) is rejected and counted, never
flown. The controller is supervised in both modes: lost after :data:`LOST_AFTER` command
timeouts in a row (lockstep) or ``controller_lost_s`` of sim time without a command
(realtime); the fail-safe then cuts the motors (flaps to 0, wings held) and the flight ends
``failsafe_s`` of sim time later, with exit code 5.

Run: ``thor-sim-node --ros-args -p vehicle:=mini -p mode:=lockstep -p duration_s:=10``
or ``--ros-args --params-file sim.yaml`` (``thor_sim: ros__parameters: ...``).
"""
from __future__ import annotations

import json
import math
import signal
import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

import thor_msgs_py.env  # noqa: F401  (DDS stays on this machine; before rclpy)
from thor_msgs_py import convert, names, qos, topics_ext
from thor_msgs_py.convert import SimTick
from thor_msgs_py.env import REALTIME_PRIORITY, REALTIME_SLICE_S, leave_realtime_priority, \
    request_realtime_priority, request_wakeup_slice
from thor_msgs_py.jitter import LagMeter, SlowParts
from thor_msgs_py.node_main import ProcessUsage, freeze_startup_objects, schedule_or_say_why
from thor_msgs_py.ros_params import ParameterError, ParamSpec
from thor_msgs_py.samples import ActuatorSample, ClockSample, Sample

from .model import GROUND_EFFECT_FORMS, ModelOptions, initial_state
from .params import VehicleParams, load_vehicle
from .scenarios import Scenario, trim_throttle
from .scenarios import find_scenario as _find_scenario
from .sensors import SampleClock, SensorSuite
from .simulator import INTEGRATOR_NAMES, ExtraPhysicsError, SimConfig, SimulationError, Simulator

MODES = ("lockstep", "realtime")

PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("vehicle", "spartan", "vehicle: 'spartan' (Table A.1), 'mini' (Table A.2) or a YAML path"),
    ParamSpec("scenario", "hover", "scenario whose initial state is used: a name of "
              "thor_dynamics.scenarios.all_scenarios() (thor-sim list)"),
    ParamSpec("seed", 0, "seed of the sensor-noise generator", 0, 2**31 - 1),
    ParamSpec("mode", "lockstep", "lockstep (sim time, waits for each command) or realtime (wall clock)",
              choices=MODES),
    ParamSpec("duration_s", 10.0, "sim time to run, s (0: until stopped)", 0.0, 1e6),
    ParamSpec("extra_physics", (), "extra force/torque models, 'package.module:callable' (INTERFACES.md)"),
    ParamSpec("control_rate_hz", 250.0, "control tick rate: /clock, /thor/sim/tick, commands, Hz", 1.0, 1000.0),
    ParamSpec("imu_rate_hz", 0.0, "IMU rate, Hz (0: the vehicle's sensors.imu_rate_hz)", 0.0, 1000.0),
    ParamSpec("mag_rate_hz", 0.0, "magnetometer rate, Hz (0: the vehicle's)", 0.0, 1000.0),
    ParamSpec("mocap_rate_hz", 0.0, "motion-capture rate, Hz (0: the vehicle's)", 0.0, 1000.0),
    ParamSpec("ground_truth_rate_hz", 250.0, "/thor/ground_truth/odom rate, Hz (0: off)", 0.0, 1000.0),
    ParamSpec("sensor_noise", True, "add the sensor noise of the vehicle's sensors group"),
    ParamSpec("disable", (), "model effects to switch off (ModelOptions field names)"),
    ParamSpec("ground_effect", "cheeseman_bennett", "ground-effect form of Eq. (25)",
              choices=tuple(GROUND_EFFECT_FORMS)),
    ParamSpec("integrator", "rk4-mid", "integrator (SimConfig)", choices=tuple(INTEGRATOR_NAMES)),
    ParamSpec("backend", "compiled", "model backend", choices=("compiled", "numpy")),
    ParamSpec("command_timeout_s", 1.0, "lockstep: wall time to wait for a tick's command, s", 0.001, 60.0),
    ParamSpec("start_timeout_s", 30.0, "wall time to wait for the graph (subscribers, controller), s",
              0.0, 600.0),
    ParamSpec("min_subscribers", 1, "subscribers every sensor/clock publisher needs before the start "
              "(0: do not wait)", 0, 100),
    ParamSpec("summary_file", "", "write a JSON summary (messages published, timeouts) here at exit"),
    ParamSpec("flight_id", "", "this flight's id: commands whose header.frame_id differs are rejected "
              "('' = take any frame id; the launcher sets a fresh one)"),
    ParamSpec("controller_lost_s", 0.25, "realtime: sim time without an accepted command after which the "
              "controller is lost (fail-safe), s", 0.01, 60.0),
    ParamSpec("failsafe_s", 1.0, "sim time flown with the motors cut after the controller is lost, then the "
              "flight ends (exit 5), s", 0.0, 60.0),
    ParamSpec("realtime_priority", REALTIME_PRIORITY, "realtime: SCHED_FIFO priority of the stepping thread "
              "where the process may set one (0: never; else the fair scheduler with a short slice)", 0, 99),
    ParamSpec("ack_timeout_s", 5.0, "lockstep: wall time to wait for slow reliable readers (the recorder) to "
              "acknowledge before the simulator runs on (qos.AckGate; 0: do not wait), s", 0.0, 600.0),
)


@dataclass(frozen=True)
class SimNodeConfig:
    """The simulator node's parameters, checked (see :data:`PARAMS` for units and ranges)."""

    vehicle: str = "spartan"
    scenario: str = "hover"
    seed: int = 0
    mode: str = "lockstep"
    duration_s: float = 10.0
    extra_physics: tuple[str, ...] = ()
    control_rate_hz: float = 250.0
    imu_rate_hz: float = 0.0
    mag_rate_hz: float = 0.0
    mocap_rate_hz: float = 0.0
    ground_truth_rate_hz: float = 250.0
    sensor_noise: bool = True
    disable: tuple[str, ...] = ()
    ground_effect: str = "cheeseman_bennett"
    integrator: str = "rk4-mid"
    backend: str = "compiled"
    command_timeout_s: float = 1.0
    start_timeout_s: float = 30.0
    min_subscribers: int = 1
    summary_file: str = ""
    flight_id: str = ""
    controller_lost_s: float = 0.25
    failsafe_s: float = 1.0
    ack_timeout_s: float = 5.0
    realtime_priority: int = REALTIME_PRIORITY

    def __post_init__(self) -> None:
        for spec in PARAMS:
            spec.check(getattr(self, spec.name))
        find_scenario(self.scenario)
        try:
            convert.check_flight_id(self.flight_id)
        except ValueError as exc:
            raise ParameterError(f"parameter {exc}") from None

    def model_options(self) -> ModelOptions:
        """The :class:`ModelOptions` of ``disable`` and ``ground_effect``."""
        return ModelOptions.from_spec(",".join(self.disable), self.ground_effect)


def find_scenario(name: str) -> Scenario:
    """The scenario ``name`` of :func:`thor_dynamics.scenarios.all_scenarios` (this package's,
    and those higher packages register, e.g. thor_control's closed-loop ones).

    Raises
    ------
    ParameterError
        Naming the parameter and the known scenarios.
    """
    try:
        return _find_scenario(name)
    except ValueError as exc:
        raise ParameterError(f"parameter scenario: {exc}") from None


def scenario_start(p: VehicleParams, scenario: Scenario, options: ModelOptions
                   ) -> tuple[np.ndarray, float]:
    """Initial state and the omega-lock integrator preload of a scenario.

    The same start as :func:`thor_dynamics.scenarios.run_scenario`: on the skids, or
    hand-launched at ``hand_launch_height_m`` spinning at the first omega_z setpoint with
    the trim throttle as the PI's integral.

    Returns
    -------
    x0 : ndarray, shape (15,)
        Initial state (layout of :mod:`thor_dynamics.model`).
    preload : float
        Initial integral output (throttle 0..1) of the Eq. (22) PI.
    """
    x0 = initial_state(p) if scenario.initial_state is None else np.asarray(scenario.initial_state(p), dtype=float)
    preload = 0.0
    if scenario.hand_launch_height_m is not None:
        w0 = scenario.schedule(0.0, p).omega_z_rad_s or p.control.omega_z_target_rad_s
        x0 = initial_state(p, position=(0.0, 0.0, scenario.hand_launch_height_m), omega_z_rad_s=w0)
        preload = trim_throttle(p, w0, scenario.hand_launch_height_m, options)
    return x0, preload


class SimCore:
    """The simulation loop of the node, without ROS.

    Parameters
    ----------
    cfg : SimNodeConfig
    params : VehicleParams, optional
        Already loaded vehicle (default: ``load_vehicle(cfg.vehicle)``).

    Notes
    -----
    Sensors sample on the physics grid at the start of each 1 ms step (the state before
    it, the specific force of its first stage), in the order IMU, magnetometer, mocap, as
    :func:`~thor_dynamics.scenarios.run_scenario` does: one seed, one noise sequence.
    """

    def __init__(self, cfg: SimNodeConfig, params: VehicleParams | None = None) -> None:
        self.cfg = cfg
        self.params = load_vehicle(cfg.vehicle) if params is None else params
        self.options = cfg.model_options()
        p = self.params
        self.x0, _ = scenario_start(p, find_scenario(cfg.scenario), self.options)
        self.sim = Simulator(p, self.options, SimConfig(integrator=cfg.integrator, backend=cfg.backend),
                             cfg.extra_physics, x0=self.x0)
        self.sensors = SensorSuite(p, np.random.default_rng(cfg.seed), noise=cfg.sensor_noise)
        dt = self.sim.config.dt_s
        self.dt_s = dt
        self.steps_per_tick = max(1, int(round(1.0 / (cfg.control_rate_hz * dt))))
        self.tick_s = self.steps_per_tick * dt
        rate = {"imu": cfg.imu_rate_hz or p.sensors.imu_rate_hz,
                "mag": cfg.mag_rate_hz or p.sensors.mag_rate_hz,
                "mocap": cfg.mocap_rate_hz or p.sensors.mocap_rate_hz}
        self._clocks = {k: SampleClock(v, dt) for k, v in rate.items()}
        self.ground_truth_clock = SampleClock(cfg.ground_truth_rate_hz, dt) if cfg.ground_truth_rate_hz > 0 else None
        self.last_stamp = {"imu": -1, "mag": -1, "pose": -1}
        self.n_ticks = (int(math.ceil(cfg.duration_s / self.tick_s - 1e-9)) if cfg.duration_s > 0 else None)
        self._flight = convert.flight_key(cfg.flight_id)

    @property
    def stamp_ns(self) -> int:
        """Sim time, ns."""
        return self.sim.stamp_ns

    @property
    def tick_index(self) -> int:
        """Control ticks completed."""
        return self.sim.step_index // self.steps_per_tick

    @property
    def done(self) -> bool:
        """Whether ``duration_s`` of sim time has been run."""
        return self.n_ticks is not None and self.tick_index >= self.n_ticks

    def tick(self, lockstep: bool) -> SimTick:
        """The tick message for the current sim time (a control-tick boundary)."""
        s = self.last_stamp
        return SimTick(self.stamp_ns, s["imu"], s["mag"], s["pose"], lockstep, self.flight)

    @property
    def flight(self) -> int:
        """:func:`thor_msgs_py.convert.flight_key` of the flight id (in every tick)."""
        return self._flight

    def failsafe_command(self) -> np.ndarray:
        """The fail-safe's command (motors cut, flaps 0, wings held where they are),
        :data:`~thor_msgs_py.names.ACTUATOR_NAMES` order."""
        u = self.sim.guard.last.copy()
        u[:4] = 0.0
        return u

    def step(self, command: Any, n_steps: int) -> list[tuple[str, Sample]]:
        """Advance ``n_steps`` physics steps holding ``command``.

        Parameters
        ----------
        command : array (6,) or mapping
            Actuator command, :data:`~thor_msgs_py.names.ACTUATOR_NAMES` order; the
            simulator's guard clamps it and holds the last value for NaN entries.
        n_steps : int
            Physics steps (1 ms each).

        Returns
        -------
        list of (topic, sample)
            The sensor and ground-truth samples taken during these steps, in time order.

        Raises
        ------
        ExtraPhysicsError, SimulationError
            From the simulator (a failing plug-in, a non-finite state).
        """
        sim = self.sim
        i0 = sim.step_index
        x_before = sim.x
        xs, sfs = sim.step(command, n_steps)
        out: list[tuple[str, Sample]] = []
        su = self.sensors
        dt_s = self.dt_s
        last = self.last_stamp
        imu_due, mag_due, mocap_due = self._clocks["imu"].due, self._clocks["mag"].due, self._clocks["mocap"].due
        gt_clock = self.ground_truth_clock
        for k in range(n_steps):
            idx = i0 + k
            stamp = int(round(idx * dt_s * 1e9))
            x = x_before if k == 0 else xs[k - 1]
            if imu_due(idx):
                out.append((names.TOPIC_IMU, su.imu(stamp, x, sfs[k])))
                last["imu"] = stamp
            if mag_due(idx):
                out.append((names.TOPIC_MAG, su.mag(stamp, x)))
                last["mag"] = stamp
            if mocap_due(idx):
                out.append((names.TOPIC_MOCAP_POSE, su.mocap(stamp, x)))
                last["pose"] = stamp
            if gt_clock is not None and gt_clock.due(idx):
                out.append((names.TOPIC_GROUND_TRUTH, su.ground_truth(stamp, x)))
        return out


def config_from_values(values: dict[str, Any]) -> SimNodeConfig:
    """A :class:`SimNodeConfig` from declared parameter values (names of :data:`PARAMS`)."""
    return SimNodeConfig(**values)


# =======================================================================================
# The ROS side

from rclpy.node import Node  # noqa: E402  (after thor_msgs_py.env)

from thor_msgs_py.ros_params import declare_all  # noqa: E402


class SimNode(Node):
    """ROS adapter of :class:`SimCore` (node name ``thor_sim``).

    Parameters
    ----------
    cfg : SimNodeConfig, optional
        Use this configuration instead of the node's ROS parameters (in-process tests).
    **node_kwargs
        Passed to :class:`rclpy.node.Node` (e.g. ``context``, ``parameter_overrides``).
    """

    def __init__(self, cfg: SimNodeConfig | None = None, **node_kwargs: Any) -> None:
        super().__init__(topics_ext.NODE_SIM, **node_kwargs)
        if cfg is None:
            cfg = config_from_values(declare_all(self, PARAMS))
        self.cfg = cfg
        self.core = SimCore(cfg)
        self.core.sim.on_warning = self.get_logger().warning  # a slow plug-in, with its cost
        self.lockstep = cfg.mode == "lockstep"
        self.published: Counter[str] = Counter()
        self.timeouts = 0
        self.stale_commands = 0
        #: Realtime: the steps' lateness against their deadlines (one control tick allowed).
        self.lag = LagMeter(self.core.tick_s)
        #: Realtime: where the loop's longest moments went (over 1 ms): its wait past the
        #: deadline, spin_once(0) (the command handed over), advance (physics, publishing), the tick.
        self.slow_parts = SlowParts()
        self.wakeup_slice_s: float | None = None  # realtime: the main thread's slice (request_wakeup_slice)
        self.realtime_priority: int | None = None  # realtime: its SCHED_FIFO priority (request_realtime_priority)
        self.realtime_left_at_s: float | None = None  # sim time it left SCHED_FIFO (fell RUNAWAY_LAG_S behind)
        #: Commands rejected, by reason: "foreign" (another flight's id), "ahead" (stamped
        #: after the newest tick published). Never flown.
        self.rejected: Counter[str] = Counter()
        self.commands_accepted = 0
        self.last_tick_ns = -1  # stamp of the newest tick published
        self.lost_at_ns: int | None = None  # when the controller was taken as lost
        self.lost_reason = ""
        self.failsafe_ticks = 0
        self.first_command_wait_s: float | None = None  # realtime: graph up -> first command
        self.graph_wait_s: float | None = None  # node up -> graph up (the controller, the recorders)
        self._said: set[str] = set()
        self._pubs: dict[str, Any] = {}
        for topic in (names.TOPIC_IMU, names.TOPIC_MAG, names.TOPIC_MOCAP_POSE, names.TOPIC_GROUND_TRUTH,
                      names.TOPIC_CLOCK, topics_ext.TOPIC_SIM_TICK, topics_ext.TOPIC_DIAGNOSTICS):
            self._pubs[topic] = self.create_publisher(convert.topic_class(topic), topic,
                                                      qos.publisher_qos(topic))
        # publish(bytes) without rclpy's per-call checks: ~7 messages per lockstep tick
        self._send = {topic: convert.raw_publish(pub) for topic, pub in self._pubs.items()}
        #: Lockstep: flow control, so that a reliable reader that falls behind (the recorder
        #: on a loaded machine) slows the flight down instead of losing messages.
        self.ack_gate = (qos.AckGate(self._pubs, cfg.ack_timeout_s)
                         if self.lockstep and cfg.ack_timeout_s > 0 else None)
        self._command: np.ndarray | None = None
        self._command_stamp_ns = -1
        self.commands_received = 0
        self.bad_messages: dict[str, int] = {}
        # Raw: the command is decoded by the project's codec (convert.raw_handler), not rclpy,
        # with the frame id it came with (the sender's flight id).
        self.command_codec = convert.CommandCodec(cfg.flight_id)
        self.command_handler = convert.raw_handler(names.TOPIC_ACTUATORS, self._on_command, self.bad_messages,
                                                   self.get_logger().error, decode=self.command_codec.decode)
        self.create_subscription(convert.topic_class(names.TOPIC_ACTUATORS), names.TOPIC_ACTUATORS,
                                 self.command_handler, qos.COMMAND, raw=True)
        self._next_diag_ns = 0
        self._held: list[tuple[str, Any]] = []  # published after the next tick (lockstep)
        self._wall0 = time.monotonic()
        self.flight_wall_s = 0.0
        self.flight_cpu_s = 0.0
        self.command_wait_s = 0.0  # lockstep: wall time spent waiting for commands

    # -- messages ------------------------------------------------------------------------
    @property
    def bad_commands(self) -> int:
        """Command payloads that did not decode (dropped, logged once)."""
        return self.bad_messages.get(names.TOPIC_ACTUATORS, 0)

    def _on_command(self, decoded: tuple[ActuatorSample, str]) -> None:
        sample, frame_id = decoded
        self.commands_received += 1
        verdict = self.judge_command(sample.stamp_ns, frame_id)
        if verdict == "stale":
            self.stale_commands += 1
            return
        if verdict != "accepted":
            self.rejected[verdict] += 1
            if verdict not in self._said:  # once per reason; every one is counted
                self._said.add(verdict)
                why = (f"its frame id {frame_id!r} is not this flight's {self.cfg.flight_id!r}"
                       if verdict == "foreign" else
                       f"it is stamped {sample.stamp_ns * 1e-9:.6g} s, after the newest tick "
                       f"({max(self.last_tick_ns, 0) * 1e-9:.3f} s)")
                self.get_logger().warning(f"rejected a /thor/actuators command: {why} "
                                          "(counted in rejected_commands, never flown)")
            return
        self.commands_accepted += 1
        self._command_stamp_ns = sample.stamp_ns
        self._command = np.array(sample.positions)

    def judge_command(self, stamp_ns: int, frame_id: str) -> str:
        """What a command stamped ``stamp_ns`` with ``frame_id`` is: ``"foreign"`` (another
        flight's id, when this node has one), ``"ahead"`` (stamped after the newest tick
        published: no controller answers a tick it has not had, so a bad clock, a replayed
        bag or a stranger), ``"stale"`` (older than the newest command accepted) or
        ``"accepted"``."""
        if self.cfg.flight_id and frame_id != self.cfg.flight_id:
            return "foreign"
        if stamp_ns > self.last_tick_ns:
            return "ahead"
        if stamp_ns < self._command_stamp_ns:
            return "stale"
        return "accepted"

    def publish(self, topic: str, sample: Any) -> None:
        """Publish a sample (or project type) on ``topic`` and count it."""
        wire = convert.to_wire(sample)
        if type(wire) is bytes:
            self._send[topic](wire)
        else:  # an rclpy message (diagnostics)
            self._pubs[topic].publish(wire)
        self.published[topic] += 1

    def publish_tick(self) -> SimTick:
        """Publish ``/clock`` and the tick of the current sim time, then what :meth:`advance`
        held back (ground truth, diagnostics).

        In lockstep the controller waits for the tick: what it does not read goes after it,
        so that the simulator publishes it while the controller computes (the two run on
        different cores) instead of on the round trip. ``/clock`` stays before the tick: the
        recorder logs the unstamped ``/thor/mode`` a tick's command changes at the newest
        ``/clock`` it holds, which should be that tick's.
        """
        tick = self.core.tick(self.lockstep)
        self.publish(names.TOPIC_CLOCK, ClockSample(tick.stamp_ns))
        self.last_tick_ns = tick.stamp_ns  # before it goes out: its command may come at once
        self.publish(topics_ext.TOPIC_SIM_TICK, tick)
        self.flush_held()
        return tick

    def _publish_after_tick(self, topic: str, sample: Any) -> None:
        """In lockstep, hold ``sample`` until the next tick is out; else publish it now."""
        if self.lockstep:
            self._held.append((topic, sample))
        else:
            self.publish(topic, sample)

    def flush_held(self) -> None:
        """Publish the samples :meth:`advance` held back, in their order."""
        held, self._held = self._held, []
        for topic, sample in held:
            self.publish(topic, sample)

    def command_for(self, stamp_ns: int) -> np.ndarray | None:
        """The command received for the tick at ``stamp_ns``, or None (not yet)."""
        return self._command if self._command_stamp_ns == stamp_ns else None

    def latest_command(self) -> np.ndarray:
        """The newest command accepted (the simulator's hold value before any); the fail-safe's
        once the controller is lost."""
        if self.lost_at_ns is not None:
            return self.core.failsafe_command()
        return self.core.sim.guard.last.copy() if self._command is None else self._command

    @property
    def newest_command_ns(self) -> int:
        """Stamp of the newest command accepted, ns (-1: none yet)."""
        return self._command_stamp_ns

    def controller_lost(self, why: str) -> None:
        """Take the controller as lost now: the fail-safe command from the next step on."""
        if self.lost_at_ns is not None:
            return
        self.lost_at_ns = self.core.stamp_ns
        self.lost_reason = why
        self.get_logger().error(f"controller lost at t = {self.lost_at_ns * 1e-9:.3f} s ({why}); fail-safe: "
                                f"motors cut, the flight ends {self.cfg.failsafe_s:g} s of sim time later")

    @property
    def failsafe_over(self) -> bool:
        """Whether the fail-safe has run its ``failsafe_s`` (the flight is over)."""
        return (self.lost_at_ns is not None
                and self.core.stamp_ns - self.lost_at_ns >= round(self.cfg.failsafe_s * 1e9))

    def advance(self, command: np.ndarray, n_steps: int) -> None:
        """Step the core and publish what it sampled."""
        ground_truth = names.TOPIC_GROUND_TRUTH
        send, published, to_wire = self._send, self.published, convert.to_wire
        for topic, sample in self.core.step(command, n_steps):
            if topic == ground_truth:
                self._publish_after_tick(topic, sample)
            else:  # self.publish(topic, sample): the sensor samples' wire form is CDR bytes
                send[topic](to_wire(sample))
                published[topic] += 1
        self._maybe_diagnose()

    def graph_ready(self) -> bool:
        """Whether the graph is there to start the flight.

        Every publisher of the simulator has ``min_subscribers`` subscribers (the
        recorders) and, in lockstep, also the controller on the sensors and the tick; the
        controller publishes ``/thor/actuators`` and the recorders listen to it and to
        ``/thor/mode``, so that nothing the controller says is lost to them.
        """
        need = self.cfg.min_subscribers
        listens_to_controller = (topics_ext.TOPIC_SIM_TICK, names.TOPIC_IMU, names.TOPIC_MAG,
                                 names.TOPIC_MOCAP_POSE)
        for topic, pub in self._pubs.items():
            if topic == topics_ext.TOPIC_DIAGNOSTICS and need == 0:
                continue
            if topic == names.TOPIC_GROUND_TRUTH and self.core.ground_truth_clock is None:
                continue
            want = need + (1 if topic in listens_to_controller else 0)
            if pub.get_subscription_count() < want:
                return False
        # The controller is a node that publishes the command and itself listens to the tick
        # and the sensors (a count alone is also met by a sequencer node, which listens to the
        # tick before the controller subscribes it). Another publisher of /thor/actuators (a
        # player of a bag, a stranger) does not stop the start: its commands are judged.
        listeners = [{(i.node_namespace, i.node_name) for i in self.get_subscriptions_info_by_topic(topic)}
                     for topic in listens_to_controller]
        controllers = {(i.node_namespace, i.node_name)
                       for i in self.get_publishers_info_by_topic(names.TOPIC_ACTUATORS)}
        if not any(all(c in group for group in listeners) for c in controllers):
            return False
        # this node's own subscription counts too
        if self.count_subscribers(names.TOPIC_ACTUATORS) < 1 + need:
            return False
        for topic in (names.TOPIC_MODE, topics_ext.TOPIC_SETPOINT_BODY_RATE):
            if self.count_subscribers(topic) < need:
                return False
        return True

    def summary(self) -> dict[str, Any]:
        """What the run did: messages published per topic, timeouts, guard report."""
        return {"node": topics_ext.NODE_SIM, "mode": self.cfg.mode, "sim_time_s": self.core.sim.t,
                "ticks": self.core.tick_index, "wall_time_s": time.monotonic() - self._wall0,
                "flight_wall_s": self.flight_wall_s, "flight_cpu_s": self.flight_cpu_s,
                "command_wait_s": self.command_wait_s,
                "sim_time_factor": self.core.sim.t / self.flight_wall_s if self.flight_wall_s > 0 else None,
                "published": dict(self.published), "command_timeouts": self.timeouts,
                "commands_received": self.commands_received, "commands_accepted": self.commands_accepted,
                "rejected_commands": dict(self.rejected),
                "stale_commands": self.stale_commands, "bad_commands": self.bad_commands, "late_steps": self.lag.late_steps,
                "late_episodes": self.lag.late_episodes, "max_lag_ms": self.lag.max_lag_s * 1e3,
                "stalls": list(self.lag.stalls), "slowest_parts": self.slow_parts.top(),
                "wakeup_slice_ms": None if self.wakeup_slice_s is None else self.wakeup_slice_s * 1e3,
                "realtime_priority": self.realtime_priority, "realtime_left_at_s": self.realtime_left_at_s,
                "command_report": self.core.sim.guard.report(),
                "flight_id": self.cfg.flight_id,
                "controller_lost_at_s": None if self.lost_at_ns is None else self.lost_at_ns * 1e-9,
                "controller_lost_reason": self.lost_reason, "failsafe_ticks": self.failsafe_ticks,
                "graph_wait_s": self.graph_wait_s, "first_command_wait_s": self.first_command_wait_s,
                "newest_command_s": self._command_stamp_ns * 1e-9 if self._command_stamp_ns >= 0 else None,
                "extra_physics": self.core.sim.plugin_report(), "warnings": list(self.core.sim.warnings),
                "ack_gate": None if self.ack_gate is None else self.ack_gate.figures()}

    def _maybe_diagnose(self) -> None:
        if self.core.stamp_ns < self._next_diag_ns:
            return
        self._next_diag_ns += 1_000_000_000
        s = self.summary()
        level = ("ERROR" if self.lost_at_ns is not None else
                 "WARN" if s["command_timeouts"] or s["late_steps"] or self.rejected else "OK")
        values = (("sim_time_s", f"{s['sim_time_s']:.3f}"), ("ticks", str(s["ticks"])),
                  ("command_timeouts", str(s["command_timeouts"])),
                  ("stale_commands", str(s["stale_commands"])),
                  ("rejected_commands", json.dumps(s["rejected_commands"])), ("late_steps", str(s["late_steps"])),
                  ("controller_lost_at_s", "" if self.lost_at_ns is None else f"{self.lost_at_ns * 1e-9:.3f}"),
                  ("command_report", json.dumps(s["command_report"])))
        self._publish_after_tick(topics_ext.TOPIC_DIAGNOSTICS,
                                 convert.Diagnostic(self.core.stamp_ns, topics_ext.NODE_SIM, level,
                                                    f"{self.cfg.mode} at t = {s['sim_time_s']:.2f} s", values))


# =======================================================================================
# Run loops (outside callbacks: the executor only delivers messages)

StopFlag = Callable[[], bool]
LOST_AFTER = 3
"""Lockstep: command timeouts in a row after which the controller is lost (fail-safe)."""


def wait_for_graph(node: SimNode, executor: Any, should_stop: StopFlag) -> bool:
    """Spin until :meth:`SimNode.graph_ready` (True) or ``start_timeout_s`` / stop (False)."""
    t0 = time.monotonic()
    deadline = t0 + node.cfg.start_timeout_s
    while not should_stop():
        if node.graph_ready():
            # Endpoints of one participant are discovered one by one: give the rest a moment.
            settle = time.monotonic() + 0.3
            while time.monotonic() < settle:
                executor.spin_once(timeout_sec=0.05)
            node.graph_wait_s = time.monotonic() - t0
            return True
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.05)
    return False


def wait_for_first_command(node: SimNode, executor: Any, should_stop: StopFlag) -> bool:
    """Realtime: publish the first tick and wait (``start_timeout_s``) for its command, so
    that sim time starts with the controller answering, not with the motors at 0."""
    t0 = time.monotonic()
    deadline = t0 + node.cfg.start_timeout_s
    tick = node.publish_tick()
    while not should_stop() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)
        if node.command_for(tick.stamp_ns) is not None:
            node.first_command_wait_s = time.monotonic() - t0
            return True
    return False


def run_lockstep(node: SimNode, executor: Any, should_stop: StopFlag) -> None:
    """Lockstep: tick, wait for its command (or time out), step to the next tick.

    After :data:`LOST_AFTER` timeouts in a row the controller is lost: the fail-safe
    command from then on, without waiting for a command, for ``failsafe_s`` of sim time,
    flown at real time (nothing else paces it: the nodes still up, a sequencer, the
    recorder, see every tick); then the flight ends. Only an accepted command
    (:meth:`SimNode.judge_command`) answers a tick: rejected ones neither count as an answer
    nor reset the count of timeouts. Before a tick the simulator may wait for its reliable
    readers to catch up (:class:`thor_msgs_py.qos.AckGate`, ``ack_timeout_s``).
    """
    core = node.core
    timeout = node.cfg.command_timeout_s
    in_a_row = 0
    lost_wall = 0.0
    gate, published = node.ack_gate, node.published
    while not core.done and not should_stop() and not node.failsafe_over:
        if gate is not None and gate.due(published):
            gate.wait(published)
        tick = node.publish_tick()
        if node.lost_at_ns is not None:
            due = lost_wall + (tick.stamp_ns - node.lost_at_ns) * 1e-9
            while not should_stop():
                executor.spin_once(timeout_sec=max(0.0, due - time.monotonic()))
                if time.monotonic() >= due:
                    break
            node.failsafe_ticks += 1
            node.advance(core.failsafe_command(), core.steps_per_tick)
            continue
        deadline = time.monotonic() + timeout
        command = node.command_for(tick.stamp_ns)
        t_wait = time.monotonic()
        while command is None and not should_stop():
            remaining = deadline - time.monotonic()
            executor.spin_once(timeout_sec=min(max(remaining, 0.0), 0.1))
            command = node.command_for(tick.stamp_ns)
            if remaining <= 0:
                break
        node.command_wait_s += time.monotonic() - t_wait
        if command is None:
            if should_stop():
                break
            node.timeouts += 1
            in_a_row += 1
            if in_a_row >= LOST_AFTER:
                node.controller_lost(f"no command for {LOST_AFTER} ticks in a row, {timeout:g} s of wall "
                                     "time each")
                lost_wall = time.monotonic()
            command = node.latest_command()
        else:
            in_a_row = 0
        node.advance(command, core.steps_per_tick)
    if core.done or node.failsafe_over:  # /clock reaches the end; no tick: no command is wanted any more
        node.publish(names.TOPIC_CLOCK, ClockSample(core.stamp_ns))
    node.flush_held()


def run_realtime(node: SimNode, executor: Any, should_stop: StopFlag) -> None:
    """Realtime: one physics step per ms of wall time; tick and /clock at the control rate.

    Starts after :func:`wait_for_first_command` (tick 0 is out and answered). A step that
    starts more than one control tick after its deadline ``t0 + i * dt`` is late
    (:class:`LagMeter`: ``late_steps``, ``late_episodes``, ``max_lag_ms``). At each tick the
    controller is lost if the newest accepted command is more than ``controller_lost_s`` of
    sim time old: the fail-safe command for ``failsafe_s``, then the flight ends.

    The thread first asks for the real-time policy (``SCHED_FIFO`` at ``realtime_priority``,
    :func:`thor_msgs_py.env.request_realtime_priority`), where the process may have it, else
    for a short scheduler slice (:func:`thor_msgs_py.env.request_wakeup_slice`). A loop that
    falls :data:`RUNAWAY_LAG_S` behind (the machine cannot step this model in real time)
    leaves the real-time policy, so that catching up does not hold a core from everything
    else; ``realtime_left_at_s`` in the summary says when.
    """
    core = node.core
    dt = core.dt_s
    # Woken for a step with both cores busy, a fair-scheduled thread waits for the running
    # thread's slice to end (4 ms: a late step) (docs/nodes.md, "Realtime").
    node.realtime_priority = request_realtime_priority(node.cfg.realtime_priority)
    if node.realtime_priority is None:
        node.wakeup_slice_s = request_wakeup_slice(REALTIME_SLICE_S)
    try:
        _realtime_loop(node, executor, should_stop, dt)
    finally:
        if node.realtime_priority is not None and node.realtime_left_at_s is None:
            leave_realtime_priority()


#: Realtime: how far (s) the stepping loop may fall behind its deadlines before its thread
#: leaves the real-time policy (it then catches up, or not, as an ordinary thread).
RUNAWAY_LAG_S = 0.5


def _realtime_loop(node: SimNode, executor: Any, should_stop: StopFlag, dt: float) -> None:
    core, slow = node.core, node.slow_parts
    t0 = time.monotonic()
    lost_after_ns = round(node.cfg.controller_lost_s * 1e9)
    ticked = core.sim.step_index if node.last_tick_ns == core.stamp_ns else -1
    while not core.done and not should_stop():
        i = core.sim.step_index
        if i % core.steps_per_tick == 0 and i != ticked:
            if node.lost_at_ns is None and core.stamp_ns - node.newest_command_ns > lost_after_ns:
                node.controller_lost(f"no command for {node.cfg.controller_lost_s:g} s of sim time")
            if node.failsafe_over:
                break
            a = time.monotonic()
            node.publish_tick()
            slow.add("publish_tick", time.monotonic() - a, core.stamp_ns * 1e-9)
            ticked = i
            if node.lost_at_ns is not None:
                node.failsafe_ticks += 1
        target = t0 + core.sim.step_index * dt
        now = time.monotonic()
        if now < target:
            executor.spin_once(timeout_sec=target - now)
            slow.add("wait past its deadline", time.monotonic() - target, core.stamp_ns * 1e-9)
            continue
        at = core.stamp_ns * 1e-9  # the sim time this step is due at
        node.lag.observe(now - target, at)
        if now - target > RUNAWAY_LAG_S and node.realtime_priority is not None and node.realtime_left_at_s is None:
            leave_realtime_priority()
            node.realtime_left_at_s = at
            node.get_logger().warning(f"{1e3 * (now - target):.0f} ms behind real time at t = "
                                      f"{node.realtime_left_at_s:.3f} s: the stepping thread leaves SCHED_FIFO")
            node.wakeup_slice_s = request_wakeup_slice(REALTIME_SLICE_S)
        a = time.monotonic()
        executor.spin_once(timeout_sec=0.0)
        b = time.monotonic()
        node.advance(node.latest_command(), 1)
        slow.add("spin_once(0)", b - a, at)
        slow.add("advance", time.monotonic() - b, at)
    if core.done or node.failsafe_over:
        node.publish(names.TOPIC_CLOCK, ClockSample(core.stamp_ns))


def run_flight(node: SimNode, executor: Any, should_stop: StopFlag) -> None:
    """Run the node's mode to its duration (or a stop); the wall time goes in the summary."""
    t0, cpu0 = time.monotonic(), time.process_time()
    try:
        (run_lockstep if node.lockstep else run_realtime)(node, executor, should_stop)
    finally:
        node.flight_wall_s = time.monotonic() - t0
        node.flight_cpu_s = time.process_time() - cpu0


def flush_publishers(node: SimNode, timeout_s: float = 2.0) -> None:
    """Wait until reliable subscribers acknowledged everything published (bounded)."""
    deadline = time.monotonic() + timeout_s
    for pub in node._pubs.values():
        remaining = max(0.0, deadline - time.monotonic())
        try:
            pub.wait_for_all_acked(timeout=_duration(remaining))
        except Exception:  # noqa: BLE001 - best effort at shutdown
            pass


def _duration(seconds: float) -> Any:
    from rclpy.duration import Duration

    return Duration(nanoseconds=int(seconds * 1e9))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``thor-sim-node``: run the simulator node until its duration or SIGINT/SIGTERM.

    Exit codes: 0 done (or stopped), 2 bad parameter, 3 the simulation failed (an extra
    physics model raised, a non-finite state), 4 the graph did not come up in time (or, in
    realtime, the controller did not answer the first tick), 5 the controller was lost and
    the fail-safe ended the flight.
    """
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    args = list(sys.argv if argv is None else ["thor-sim-node", *argv])
    stop = {"flag": False}

    def _stop(_signum: int, _frame: Any) -> None:
        stop["flag"] = True

    if not schedule_or_say_why("thor-sim-node"):
        return 2
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    node: SimNode | None = None
    code = 0
    try:
        try:
            node = SimNode()
            freeze_startup_objects()
            usage = ProcessUsage()  # imports and start-up excluded
        except (ParameterError, ValueError, FileNotFoundError, ExtraPhysicsError, SimulationError) as exc:
            print(f"thor-sim-node: {exc}", file=sys.stderr)
            return 2
        executor = EventsExecutor()
        executor.add_node(node)
        should_stop: StopFlag = lambda: stop["flag"]  # noqa: E731
        log = node.get_logger()
        if not wait_for_graph(node, executor, should_stop):
            if not stop["flag"]:
                print(f"thor-sim-node: the graph did not come up within start_timeout_s = "
                      f"{node.cfg.start_timeout_s} s (controller and subscribers)", file=sys.stderr)
                code = 4
        elif not node.lockstep and not wait_for_first_command(node, executor, should_stop):
            if not stop["flag"]:
                print(f"thor-sim-node: the controller did not answer the first tick within start_timeout_s = "
                      f"{node.cfg.start_timeout_s} s; sim time was not started", file=sys.stderr)
                code = 4
        else:
            log.info(f"{node.cfg.mode} run of {node.cfg.vehicle}, {node.cfg.duration_s} s")
            try:
                run_flight(node, executor, should_stop)
            except (ExtraPhysicsError, SimulationError) as exc:
                print(f"thor-sim-node: simulation stopped at t = {node.core.sim.t:.3f} s: {exc}",
                      file=sys.stderr)
                code = 3
            if code == 0 and node.lost_at_ns is not None:
                print(f"thor-sim-node: controller lost at t = {node.lost_at_ns * 1e-9:.3f} s ({node.lost_reason}); "
                      f"fail-safe: motors cut, flight ended at t = {node.core.sim.t:.3f} s", file=sys.stderr)
                code = 5
            flush_publishers(node)
        summary = {**node.summary(), **usage.figures()}
        print("thor_sim summary " + json.dumps(summary), flush=True)
        if node.cfg.summary_file:
            with open(node.cfg.summary_file, "w", encoding="utf-8") as f:
                json.dump(summary, f, indent=1)
        return code
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
