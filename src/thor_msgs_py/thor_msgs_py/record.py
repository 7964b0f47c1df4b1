"""Recorder node ``thor_recorder`` (``thor-record``) and ``thor-bag-recover``.

The recorder subscribes *raw* (the CDR bytes as they arrive, nothing decoded) to every topic
matching its ``topics`` patterns (default ``/thor/**`` and ``/clock``) and writes them with
:meth:`thor_msgs_py.recording.RecordingWriter.write_raw`: a rosbag2 folder (``metadata.yaml``
+ chunked zstd MCAP) or a bare ``.mcap``. A topic is subscribed once a publisher of it is
discovered, with :data:`thor_msgs_py.qos.RECORD_SUB` (best available: reliable and
transient local where every publisher offers it), so it matches the simulator and a
best-effort hardware driver alike.

Log time (parameter ``log_time``): ``header`` (default) takes the message's own stamp
(``header.stamp``, or the time of a ``rosgraph_msgs/Clock``), and for a type without one
(``std_msgs/String`` mode) the newest clock received, or the wall clock if there is none;
so a simulated recording is on sim time like the headless one. The clocks are ``/clock``
and the lockstep tick ``/thor/sim/tick``, whose first value is the sim time, both published
by the simulator before the controller acts on the tick: one stream held back by a repair
(a missed sample) does not hold back the recorder's clock.
``receive`` takes the wall clock at reception (rosbag2's default).

SIGINT/SIGTERM: the recorder takes what is still queued (up to ``drain_s``), then closes
the recording (summary, footer, ``metadata.yaml``). If it is killed instead (SIGKILL), the
recording stays readable by foreign readers (rosbags, the indexed ``mcap`` reader) with every
chunk it finished: a chunk is closed at ``chunk_size`` bytes or ``chunk_period_s`` of wall
time, whichever comes first, and followed by an interim summary; ``metadata.yaml`` is written
at the start and kept up to date (:class:`thor_msgs_py.recording.RecordingWriter`).
``thor-bag-recover PATH`` then rewrites it closed.

Run: ``thor-record --ros-args -p out:=bags/flight -p topics:='["/thor/**", "/clock"]'``.
"""
from __future__ import annotations

import argparse
import fnmatch
import json
import signal
import struct
import sys
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Final

import thor_msgs_py.env  # noqa: F401  (DDS stays on this machine; before rclpy)
from thor_msgs_py import names, qos, topics_ext
from thor_msgs_py.convert import decode_tick, message_class
from thor_msgs_py.node_main import SPIN_BATCH_S, ProcessUsage, freeze_startup_objects, schedule_or_say_why, spin_batch
from thor_msgs_py.recording import RecordingError, RecordingWriter, recover
from thor_msgs_py.ros_params import ParameterError, ParamSpec

#: The recorder's chunks: a SIGKILLed recorder loses the chunk it was building, at most
#: this many uncompressed bytes or :data:`RECORDER_CHUNK_PERIOD_S` of wall time (docs/nodes.md).
RECORDER_CHUNK_SIZE: Final = 256 * 1024
RECORDER_CHUNK_PERIOD_S: Final = 0.25

PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("out", "", "recording to create: a rosbag2 folder, or a bare file ending in .mcap"),
    ParamSpec("topics", ("/thor/**", names.TOPIC_CLOCK),
              "topics to record: exact names, fnmatch patterns, or a prefix ending in '/**'"),
    ParamSpec("chunk_size", RECORDER_CHUNK_SIZE, "uncompressed bytes per MCAP chunk (a killed recorder "
              "loses at most the chunk it was building)", 1024, 1 << 30),
    ParamSpec("chunk_period_s", RECORDER_CHUNK_PERIOD_S, "wall time after which a chunk is closed even if "
              "not full, s (bounds what a killed recorder loses)", 0.01, 60.0),
    ParamSpec("log_time", "header", "MCAP log time: the message's stamp ('header') or reception ('receive')",
              choices=("header", "receive")),
    ParamSpec("discovery_period_s", 0.05, "how often to look for new topics, s", 0.01, 10.0),
    ParamSpec("drain_s", 1.0, "at shutdown, wait this long at most for queued messages, s", 0.0, 60.0),
    ParamSpec("summary_file", "", "write a JSON summary (messages per topic) here at exit"),
)

