"""Controller node ``thor_controller``: wraps a pure ``Controller`` object in ROS.

The controller is any object of the protocol of :class:`thor_dynamics.scenarios.Controller`
(attribute ``mode``, ``update(t, sensors, dt_s) -> command (6,)``), built by a factory named
by import path in the ``controller`` parameter (``"package.module:factory"``, called as
``factory(params, model_options, x0)`` like ``Scenario.controller``); the default ``""`` is
the scenario's own (today the omega lock of Eq. (22), :class:`OmegaLockController`).

:class:`ControlLoop` (no ROS) holds the latest sensor samples and the pending tick and
decides when to compute; :class:`ControllerNode` converts messages and publishes
``/thor/actuators`` (stamped with the tick), ``/thor/mode`` (latched, on change),
``/thor/setpoint/body_rate`` (on change, when the controller exposes a setpoint) and
``/thor/diagnostics`` (1 Hz of sim time); a message on ``/thor/command/transition`` calls
``controller.request_transition()`` where the controller has one (the FT sequencer).

Following the sequencer node (``follow_sequencer:=true``, docs/nodes.md "The sequencer
node"): the FT sequencer runs in its own node (``thor_transition.sequencer_node``), and this
node follows the :class:`~thor_msgs_py.convert.PhaseSetpoint` it publishes on
``/thor/sequencer/setpoint`` with :class:`PhaseFollower` (thor_control's hover, FT-a and
cruise controllers, one per phase) or a factory's object with ``set_phase_setpoint``. The
mode is then the sequencer's: this node does not publish ``/thor/mode``. In lockstep a tick
is computed once the sequencer's setpoint for it is there too, and the tick is subscribed
only once the sequencer publishes (so the simulator starts the flight with it up).

Lockstep (docs/nodes.md): on a :class:`~thor_msgs_py.convert.SimTick` the loop waits until it
holds the sensor samples the tick names (at most ``sensor_wait_s`` of wall time, then it
computes with what it has and counts a late tick), so that the same seed gives the same
commands run after run. In realtime (``tick.lockstep`` false) it computes at once.

With a ``flight_id`` (the launcher's), the commands carry it in ``header.frame_id``
(:class:`thor_msgs_py.convert.CommandCodec`), and ticks and sequencer setpoints of another
flight are ignored and counted (``foreign`` in the summary).
"""
from __future__ import annotations

import json
import math
import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

import thor_msgs_py.env  # noqa: F401  (DDS stays on this machine; before rclpy)
from thor_dynamics.imports import import_callable
from thor_dynamics.model import GROUND_EFFECT_FORMS, ModelOptions
from thor_dynamics.params import VehicleParams, load_vehicle
from thor_dynamics.scenarios import Controller, OmegaLockController, SensorSnapshot
from thor_dynamics.sim_node import find_scenario, scenario_start
from thor_msgs_py import convert, names, qos, topics_ext
from thor_msgs_py.convert import BodyRateSetpoint, PhaseSetpoint, SimTick
from thor_msgs_py.ros_params import ParameterError, ParamSpec
from thor_msgs_py.samples import ActuatorSample, ImuSample, MagSample, ModeSample, PoseSample

PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("vehicle", "spartan", "vehicle: 'spartan', 'mini' or a YAML path (as the simulator's)"),
    ParamSpec("scenario", "hover", "scenario: its controller, schedule and start (as the simulator's)"),
    ParamSpec("controller", "", "controller factory 'package.module:factory', called as "
              "factory(params, model_options, x0); '' = the scenario's own"),
    ParamSpec("disable", (), "model effects switched off (passed to the factory in ModelOptions)"),
    ParamSpec("ground_effect", "cheeseman_bennett", "ground-effect form (ModelOptions)",
              choices=tuple(GROUND_EFFECT_FORMS)),
    ParamSpec("control_rate_hz", 250.0, "nominal control rate, Hz (dt of the first tick)", 1.0, 1000.0),
    ParamSpec("sensor_qos", "best_effort", "reliability of the sensor subscriptions",
              choices=("best_effort", "reliable")),
    ParamSpec("sensor_wait_s", 0.5, "lockstep: wall time to wait for a tick's sensor samples, s", 0.0, 60.0),
    ParamSpec("summary_file", "", "write a JSON summary (messages published) here at exit"),
    ParamSpec("follow_sequencer", False, "follow the sequencer node's /thor/sequencer/setpoint (PhaseFollower, "
              "or the 'controller' factory's object with set_phase_setpoint) instead of running a sequencer here"),
    ParamSpec("sequencer_min_subscribers", 1, "follow_sequencer: subscribers besides this node (the recorders) "
              "/thor/sequencer/setpoint needs before this node listens to the tick", 0, 100),
    ParamSpec("min_subscribers", 0, "readers (the recorders) each writer of this node must be matched with, "
              "besides the simulator on /thor/actuators, before this node listens to the tick", 0, 100),
    ParamSpec("flight_id", "", "this flight's id (the launcher's): sent in the commands' header.frame_id; "
              "ticks and setpoints of another flight are ignored ('' = none)"),
)


