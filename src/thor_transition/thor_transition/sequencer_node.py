"""Sequencer node ``thor_sequencer``: the forward-transition state machine (Secs. 3.2-3.4) in ROS.

A thin adapter around :class:`thor_transition.sequencer.FtSequencer` (HOVER -> FT_A -> FT_B ->
CRUISE, ABORT). It reads the gyro (``/thor/imu``) and the mocap pose (``/thor/mocap/pose``),
computes on every simulator tick (``/thor/sim/tick``: the tick names the sensor samples it
follows, so in lockstep the setpoint of a seed is the same run after run) and publishes

* ``/thor/mode`` (``std_msgs/String``, latched): the phase, at start and on change;
* ``/thor/sequencer/setpoint`` (``sensor_msgs/JointState`` of named values,
  :class:`thor_msgs_py.convert.PhaseSetpoint`): phase, attitude target, body-rate setpoint,
  yaw-rate target, wing angle, altitude, cruise heading — one message per tick, stamped
  with it, which the controller node follows (``follow_sequencer:=true``);
* ``/thor/diagnostics``: phase, FT-b choice (yaw_init, t_f), abort reason, refusal, table.

It also listens to the controller's ``/thor/actuators``: once a command has come, a tick
more than ``controller_timeout_s`` of sim time after the newest command means the controller
is gone (killed, hung). Only commands of its own flight (``flight_id``, their
``header.frame_id``) stamped at most ``controller_timeout_s`` after the newest tick count;
ticks of another flight are ignored; both are counted. The node then reports the fault (an error in its log, ``ERROR`` on
``/thor/diagnostics``, ``controller_lost_at_s`` in its summary) and the sequencer goes to its
ABORT safe mode (``abort_reason`` ``controller_lost``).

The transition is requested by a message on ``/thor/command/transition`` (``std_msgs/Empty``),
the service ``/thor/sequencer/request_transition`` (``std_srvs/Trigger``, answered with the
reason of a refusal), or the ``request_transition_at_s`` parameter (sim time). A missing,
corrupt or stale FT-b table (``thor-ft-tables check``) refuses every request: logged, and the
craft stays in HOVER.

:class:`SequencerLoop` (no ROS use) holds the samples and the pending tick and calls the
sequencer; :class:`SequencerNode` only converts messages.
"""
from __future__ import annotations

import json
import math
import signal
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

import thor_msgs_py.env  # noqa: F401  (DDS stays on this machine; before rclpy)
from thor_dynamics.params import VehicleParams, load_vehicle
from thor_dynamics.scenarios import SensorSnapshot
from thor_msgs_py import convert, names, qos, topics_ext
from thor_msgs_py.convert import PhaseSetpoint, SimTick
from thor_msgs_py.ros_params import ParameterError, ParamSpec
from thor_msgs_py.samples import ActuatorSample, ImuSample, ModeSample, PoseSample

from .sequencer import FtSequencer, FtSetpoint, SequencerConfig, measurement_from_snapshot
from .tables import default_table_path

_D = SequencerConfig()

PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("vehicle", "mini", "vehicle: 'spartan', 'mini' or a YAML path (the table must be built for it)"),
    ParamSpec("table", "", "FT-b table (.npz with its .json); '' = the shipped table of the vehicle "
              "(data/ft_table_<vehicle>.npz)"),
    ParamSpec("target_heading_rad", _D.target_heading_rad, "cruise heading, rad, the PAPER's convention: "
              "0 = north, clockwise positive (pi/2 = east); not ENU", -2 * math.pi, 2 * math.pi),
    ParamSpec("hover_min_s", _D.min_hover_s, "hover with fresh sensors before FT-a starts, s (Sec. 3.4.2: >= 5)",
              5.0, 600.0),
    ParamSpec("ft_a_max_tilt_rad", _D.ft_a_max_tilt_rad, "abort: tilt in FT-a above this, rad", 0.01, 1.5),
    ParamSpec("ft_b_max_attitude_error_rad", _D.ft_b_max_attitude_error_rad,
              "abort: attitude this far from the FT-b reference, rad", 0.01, math.pi),
    ParamSpec("max_altitude_loss_m", _D.max_altitude_loss_m, "abort: this far below the FT start altitude, m",
              0.05, 100.0),
    ParamSpec("ft_a_timeout_s", _D.ft_a_timeout_s, "abort: FT-a (stopping the spin) longer than this, s", 0.5, 60.0),
    ParamSpec("ft_b_timeout_margin_s", _D.ft_b_timeout_margin_s,
              "abort: not within end_attitude_error_rad of q_f by t_f + this, s", 0.05, 30.0),
    ParamSpec("end_attitude_error_rad", _D.end_attitude_error_rad, "FT-b ends (CRUISE) within this of q_f, rad",
              0.01, 1.0),
    ParamSpec("sensor_timeout_s", _D.sensor_timeout_s, "abort in FT-a/FT-b: a sensor sample older than this, s",
              0.005, 5.0),
    ParamSpec("request_transition_at_s", -1.0, "request the transition at this sim time, s (< 0: never; "
              "else by /thor/command/transition or the service)", -1.0, 1e6),
    ParamSpec("request_back_transition_at_s", -1.0, "request the planned back transition cruise -> hover at this "
              "sim time, s (< 0: never; else by /thor/command/back_transition); refused outside CRUISE", -1.0, 1e6),
    ParamSpec("sensor_qos", "best_effort", "reliability of the sensor subscriptions (reliable in lockstep)",
              choices=("best_effort", "reliable")),
    ParamSpec("sensor_wait_s", 0.5, "lockstep: wall time to wait for a tick's sensor samples, s", 0.0, 60.0),
    ParamSpec("summary_file", "", "write a JSON summary (phases, requests, messages) here at exit"),
    ParamSpec("min_subscribers", 0, "readers (the recorders) the setpoint and diagnostics writers must be matched "
              "with, besides the controller on the setpoint, before this node listens to the tick", 0, 100),
    ParamSpec("controller_timeout_s", 0.1, "sim time after the newest /thor/actuators command after which the "
              "controller is taken as lost (fault reported, ABORT safe mode), s", 0.01, 60.0),
    ParamSpec("flight_id", "", "this flight's id (the launcher's): ticks and commands of another flight are "
              "ignored, the setpoints carry it in header.frame_id ('' = none)"),
)


@dataclass(frozen=True)
class SequencerNodeConfig:
    """The sequencer node's parameters, checked (see :data:`PARAMS`; angles rad, times s)."""

    vehicle: str = "mini"
    table: str = ""
    target_heading_rad: float = _D.target_heading_rad
    hover_min_s: float = _D.min_hover_s
    ft_a_max_tilt_rad: float = _D.ft_a_max_tilt_rad
    ft_b_max_attitude_error_rad: float = _D.ft_b_max_attitude_error_rad
    max_altitude_loss_m: float = _D.max_altitude_loss_m
    ft_a_timeout_s: float = _D.ft_a_timeout_s
    ft_b_timeout_margin_s: float = _D.ft_b_timeout_margin_s
    end_attitude_error_rad: float = _D.end_attitude_error_rad
    sensor_timeout_s: float = _D.sensor_timeout_s
    request_transition_at_s: float = -1.0
    request_back_transition_at_s: float = -1.0
    sensor_qos: str = "best_effort"
    sensor_wait_s: float = 0.5
    summary_file: str = ""
    min_subscribers: int = 0
    controller_timeout_s: float = 0.1
    flight_id: str = ""

    def __post_init__(self) -> None:
        specs = {s.name: s for s in PARAMS}
        for f in fields(self):
            specs[f.name].check(getattr(self, f.name))
        try:
            convert.check_flight_id(self.flight_id)
        except ValueError as exc:
            raise ParameterError(f"parameter {exc}") from None

    def sequencer_config(self) -> SequencerConfig:
        """The :class:`SequencerConfig` of these parameters (the rest at their defaults)."""
        return SequencerConfig(
            target_heading_rad=self.target_heading_rad, min_hover_s=self.hover_min_s,
            ft_a_max_tilt_rad=self.ft_a_max_tilt_rad, ft_b_max_attitude_error_rad=self.ft_b_max_attitude_error_rad,
            max_altitude_loss_m=self.max_altitude_loss_m, ft_a_timeout_s=self.ft_a_timeout_s,
            ft_b_timeout_margin_s=self.ft_b_timeout_margin_s, end_attitude_error_rad=self.end_attitude_error_rad,
            sensor_timeout_s=self.sensor_timeout_s)

    def table_path(self) -> Path:
        """The table file: ``table``, or the shipped one of a named vehicle (a YAML vehicle's stem)."""
        if self.table:
            return Path(self.table)
        return default_table_path(Path(self.vehicle).stem if self.vehicle.endswith((".yaml", ".yml")) else self.vehicle)