_STAMP = struct.Struct("<iI")  # builtin_interfaces/Time right after the 4-byte encapsulation



@dataclass(frozen=True)
class RecorderConfig:
    """The recorder's parameters, checked (see :data:`PARAMS`)."""

    out: str
    topics: tuple[str, ...] = ("/thor/**", names.TOPIC_CLOCK)
    chunk_size: int = RECORDER_CHUNK_SIZE
    chunk_period_s: float = RECORDER_CHUNK_PERIOD_S
    log_time: str = "header"
    discovery_period_s: float = 0.05
    drain_s: float = 1.0
    summary_file: str = ""

    def __post_init__(self) -> None:
        if not self.out:
            raise ParameterError("parameter out: the recording to create is required")
        for spec in PARAMS:
            spec.check(getattr(self, spec.name))


def topic_matches(topic: str, patterns: Sequence[str]) -> bool:
    """Whether ``topic`` matches one of ``patterns`` (exact, fnmatch, or ``prefix/**``)."""
    for p in patterns:
        if p.endswith("/**"):
            if topic.startswith(p[:-2]):
                return True
        elif fnmatch.fnmatchcase(topic, p):
            return True
    return False


#: Topics whose stamp is the recorder's clock for unstamped messages.
_CLOCK_TOPICS: Final = frozenset({names.TOPIC_CLOCK, topics_ext.TOPIC_SIM_TICK})


def stamped_kind(msg_cls: Any) -> str:
    """``'header'`` if the type starts with a std_msgs/Header, ``'clock'`` for a type
    starting with a builtin_interfaces/Time (rosgraph_msgs/Clock), else ``'none'``."""
    fields = list(msg_cls.get_fields_and_field_types().items())
    if not fields:
        return "none"
    first_type = fields[0][1]
    if first_type == "std_msgs/Header":
        return "header"
    if first_type == "builtin_interfaces/Time":
        return "clock"
    return "none"


def payload_stamp_ns(payload: bytes) -> int:
    """The Time at the start of a CDR payload (after the encapsulation header), ns.

    Raises
    ------
    ValueError
        If the payload is too short or nanosec is not below 1e9.
    """
    if len(payload) < 12:
        raise ValueError(f"payload of {len(payload)} bytes has no stamp")
    sec, nsec = _STAMP.unpack_from(payload, 4)
    if nsec >= 1_000_000_000:
        raise ValueError(f"nanosec {nsec} is not below 1e9")
    return sec * 1_000_000_000 + nsec