@dataclass(frozen=True)
class ControllerNodeConfig:
    """The controller node's parameters, checked (see :data:`PARAMS`)."""

    vehicle: str = "spartan"
    scenario: str = "hover"
    controller: str = ""
    disable: tuple[str, ...] = ()
    ground_effect: str = "cheeseman_bennett"
    control_rate_hz: float = 250.0
    sensor_qos: str = "best_effort"
    sensor_wait_s: float = 0.5
    summary_file: str = ""
    follow_sequencer: bool = False
    sequencer_min_subscribers: int = 1
    min_subscribers: int = 0
    flight_id: str = ""

    def __post_init__(self) -> None:
        for spec in PARAMS:
            spec.check(getattr(self, spec.name))
        find_scenario(self.scenario)
        try:
            convert.check_flight_id(self.flight_id)
        except ValueError as exc:
            raise ParameterError(f"parameter {exc}") from None

    def model_options(self) -> ModelOptions:
        """The :class:`ModelOptions` passed to the factory."""
        return ModelOptions.from_spec(",".join(self.disable), self.ground_effect)


def load_factory(spec: str) -> Callable[[VehicleParams, ModelOptions, np.ndarray], Controller]:
    """Import a controller factory ``package.module:callable``.

    Raises
    ------
    ValueError
        Naming the spec and what is wrong (form, module, attribute, not callable).
    """
    return import_callable(spec, "controller", ValueError, "factory")  # type: ignore[no-any-return]


def build_controller(cfg: ControllerNodeConfig, p: VehicleParams | None = None) -> Controller:
    """The controller of ``cfg``: the factory's, or the scenario's own (omega lock)."""
    p = load_vehicle(cfg.vehicle) if p is None else p
    sc = find_scenario(cfg.scenario)
    opts = cfg.model_options()
    x0, preload = scenario_start(p, sc, opts)
    if cfg.follow_sequencer:
        ctrl = load_factory(cfg.controller)(p, opts, x0) if cfg.controller else PhaseFollower.build(p, opts, x0)
        if not callable(getattr(ctrl, "set_phase_setpoint", None)):
            raise ValueError(f"controller {cfg.controller!r}: follow_sequencer needs an object with "
                             "set_phase_setpoint(PhaseSetpoint)")
    elif cfg.controller:
        ctrl = load_factory(cfg.controller)(p, opts, x0)
    elif sc.controller is not None:
        ctrl = sc.controller(p, opts, x0)
    else:
        ctrl = OmegaLockController(p, sc.schedule, preload)
    if not isinstance(getattr(ctrl, "mode", None), str) or not callable(getattr(ctrl, "update", None)):
        raise ValueError(f"controller {cfg.controller or cfg.scenario!r}: the factory's result has no "
                         "'mode' string or no 'update' method (the Controller protocol)")
    return ctrl


def _same_values(a: Sequence[float], b: Sequence[float]) -> bool:
    """Element-wise equal, NaN equal to NaN (a setpoint's free axes)."""
    return len(a) == len(b) and all(x == y or (x != x and y != y) for x, y in zip(a, b))