def phase_setpoint(stamp_ns: int, sp: FtSetpoint) -> PhaseSetpoint:
    """The message-level :class:`PhaseSetpoint` of a sequencer output at ``stamp_ns`` (ns)."""

    def vec(v: Any) -> Any:
        return None if v is None else tuple(float(x) for x in np.asarray(v, dtype=float).reshape(-1))

    cruise = sp.cruise
    return PhaseSetpoint(
        stamp_ns=int(stamp_ns), phase=sp.phase.value, attitude_wxyz=vec(sp.attitude_wxyz),
        body_rate_rad_s=vec(sp.body_rate_rad_s),
        yaw_rate_rad_s=None if sp.yaw_rate_rad_s is None else float(sp.yaw_rate_rad_s),
        wing_angle_rad=float(sp.wing_angle_rad), altitude_m=None if sp.altitude_m is None else float(sp.altitude_m),
        cruise_heading_rad=None if cruise is None else float(cruise.heading_rad),
        cruise_heading_enu_rad=None if cruise is None else float(cruise.heading_enu_rad))


@dataclass(frozen=True)
class RequestResult:
    """Answer to a transition request: accepted, the phase it came in, why it was refused."""

    accepted: bool
    phase: str
    source: str
    reason: str = ""
    t_s: float | None = None