class RecordingSink:
    """The recorder's core (no ROS): log times, counts, the writer.

    Parameters
    ----------
    cfg : RecorderConfig
    """

    def __init__(self, cfg: RecorderConfig) -> None:
        self.cfg = cfg
        self.writer = RecordingWriter(cfg.out, chunk_size=cfg.chunk_size, chunk_max_age_s=cfg.chunk_period_s)
        self.counts: Counter[str] = Counter()
        self.bytes = 0
        self.clock_ns: int | None = None
        self._clocks: dict[str, int] = {}
        self.last_receive = time.monotonic()
        # Unstamped messages that come before the first /clock (the latched initial mode)
        # wait for it, so that they are logged on sim time.
        self._early: list[tuple[str, str, bytes]] = []

    def write(self, topic: str, type_name: str, kind: str, payload: bytes) -> None:
        """Write one raw message; ``kind`` from :func:`stamped_kind`."""
        log_ns: int | None = None
        if self.cfg.log_time == "header" and kind != "none":
            try:
                log_ns = payload_stamp_ns(payload)
            except ValueError:
                log_ns = None
        self.last_receive = time.monotonic()
        if topic == topics_ext.TOPIC_SIM_TICK and self.cfg.log_time == "header":
            # The lockstep tick is unstamped (Int64MultiArray) but its first value is the sim time.
            try:
                log_ns = decode_tick(payload).stamp_ns
            except ValueError:
                log_ns = None
            kind = "clock" if log_ns is not None else kind
        if kind == "clock" and topic in _CLOCK_TOPICS and log_ns is not None:
            # The newest of the two clocks; a clock that goes back (a player looping) is
            # followed once both have gone back.
            self._clocks[topic] = log_ns
            self.clock_ns = max(self._clocks.values())
            self._flush_early(self.clock_ns)
        if log_ns is None or log_ns < 0:
            if self.cfg.log_time == "header":
                if self.clock_ns is None and len(self._early) < 10_000:
                    self._early.append((topic, type_name, payload))
                    return
                log_ns = self.clock_ns
            if log_ns is None:
                log_ns = time.time_ns()
        self._write(topic, type_name, log_ns, payload)

    def _write(self, topic: str, type_name: str, log_ns: int, payload: bytes) -> None:
        self.writer.write_raw(topic, type_name, log_ns, payload)
        self.counts[topic] += 1
        self.bytes += len(payload)

    def _flush_early(self, log_ns: int) -> None:
        early, self._early = self._early, []
        for topic, type_name, payload in early:
            self._write(topic, type_name, log_ns, payload)

    def close(self) -> None:
        """Write what waits for a clock (at the wall time: there was none) and close."""
        if not self.writer.closed:
            self._flush_early(time.time_ns())
        self.writer.close()


from rclpy.node import Node  # noqa: E402  (after thor_msgs_py.env)
from rclpy.event_handler import SubscriptionEventCallbacks  # noqa: E402

from thor_msgs_py.ros_params import declare_all  # noqa: E402