def body_rate_setpoint(controller: Any, t: float) -> tuple[float, float, float] | None:
    """The controller's body-rate setpoint (rad/s, NaN on free axes), if it exposes one.

    A controller may offer ``body_rate_setpoint(t) -> (3,)``, or a ``last_setpoint`` with
    ``body_rate_rad_s`` / ``yaw_rate_rad_s`` (thor_transition's ``FtSetpoint``); for the
    omega lock the z setpoint is read from its schedule (Eq. 22 controls omega_z only).
    """
    fn = getattr(controller, "body_rate_setpoint", None)
    if callable(fn):
        v = tuple(float(x) for x in fn(t))
        return (v[0], v[1], v[2])
    last = getattr(controller, "last_setpoint", None)  # thor_transition's FtFlightController
    if last is not None:
        rates = getattr(last, "body_rate_rad_s", None)
        if rates is not None:
            return (float(rates[0]), float(rates[1]), float(rates[2]))
        wz = getattr(last, "yaw_rate_rad_s", None)
        return None if wz is None else (math.nan, math.nan, float(wz))
    if isinstance(controller, OmegaLockController):
        sp = controller.schedule(t, controller.p)
        if sp.throttle is not None:
            return None
        wz = controller.p.control.omega_z_target_rad_s if sp.omega_z_rad_s is None else sp.omega_z_rad_s
        return (math.nan, math.nan, float(wz))
    return None


def _quat_mul(a: Any, b: Any) -> np.ndarray:
    aw, ax, ay, az = (float(v) for v in a)
    bw, bx, by, bz = (float(v) for v in b)
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