class SequencerLoop:
    """When and with what the sequencer runs (no ROS use).

    Parameters
    ----------
    sequencer : FtSequencer
    request_at_s : float
        Request the transition by itself at this sim time, s; < 0: never.
    """

    def __init__(self, sequencer: FtSequencer, request_at_s: float = -1.0, controller_timeout_s: float = 0.1,
                 back_request_at_s: float = -1.0) -> None:
        self.sequencer = sequencer
        self.back_request_at_s = back_request_at_s
        self.controller_timeout_s = controller_timeout_s
        #: Stamp of the newest controller command (/thor/actuators), ns; None before the first.
        self.command_ns: int | None = None
        #: Sim time the controller was found lost, s (None: it was not).
        self.controller_lost_at_s: float | None = None
        self.snapshot = SensorSnapshot()
        self.request_at_s = request_at_s
        self.pending: SimTick | None = None
        self.pending_since = 0.0
        self.t_s: float | None = None
        self.requests: list[RequestResult] = []
        self.late_ticks = 0
        self.skipped_ticks = 0
        self.computed = 0
        self.last: PhaseSetpoint | None = None
        self.tick_ns: int | None = None  # stamp of the newest tick received
        self.commands_ahead = 0  # commands stamped too far after the newest tick: ignored

    @property
    def mode(self) -> str:
        """Current phase (``/thor/mode``)."""
        return self.sequencer.phase.value

    def on_imu(self, s: ImuSample) -> None:
        self.snapshot.imu = s

    def on_pose(self, s: PoseSample) -> None:
        self.snapshot.pose = s

    def on_command(self, s: ActuatorSample) -> None:
        """A controller command: the controller is alive up to its stamp. One stamped more
        than ``controller_timeout_s`` after the newest tick (a bad clock, a stranger) is
        ignored and counted: it would hide a lost controller for as long."""
        if self.tick_ns is None or s.stamp_ns > self.tick_ns + self.controller_timeout_s * 1e9:
            self.commands_ahead += 1
            return
        if self.command_ns is None or s.stamp_ns > self.command_ns:
            self.command_ns = s.stamp_ns

    def on_tick(self, tick: SimTick, now_s: float) -> None:
        """A new tick; one still pending is dropped (``skipped_ticks``)."""
        if self.pending is not None:
            self.skipped_ticks += 1
        self.pending, self.pending_since = tick, now_s
        if self.tick_ns is None or tick.stamp_ns > self.tick_ns:
            self.tick_ns = tick.stamp_ns

    def ready(self, now_s: float, wait_s: float) -> bool:
        """Whether to compute the pending tick now: it holds the gyro and pose the tick names
        (the magnetometer is not read), the tick is realtime, or it waited ``wait_s``."""
        t = self.pending
        if t is None:
            return False
        snap = self.snapshot
        if not t.lockstep or all(want < 0 or (have is not None and have.stamp_ns >= want)
                                 for want, have in ((t.imu_ns, snap.imu), (t.pose_ns, snap.pose))):
            return True
        if now_s - self.pending_since >= wait_s:
            self.late_ticks += 1
            return True
        return False

    def request(self, source: str) -> RequestResult:
        """Ask the sequencer for the forward transition; refused without a valid table or
        outside HOVER (the reason is in the result and in ``sequencer.status.refusal``)."""
        phase = self.mode
        accepted = self.sequencer.request_transition()
        r = RequestResult(accepted, phase, source, "" if accepted else self.sequencer.status.refusal, self.t_s)
        self.requests.append(r)
        return r

    def request_back(self, source: str) -> RequestResult:
        """Ask the sequencer for the planned back transition (refused outside CRUISE)."""
        phase = self.mode
        accepted = self.sequencer.request_back_transition()
        r = RequestResult(accepted, phase, source, "" if accepted else self.sequencer.status.refusal, self.t_s)
        self.requests.append(r)
        return r

    def compute(self) -> tuple[PhaseSetpoint, bool, RequestResult | None]:
        """Run the sequencer for the pending tick.

        Returns
        -------
        setpoint : PhaseSetpoint
            Stamped with the tick.
        mode_changed : bool
        request : RequestResult or None
            The result of the timed request (``request_at_s``) if it was made at this tick.
        """
        tick = self.pending
        assert tick is not None
        self.pending = None
        t = tick.stamp_ns * 1e-9
        self.t_s = t
        timed = None
        if 0.0 <= self.request_at_s <= t:
            self.request_at_s = -1.0
            timed = self.request("request_transition_at_s")
        if 0.0 <= self.back_request_at_s <= t:
            self.back_request_at_s = -1.0
            timed = self.request_back("request_back_transition_at_s")
        mode = self.mode
        if (self.command_ns is not None and self.controller_lost_at_s is None
                and tick.stamp_ns - self.command_ns > self.controller_timeout_s * 1e9):
            self.controller_lost_at_s = t
            self.sequencer.controller_lost(t, f"no /thor/actuators command since t = {self.command_ns * 1e-9:.3f} s")
        sp = self.sequencer.update(measurement_from_snapshot(t, self.snapshot))
        self.computed += 1
        self.last = phase_setpoint(tick.stamp_ns, sp)
        return self.last, self.mode != mode, timed

    def status_values(self) -> tuple[tuple[str, str], ...]:
        """Key-value pairs for ``/thor/diagnostics``."""
        st = self.sequencer.status

        def f(v: float | None) -> str:
            return "" if v is None else f"{v:.6g}"

        return (("phase", st.phase.value), ("phase_since_s", f(st.phase_since_s)),
                ("yaw_init_rad", f(st.yaw_init_rad)), ("t_f_s", f(st.t_f_s)),
                ("abort_reason", st.abort_reason.value if st.abort_reason else ""), ("safe_stage", st.safe_stage),
                ("refusal", st.refusal), ("transition_requested", str(st.transition_requested)),
                ("table", "ok" if self.sequencer.table is not None else self.sequencer.table_error),
                ("computed", str(self.computed)), ("late_ticks", str(self.late_ticks)),
                ("skipped_ticks", str(self.skipped_ticks)), ("requests", str(len(self.requests))),
                ("controller_lost_at_s", f(self.controller_lost_at_s)),
                ("lowest_altitude_m", f(st.lowest_altitude_m)))