class RecorderNode(Node):
    """ROS side of the recorder (node name ``thor_recorder``).

    Parameters
    ----------
    cfg : RecorderConfig, optional
        Instead of the ROS parameters (in-process tests).
    **node_kwargs
        Passed to :class:`rclpy.node.Node`.
    """

    def __init__(self, cfg: RecorderConfig | None = None, **node_kwargs: Any) -> None:
        super().__init__(topics_ext.NODE_RECORDER, **node_kwargs)
        if cfg is None:
            cfg = RecorderConfig(**declare_all(self, PARAMS))
        self.cfg = cfg
        self.sink = RecordingSink(cfg)
        self.subscribed: dict[str, str] = {}
        self.skipped: dict[str, str] = {}
        #: Messages DDS reports lost per topic (a writer that dropped them before this reader
        #: had them: its history overwritten, the writer gone): never in the recording.
        self.lost: dict[str, int] = {}
        self._subs: list[Any] = []
        self._wall0 = time.monotonic()
        self.create_timer(cfg.discovery_period_s, self.discover)
        self.discover()

    def discover(self) -> None:
        """Subscribe to every matching topic that has a publisher and no subscription yet."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self.subscribed or topic in self.skipped or not topic_matches(topic, self.cfg.topics):
                continue
            if not self.get_publishers_info_by_topic(topic):
                continue  # a subscriber-only topic: wait for its publisher (QoS is chosen from it)
            type_name = types[0]
            if len(types) > 1:
                self.get_logger().warning(f"{topic} has several types {types}; recording {type_name}")
            try:
                cls = message_class(type_name)
            except ValueError as exc:
                self.skipped[topic] = str(exc)
                self.get_logger().warning(f"not recording {topic}: {exc}")
                continue
            kind = stamped_kind(cls)
            sink = self.sink

            def on_message(payload: bytes, topic: str = topic, type_name: str = type_name,
                           kind: str = kind) -> None:
                sink.write(topic, type_name, kind, payload)

            def on_lost(info: Any, topic: str = topic) -> None:
                self.lost[topic] = int(info.total_count)
                if info.total_count_change > 0:
                    self.get_logger().error(f"{topic}: {info.total_count_change} messages lost before they reached "
                                            f"the recorder ({info.total_count} in all)")

            sub = self.create_subscription(cls, topic, on_message, qos.RECORD_SUB, raw=True,
                                           event_callbacks=SubscriptionEventCallbacks(message_lost=on_lost))
            self._subs.append(sub)
            self.subscribed[topic] = type_name
            self.get_logger().info(f"recording {topic} ({type_name})")

    def summary(self) -> dict[str, Any]:
        """Messages and bytes recorded per topic, the recording path."""
        return {"node": topics_ext.NODE_RECORDER, "out": str(self.sink.writer.path),
                "recorded": dict(self.sink.counts), "messages": sum(self.sink.counts.values()),
                "bytes": self.sink.bytes, "wall_time_s": time.monotonic() - self._wall0,
                "skipped": dict(self.skipped), "lost": dict(self.lost)}


def drain(node: RecorderNode, executor: Any, quiet_s: float = 0.2) -> None:
    """Spin until no message came for ``quiet_s`` or ``drain_s`` is over."""
    deadline = time.monotonic() + node.cfg.drain_s
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)
        if time.monotonic() - node.sink.last_receive > quiet_s:
            break


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``thor-record``: record until SIGINT/SIGTERM.

    Exit codes: 0 closed cleanly, 2 bad parameter or the recording cannot be created.
    """
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions
    from rclpy.task import Future

    args = list(sys.argv if argv is None else ["thor-record", *argv])
    stop = {"flag": False}

    def _stop(_signum: int, _frame: Any) -> None:
        stop["flag"] = True

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    if not schedule_or_say_why("thor-record"):
        return 2
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node: RecorderNode | None = None
    try:
        try:
            node = RecorderNode()
            freeze_startup_objects()
            usage = ProcessUsage()  # imports and start-up excluded
        except (ParameterError, FileExistsError, OSError, ValueError) as exc:
            print(f"thor-record: {exc}", file=sys.stderr)
            return 2
        executor = EventsExecutor()
        executor.add_node(node)
        node.get_logger().info(f"recording {sorted(node.cfg.topics)} to {node.cfg.out}")
        next_discovery = 0.0
        never = Future()
        while not stop["flag"]:
            spin_batch(executor, SPIN_BATCH_S, never)  # every message of 20 ms in one call
            # Also from here: under a steady stream of messages the executor may not get
            # round to the discovery timer.
            if time.monotonic() >= next_discovery:
                node.discover()
                next_discovery = time.monotonic() + node.cfg.discovery_period_s
            node.sink.writer.flush_if_older()  # a quiet topic's messages reach the file too
        drain(node, executor)
        node.sink.close()
        summary = {**node.summary(), **usage.figures()}
        print("thor_recorder summary " + json.dumps(summary), flush=True)
        if node.cfg.summary_file:
            with open(node.cfg.summary_file, "w", encoding="utf-8") as f:
                json.dump(summary, f, indent=1)
        return 0
    finally:
        if node is not None:
            node.sink.close()
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


def recover_main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``thor-bag-recover PATH``: make a recording whose writer died complete.

    Exit codes: 0 recovered (or already complete), 1 not a recording, unreadable, or nothing
    in it to recover, 2 usage.
    """
    parser = argparse.ArgumentParser(prog="thor-bag-recover",
                                     description="Make a recording whose recorder was killed complete again.")
    parser.add_argument("path", help="rosbag2 folder or bare .mcap file")
    parser.add_argument("--no-keep-damaged", action="store_true",
                        help="do not keep the damaged original as <name>.mcap.damaged")
    args = parser.parse_args(None if argv is None else list(argv))
    try:
        report = recover(args.path, keep_damaged=not args.no_keep_damaged)
    except RecordingError as exc:
        print(f"thor-bag-recover: {exc}", file=sys.stderr)
        return 1
    for p in report.problems:
        print(f"thor-bag-recover: {p}", file=sys.stderr)
    state = (f"repaired {', '.join(str(p) for p in report.repaired)}" if report.repaired
             else "already complete")
    print(f"{report.path}: {report.message_count} messages; {state}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