class PhaseFollower:
    """Follows the FT sequencer's :class:`PhaseSetpoint` with thor_control's controllers.

    A :class:`~thor_dynamics.scenarios.Controller` (``mode`` = the phase of the newest
    setpoint, ``update``) with ``set_phase_setpoint``. One pure controller per phase, handed
    over as :class:`thor_control.ft_a.HoverThenFtA` does:

    * HOVER: the hover controller (omega lock of Eq. (22), position hold, collective);
    * FT_A (Sec. 3.2): :class:`~thor_control.ft_a.FtAController` (body z up, yaw rate 0,
      wings to the cruise angle, the altitude of its start), from the hover's wing angle;
    * FT_B (Sec. 3.3): :class:`~thor_control.ft_b.FtBRateFollower` on the table's rates
      (feed-forward) and the sequencer's reference attitude (the follower the headless
      transition flight uses, ``thor_control.flight``); without one, the FT-a cascade with
      the rates plus ``k_attitude_per_s`` times the attitude error;
    * CRUISE: a :class:`~thor_control.cruise.CruiseController` built at the hand-over,
      course the target heading (ENU), altitude the one of the hand-over;
    * ABORT: ``LEVEL`` (an attitude target, no spin): the FT-a cascade on its own upright
      target; ``RESPIN`` (a yaw-rate target): the hover controller again.

    Before the first setpoint it hovers.

    Parameters
    ----------
    p : VehicleParams
    hover : Controller
        HOVER (and RESPIN) controller.
    ft_a : thor_control.ft_a.FtAController
    cruise_factory : callable (heading_enu_rad, altitude_m) -> Controller
    k_attitude_per_s : float
        FT-b attitude-error gain, 1/s.
    """

    def __init__(self, p: VehicleParams, hover: Controller, ft_a: Any,
                 cruise_factory: Callable[[float, float], Controller], k_attitude_per_s: float = 4.0,
                 ft_b: Any = None) -> None:
        self.p = p
        self.hover, self.ft_a, self.cruise_factory = hover, ft_a, cruise_factory
        self.ft_b = ft_b
        self.k_attitude_per_s = k_attitude_per_s
        self.cruise: Controller | None = None
        self.setpoint: PhaseSetpoint | None = None
        self.active = "hover"
        self._last_u: np.ndarray | None = None
        self.handovers: list[tuple[float, str]] = []

    @classmethod
    def build(cls, p: VehicleParams, opts: ModelOptions, x0: np.ndarray) -> "PhaseFollower":
        """The followers for ``p`` (THOR-Mini: FT-a needs the collective servo), from the start ``x0``."""
        from thor_control.cruise import CruiseConfig, CruiseController
        from thor_control.ft_a import FtAController
        from thor_control.ft_b import FtBRateFollower
        from thor_control.hover import hover_controller_factory

        hover = hover_controller_factory(position_sp_m=(float(x0[0]), float(x0[1]), float(x0[2])))(p, opts, x0)

        def cruise(heading_enu_rad: float, altitude_m: float) -> Controller:
            return CruiseController(p, CruiseConfig(course_sp_rad=heading_enu_rad, altitude_sp_m=altitude_m))

        return cls(p, hover, FtAController(p), cruise, ft_b=FtBRateFollower(p))

    @property
    def mode(self) -> str:
        """The sequencer's phase (HOVER before its first setpoint)."""
        return "HOVER" if self.setpoint is None else self.setpoint.phase

    def set_phase_setpoint(self, sp: PhaseSetpoint) -> None:
        """The setpoint to follow from now on."""
        self.setpoint = sp

    def _choose(self, t: float, sensors: Any) -> str:
        sp = self.setpoint
        if sp is None or sp.phase == "HOVER":
            return "hover"
        if sp.phase == "FT_B" and self.ft_b is not None:
            return "ft_b"
        if sp.phase in ("FT_A", "FT_B"):
            return "ft_a"
        if sp.phase == "CRUISE":
            return "cruise"
        return "ft_a" if sp.attitude_wxyz is not None else "hover"  # ABORT: LEVEL / RESPIN

    def update(self, t: float, sensors: Any, dt_s: float) -> np.ndarray:
        """Command (6,) for ``[t, t + dt_s)`` following the newest setpoint."""
        sp = self.setpoint
        if self.ft_b is not None:
            self.ft_b.observe(sensors)  # its attitude/velocity estimates stay warm in every phase
        want = self._choose(t, sensors)
        if want != self.active:
            if want == "ft_a" and self.active == "hover" and self._last_u is not None:
                self.ft_a.start_from_wing_angle(float(self._last_u[4]))
            if want == "cruise":
                z = float(sensors.pose.position_m[2]) if sensors.pose is not None else 0.0
                heading = sp.cruise_heading_enu_rad if sp is not None and sp.cruise_heading_enu_rad is not None else 0.0
                self.cruise = self.cruise_factory(heading, z)
            self.active = want
            self.handovers.append((t, want))
        if want == "ft_b":
            assert sp is not None
            rates = None if sp.body_rate_rad_s is None else np.nan_to_num(np.asarray(sp.body_rate_rad_s, dtype=float))
            u = self.ft_b.update(t, sensors, sp.attitude_wxyz, rates, dt_s, sp.wing_angle_rad, sp.altitude_m)
        elif want == "ft_a":
            self.ft_a.set_rate_setpoint(self._ft_b_rates(sensors) if sp is not None and sp.phase == "FT_B" else None)
            u = self.ft_a.update(t, sensors, dt_s)
        elif want == "cruise":
            assert self.cruise is not None
            u = self.cruise.update(t, sensors, dt_s)
        else:
            u = self.hover.update(t, sensors, dt_s)
        self._last_u = np.asarray(u, dtype=float)
        return self._last_u

    def _ft_b_rates(self, sensors: Any) -> np.ndarray | None:
        sp = self.setpoint
        assert sp is not None
        w = np.zeros(3) if sp.body_rate_rad_s is None else np.nan_to_num(np.asarray(sp.body_rate_rad_s, dtype=float))
        if sp.attitude_wxyz is not None and sensors.pose is not None:
            q = np.asarray(sensors.pose.quaternion_wxyz, dtype=float)
            e = _quat_mul((q[0], -q[1], -q[2], -q[3]), sp.attitude_wxyz)
            w = w + self.k_attitude_per_s * 2.0 * math.copysign(1.0, float(e[0])) * e[1:]
        return w if np.all(np.isfinite(w)) else None

    @property
    def status(self) -> Any:
        """The active controller's status."""
        ctrl = {"hover": self.hover, "ft_a": self.ft_a, "ft_b": self.ft_b, "cruise": self.cruise}[self.active]
        return getattr(ctrl, "status", None)