def build_sequencer(cfg: SequencerNodeConfig, p: VehicleParams | None = None) -> FtSequencer:
    """The sequencer of ``cfg``; without a valid table it refuses every request (stays in HOVER)."""
    p = load_vehicle(cfg.vehicle) if p is None else p
    return FtSequencer.from_table_file(p, cfg.table_path(), cfg.sequencer_config())


# =======================================================================================
# The ROS side

from rclpy.node import Node  # noqa: E402  (after thor_msgs_py.env)
from std_srvs.srv import Trigger  # noqa: E402

from thor_msgs_py.ros_params import declare_all  # noqa: E402


class SequencerNode(Node):
    """ROS adapter of :class:`SequencerLoop` (node name ``thor_sequencer``).

    Parameters
    ----------
    cfg : SequencerNodeConfig, optional
        Instead of the ROS parameters (in-process tests).
    sequencer : FtSequencer, optional
        Use this one instead of building it from ``cfg``.
    **node_kwargs
        Passed to :class:`rclpy.node.Node`.
    """

    def __init__(self, cfg: SequencerNodeConfig | None = None, sequencer: FtSequencer | None = None,
                 **node_kwargs: Any) -> None:
        super().__init__(topics_ext.NODE_SEQUENCER, **node_kwargs)
        if cfg is None:
            cfg = SequencerNodeConfig(**declare_all(self, PARAMS))
        self.cfg = cfg
        seq = build_sequencer(cfg) if sequencer is None else sequencer
        self.loop = SequencerLoop(seq, cfg.request_transition_at_s, cfg.controller_timeout_s,
                                  cfg.request_back_transition_at_s)
        if seq.table is None:
            self.get_logger().error(f"no valid FT table, every transition request will be refused and the craft "
                                    f"stays in HOVER: {seq.table_error}")
        self.published: dict[str, int] = {}
        self._wall0 = time.monotonic()
        self._pubs = {t: self.create_publisher(convert.topic_class(t), t, qos.publisher_qos(t))
                      for t in (names.TOPIC_MODE, topics_ext.TOPIC_SEQUENCER_SETPOINT, topics_ext.TOPIC_DIAGNOSTICS)}
        sensor_qos = qos.SENSOR_SUB_RELIABLE if cfg.sensor_qos == "reliable" else qos.SENSOR_SUB
        sub = self.create_subscription
        # Raw, decoded by the project's codec, as the controller node does (docs/nodes.md, "On the wire").
        self.bad_messages: dict[str, int] = {}
        self._flight = convert.flight_key(cfg.flight_id)
        self.command_codec = convert.CommandCodec(cfg.flight_id)
        self.foreign: dict[str, int] = {}  # ticks and commands of another flight, ignored
        for topic, store, profile in ((names.TOPIC_IMU, self.loop.on_imu, sensor_qos),
                                      (names.TOPIC_MOCAP_POSE, self.loop.on_pose, sensor_qos)):
            sub(convert.topic_class(topic), topic, self._raw_handler(topic, store), profile, raw=True)
        sub(convert.topic_class(names.TOPIC_ACTUATORS), names.TOPIC_ACTUATORS,
            convert.raw_handler(names.TOPIC_ACTUATORS, self._on_command, self.bad_messages,
                                self.get_logger().error, decode=self.command_codec.decode), qos.COMMAND, raw=True)
        # The tick once this node's writers are matched with the recorders (as the controller
        # node does, docs/nodes.md "Parameters"): what it publishes before would go unrecorded.
        self._tick_sub: Any = None
        self._subscribe_tick_when_matched()
        sub(convert.topic_class(topics_ext.TOPIC_TRANSITION_REQUEST), topics_ext.TOPIC_TRANSITION_REQUEST,
            self._on_request_msg, qos.COMMAND)
        sub(convert.topic_class(topics_ext.TOPIC_BACK_TRANSITION_REQUEST), topics_ext.TOPIC_BACK_TRANSITION_REQUEST,
            self._on_back_request_msg, qos.COMMAND)
        self.create_service(Trigger, topics_ext.SERVICE_REQUEST_TRANSITION, self._on_trigger)
        self._mode = self.loop.mode
        self.mode_log: list[tuple[int, str]] = []  # (stamp ns, mode) as published on /thor/mode
        self._publish_mode(0)
        self._next_diag_ns = 0
        self.create_timer(0.01, self._poll)

    def _writers_matched(self) -> bool:
        """:func:`thor_msgs_py.qos.writers_matched`: setpoint (the controller too) and
        diagnostics writers with ``min_subscribers`` readers; the mode is latched."""
        need = self.cfg.min_subscribers
        return need == 0 or qos.writers_matched(
            self._pubs, {topics_ext.TOPIC_SEQUENCER_SETPOINT: need + 1, topics_ext.TOPIC_DIAGNOSTICS: need})

    def _subscribe_tick_when_matched(self) -> None:
        if self._tick_sub is None and self._writers_matched():
            self._tick_sub = self.create_subscription(
                convert.topic_class(topics_ext.TOPIC_SIM_TICK), topics_ext.TOPIC_SIM_TICK,
                self._raw_handler(topics_ext.TOPIC_SIM_TICK, self._on_tick), qos.COMMAND, raw=True)

    def _publish(self, topic: str, sample: Any) -> None:
        msg = convert.to_msg(sample)
        if topic == topics_ext.TOPIC_SEQUENCER_SETPOINT:
            msg.header.frame_id = self.cfg.flight_id  # the follower takes its own flight's only
        self._pubs[topic].publish(msg)
        self.published[topic] = self.published.get(topic, 0) + 1

    def _count_foreign(self, what: str) -> None:
        n = self.foreign[what] = self.foreign.get(what, 0) + 1
        if n == 1:
            self.get_logger().warning(f"ignoring {what} of another flight (this flight: {self.cfg.flight_id!r})")

    def _on_command(self, decoded: tuple[ActuatorSample, str]) -> None:
        sample, frame_id = decoded
        if self.cfg.flight_id and frame_id != self.cfg.flight_id:
            self._count_foreign("commands")
            return
        self.loop.on_command(sample)
        self._poll()

    def _publish_mode(self, stamp_ns: int) -> None:
        self.mode_log.append((stamp_ns, self._mode))
        self._publish(names.TOPIC_MODE, ModeSample(stamp_ns, self._mode))

    def _raw_handler(self, topic: str, store: Callable[[Any], None]) -> Callable[[bytes], None]:
        """Decode, store, poll; a malformed payload is dropped, counted, logged once."""
        def store_and_poll(sample: Any) -> None:
            store(sample)
            self._poll()
        return convert.raw_handler(topic, store_and_poll, self.bad_messages, self.get_logger().error)

    def _on_tick(self, tick: SimTick) -> None:
        if self._flight and tick.flight != self._flight:
            self._count_foreign("ticks")
            return
        self.loop.on_tick(tick, time.monotonic())

    def _log_request(self, r: RequestResult) -> None:
        when = "" if r.t_s is None else f" at t = {r.t_s:.3f} s"
        if r.accepted:
            self.get_logger().info(f"transition request ({r.source}) accepted in {r.phase}{when}")
        else:
            self.get_logger().warning(f"transition request ({r.source}) refused in {r.phase}{when}: {r.reason}")

    def _request(self, source: str) -> RequestResult:
        r = self.loop.request(source)
        self._log_request(r)
        return r

    def _on_request_msg(self, _msg: Any) -> None:
        self._request("topic")

    def _on_back_request_msg(self, _msg: Any) -> None:
        r = self.loop.request_back("topic")
        self._log_request(r)

    def _on_trigger(self, _request: Any, response: Any) -> Any:
        r = self._request("service")
        response.success = r.accepted
        response.message = "accepted" if r.accepted else r.reason
        return response

    def _poll(self) -> None:
        self._subscribe_tick_when_matched()
        if not self.loop.ready(time.monotonic(), self.cfg.sensor_wait_s):
            return
        lost_before = self.loop.controller_lost_at_s
        sp, changed, timed = self.loop.compute()
        if timed is not None:
            self._log_request(timed)
        if lost_before is None and self.loop.controller_lost_at_s is not None:
            self.get_logger().error(f"controller lost at t = {self.loop.controller_lost_at_s:.3f} s: no "
                                    f"/thor/actuators command for {self.cfg.controller_timeout_s} s of sim time")
            self._next_diag_ns = 0  # the fault on /thor/diagnostics now
        if changed:
            self._mode = self.loop.mode
            self._publish_mode(sp.stamp_ns)
            st = self.loop.sequencer.status
            extra = ""
            if self._mode == "FT_B":
                extra = f": yaw_init {st.yaw_init_rad:+.3f} rad, t_f {st.t_f_s:.3f} s"
            elif self._mode == "ABORT":
                extra = f": {st.abort_reason.value if st.abort_reason else '?'}, safe stage {st.safe_stage}"
            self.get_logger().info(f"phase {self._mode} at t = {sp.stamp_ns * 1e-9:.3f} s{extra}")
        self._publish(topics_ext.TOPIC_SEQUENCER_SETPOINT, sp)
        if sp.stamp_ns >= self._next_diag_ns:
            self._next_diag_ns = sp.stamp_ns + 1_000_000_000
            level = "ERROR" if self.loop.controller_lost_at_s is not None else (
                "WARN" if (self._mode == "ABORT" or self.loop.sequencer.table is None
                           or self.loop.late_ticks or self.loop.skipped_ticks) else "OK")
            self._publish(topics_ext.TOPIC_DIAGNOSTICS,
                          convert.Diagnostic(sp.stamp_ns, topics_ext.NODE_SEQUENCER, level, self._mode,
                                             self.loop.status_values()))

    def summary(self) -> dict[str, Any]:
        """Phases (with their sim times), requests, counters, messages published."""
        st = self.loop.sequencer.status
        return {"node": topics_ext.NODE_SEQUENCER, "published": dict(self.published), "mode": self._mode,
                "bad_messages": dict(self.bad_messages),
                "modes": [[t * 1e-9, m] for t, m in self.mode_log], "history": [[t, m] for t, m in st.history], "yaw_init_rad": st.yaw_init_rad, "t_f_s": st.t_f_s,
                "abort_reason": st.abort_reason.value if st.abort_reason else None,
                "controller_lost_at_s": self.loop.controller_lost_at_s,
                "ft_start_altitude_m": st.ft_start_altitude_m, "bt_start_altitude_m": st.bt_start_altitude_m,
                "lowest_altitude_m": st.lowest_altitude_m,
                "table_error": self.loop.sequencer.table_error,
                "requests": [{"accepted": r.accepted, "phase": r.phase, "source": r.source, "reason": r.reason,
                              "t_s": r.t_s} for r in self.loop.requests],
                "computed": self.loop.computed, "late_ticks": self.loop.late_ticks,
                "skipped_ticks": self.loop.skipped_ticks, "commands_ahead": self.loop.commands_ahead,
                "foreign": dict(self.foreign), "flight_id": self.cfg.flight_id,
                "wall_time_s": time.monotonic() - self._wall0}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry points ``sequencer_node`` / ``thor-sequencer-node``: run until SIGINT/SIGTERM.

    Exit codes: 0 stopped, 2 bad parameter or vehicle.
    """
    from thor_msgs_py.node_main import spin_until_signalled

    return spin_until_signalled("thor-sequencer-node", "thor_sequencer", SequencerNode, (ParameterError, ValueError, FileNotFoundError), argv)

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