class ControlLoop:
    """When and with what the controller runs (no ROS).

    Parameters
    ----------
    controller : Controller
    nominal_dt_s : float
        dt of the first tick, s (later ticks: the difference of the tick stamps).
    follow_setpoint : bool
        The controller follows the sequencer node (``set_phase_setpoint``): in lockstep a
        tick also waits for the setpoint stamped with it (:meth:`on_phase_setpoint`).
    """

    def __init__(self, controller: Controller, nominal_dt_s: float, follow_setpoint: bool = False) -> None:
        self.controller = controller
        self.follow_setpoint = follow_setpoint
        self.phase_setpoint: PhaseSetpoint | None = None
        self.snapshot = SensorSnapshot()
        self.nominal_dt_s = nominal_dt_s
        self.pending: SimTick | None = None
        self.pending_since = 0.0
        self.last_tick_ns: int | None = None
        self.late_ticks = 0
        self.skipped_ticks = 0
        self.computed = 0

    def on_imu(self, s: ImuSample) -> None:
        self.snapshot.imu = s

    def on_mag(self, s: MagSample) -> None:
        self.snapshot.mag = s

    def on_pose(self, s: PoseSample) -> None:
        self.snapshot.pose = s

    def on_phase_setpoint(self, s: PhaseSetpoint) -> None:
        """The sequencer's setpoint; a newer one replaces it."""
        if self.phase_setpoint is None or s.stamp_ns >= self.phase_setpoint.stamp_ns:
            self.phase_setpoint = s

    def on_tick(self, tick: SimTick, now_s: float) -> None:
        """A new tick; a tick still pending is dropped (counted in ``skipped_ticks``)."""
        if self.pending is not None:
            self.skipped_ticks += 1
        self.pending, self.pending_since = tick, now_s

    def has_announced(self) -> bool:
        """Whether the snapshot holds every sample the pending tick names."""
        t = self.pending
        if t is None:
            return False
        snap = self.snapshot
        if self.follow_setpoint and (self.phase_setpoint is None or self.phase_setpoint.stamp_ns < t.stamp_ns):
            return False
        return all(want < 0 or (have is not None and have.stamp_ns >= want)
                   for want, have in ((t.imu_ns, snap.imu), (t.mag_ns, snap.mag), (t.pose_ns, snap.pose)))

    def ready(self, now_s: float, wait_s: float) -> bool:
        """Whether to compute the pending tick now (samples there, realtime, or waited enough)."""
        t = self.pending
        if t is None:
            return False
        if not t.lockstep or self.has_announced():
            return True
        if now_s - self.pending_since >= wait_s:
            self.late_ticks += 1
            return True
        return False

    def compute(self) -> tuple[ActuatorSample, bool]:
        """Run the controller for the pending tick.

        Returns
        -------
        command : ActuatorSample
            Stamped with the tick (the simulator matches it by stamp).
        mode_changed : bool
            Whether ``controller.mode`` changed in this update.
        """
        tick = self.pending
        assert tick is not None
        self.pending = None
        dt = (self.nominal_dt_s if self.last_tick_ns is None
              else (tick.stamp_ns - self.last_tick_ns) / 1e9)
        self.last_tick_ns = tick.stamp_ns
        mode = self.controller.mode
        if self.follow_setpoint and self.phase_setpoint is not None:
            self.controller.set_phase_setpoint(self.phase_setpoint)  # type: ignore[attr-defined]
        u = np.asarray(self.controller.update(tick.stamp_ns * 1e-9, self.snapshot, dt), dtype=float)
        self.computed += 1
        return ActuatorSample(tick.stamp_ns, tuple(u.reshape(-1).tolist())), self.controller.mode != mode


# =======================================================================================
# The ROS side

from rclpy.node import Node  # noqa: E402  (after thor_msgs_py.env)

from thor_msgs_py.ros_params import declare_all  # noqa: E402


class ControllerNode(Node):
    """ROS adapter of :class:`ControlLoop` (node name ``thor_controller``).

    Parameters
    ----------
    cfg : ControllerNodeConfig, optional
        Instead of the ROS parameters (in-process tests).
    controller : Controller, optional
        Use this object instead of building one from ``cfg``.
    **node_kwargs
        Passed to :class:`rclpy.node.Node`.
    """

    def __init__(self, cfg: ControllerNodeConfig | None = None, controller: Controller | None = None,
                 **node_kwargs: Any) -> None:
        super().__init__(topics_ext.NODE_CONTROLLER, **node_kwargs)
        if cfg is None:
            cfg = ControllerNodeConfig(**declare_all(self, PARAMS))
        self.cfg = cfg
        ctrl = build_controller(cfg) if controller is None else controller
        self.loop = ControlLoop(ctrl, 1.0 / cfg.control_rate_hz, follow_setpoint=cfg.follow_sequencer)
        self.published: dict[str, int] = {}
        self._wall0 = time.monotonic()
        self._flight = convert.flight_key(cfg.flight_id)
        self.command_codec = convert.CommandCodec(cfg.flight_id)
        self.foreign: dict[str, int] = {}  # ticks and setpoints of another flight, ignored
        self._pubs = {t: self.create_publisher(convert.topic_class(t), t, qos.publisher_qos(t))
                      for t in (names.TOPIC_ACTUATORS, names.TOPIC_MODE,
                                topics_ext.TOPIC_SETPOINT_BODY_RATE, topics_ext.TOPIC_DIAGNOSTICS)}
        self._send_command = convert.raw_publish(self._pubs[names.TOPIC_ACTUATORS])  # once a tick
        sensor_qos = qos.SENSOR_SUB_RELIABLE if cfg.sensor_qos == "reliable" else qos.SENSOR_SUB
        sub = self.create_subscription
        # Sensors and the tick arrive raw and are decoded by the project's codec
        # (convert.from_wire: ~6 us an IMU sample against ~65 us through rclpy's messages; graph_bench).
        self.bad_messages: dict[str, int] = {}
        for topic, store in ((names.TOPIC_IMU, self.loop.on_imu), (names.TOPIC_MAG, self.loop.on_mag),
                             (names.TOPIC_MOCAP_POSE, self.loop.on_pose)):
            sub(convert.topic_class(topic), topic, self._raw_handler(topic, store), sensor_qos, raw=True)
        self._tick_sub: Any = None
        if cfg.follow_sequencer:
            self._setpoint_sub = sub(convert.topic_class(topics_ext.TOPIC_SEQUENCER_SETPOINT),
                                     topics_ext.TOPIC_SEQUENCER_SETPOINT, self._on_phase_setpoint, qos.COMMAND)
        elif self._writers_matched():
            self._subscribe_tick()
        sub(convert.topic_class(topics_ext.TOPIC_TRANSITION_REQUEST), topics_ext.TOPIC_TRANSITION_REQUEST,
            self._on_transition_request, qos.COMMAND)
        self.transition_requests: list[bool] = []  # accepted or not, in order
        self._mode = ctrl.mode
        if not cfg.follow_sequencer:  # else the sequencer node owns /thor/mode
            self._publish(names.TOPIC_MODE, ModeSample(0, ctrl.mode))
        self._setpoint: tuple[float, ...] | None = None
        self._next_diag_ns = 0
        # A tick whose samples are late is computed when this timer sees the wait is over.
        self.create_timer(0.01, self._poll)

    def _subscribe_tick(self) -> None:
        self._tick_sub = self.create_subscription(
            convert.topic_class(topics_ext.TOPIC_SIM_TICK), topics_ext.TOPIC_SIM_TICK,
            self._raw_handler(topics_ext.TOPIC_SIM_TICK, self._on_tick), qos.COMMAND, raw=True)

    def _raw_handler(self, topic: str, store: Callable[[Any], None]) -> Callable[[bytes], None]:
        """A raw-subscription callback (:func:`thor_msgs_py.convert.raw_handler`): decode,
        store, poll; a malformed payload is dropped, counted in ``bad_messages``, logged once."""
        def store_and_poll(sample: Any) -> None:
            store(sample)
            self._poll()
        return convert.raw_handler(topic, store_and_poll, self.bad_messages, self.get_logger().error)

    def _on_phase_setpoint(self, msg: Any) -> None:
        if self.cfg.flight_id and msg.header.frame_id != self.cfg.flight_id:
            self._count_foreign("setpoints")
            return
        self.loop.on_phase_setpoint(convert.phase_setpoint_from_msg(msg))
        self._poll()

    def _count_foreign(self, what: str) -> None:
        n = self.foreign[what] = self.foreign.get(what, 0) + 1
        if n == 1:
            self.get_logger().warning(f"ignoring {what} of another flight (this flight: {self.cfg.flight_id!r})")

    def _sequencer_up(self) -> bool:
        """follow_sequencer: the sequencer publishes its setpoint and the recorders listen to it."""
        topic = topics_ext.TOPIC_SEQUENCER_SETPOINT
        if not (self.count_publishers(topic) >= 1
                and self.count_subscribers(topic) >= 1 + self.cfg.sequencer_min_subscribers):
            return False
        # and the sequencer itself listens to the tick (it subscribes once its writers are matched)
        sequencers = {(i.node_namespace, i.node_name) for i in self.get_publishers_info_by_topic(topic)}
        on_tick = {(i.node_namespace, i.node_name)
                   for i in self.get_subscriptions_info_by_topic(topics_ext.TOPIC_SIM_TICK)}
        return sequencers <= on_tick

    def _writers_matched(self) -> bool:
        """:func:`thor_msgs_py.qos.writers_matched` with ``min_subscribers`` readers on each
        writer, the simulator too on /thor/actuators; the mode is latched (a reader matched
        late still gets it)."""
        need = self.cfg.min_subscribers
        return need == 0 or qos.writers_matched(self._pubs, {
            t: need + (1 if t == names.TOPIC_ACTUATORS else 0) for t in self._pubs if t != names.TOPIC_MODE})

    def _publish(self, topic: str, sample: Any) -> None:
        if topic == names.TOPIC_ACTUATORS:
            self._send_command(self.command_codec.encode(sample))
        else:
            self._pubs[topic].publish(convert.to_wire(sample))
        self.published[topic] = self.published.get(topic, 0) + 1

    def _on_tick(self, tick: SimTick) -> None:
        if self._flight and tick.flight != self._flight:
            self._count_foreign("ticks")
            return
        self.loop.on_tick(tick, time.monotonic())

    def _on_transition_request(self, _msg: Any) -> None:
        if self.cfg.follow_sequencer:
            return  # the sequencer node takes the request
        request = getattr(self.loop.controller, "request_transition", None)
        accepted = bool(request()) if callable(request) else False
        self.transition_requests.append(accepted)
        if callable(request):
            self.get_logger().info(f"transition request {'accepted' if accepted else 'refused'} "
                                   f"in mode {self.loop.controller.mode}")
        else:
            self.get_logger().warning("transition request ignored: the controller has no request_transition()")

    def _poll(self) -> None:
        if self._tick_sub is None:
            if (self.cfg.follow_sequencer and not self._sequencer_up()) or not self._writers_matched():
                return
            self._subscribe_tick()
        if not self.loop.ready(time.monotonic(), self.cfg.sensor_wait_s):
            return
        command, mode_changed = self.loop.compute()
        if mode_changed:
            self._mode = self.loop.controller.mode
            if not self.cfg.follow_sequencer:
                self._publish(names.TOPIC_MODE, ModeSample(command.stamp_ns, self._mode))
        self._publish(names.TOPIC_ACTUATORS, command)
        sp = body_rate_setpoint(self.loop.controller, command.stamp_ns * 1e-9)
        if sp is not None and (self._setpoint is None or not _same_values(sp, self._setpoint)):
            self._setpoint = sp
            self._publish(topics_ext.TOPIC_SETPOINT_BODY_RATE, BodyRateSetpoint(command.stamp_ns, sp))
        if command.stamp_ns >= self._next_diag_ns:
            self._next_diag_ns = command.stamp_ns + 1_000_000_000
            self._diagnose(command.stamp_ns)

    def _diagnose(self, stamp_ns: int) -> None:
        ctrl = self.loop.controller
        status = getattr(ctrl, "status", None)
        if status is None and isinstance(ctrl, OmegaLockController):
            status = ctrl.pi.status
        values = (("mode", self._mode), ("computed", str(self.loop.computed)),
                  ("late_ticks", str(self.loop.late_ticks)), ("skipped_ticks", str(self.loop.skipped_ticks)),
                  ("transition_requests", str(len(self.transition_requests))),
                  *convert.status_values(status))
        level = "WARN" if self.loop.late_ticks or self.loop.skipped_ticks else "OK"
        self._publish(topics_ext.TOPIC_DIAGNOSTICS,
                      convert.Diagnostic(stamp_ns, topics_ext.NODE_CONTROLLER, level, self._mode, values))

    def summary(self) -> dict[str, Any]:
        """Messages published per topic and the loop's counters."""
        return {"node": topics_ext.NODE_CONTROLLER, "published": dict(self.published),
                "computed": self.loop.computed, "late_ticks": self.loop.late_ticks,
                "skipped_ticks": self.loop.skipped_ticks, "mode": self._mode,
                "bad_messages": dict(self.bad_messages), "foreign": dict(self.foreign),
                "flight_id": self.cfg.flight_id,
                "transition_requests": self.transition_requests,
                "wall_time_s": time.monotonic() - self._wall0}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``thor-controller-node``: run until SIGINT/SIGTERM.

    Exit codes: 0 stopped, 2 bad parameter or controller factory.
    """
    from thor_msgs_py.node_main import spin_until_signalled

    return spin_until_signalled("thor-controller-node", "thor_controller", ControllerNode, (ParameterError, ValueError, FileNotFoundError), argv)

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
