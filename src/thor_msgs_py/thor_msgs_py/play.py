"""``thor-play``: replay a recording into the graph with its original timing.

Reads a rosbag2 folder or bare ``.mcap`` with :func:`thor_msgs_py.recording.iter_raw` (log-time
order) and publishes each message's CDR bytes as recorded (no decoding) on its topic, at
``wall_start + (log_time - first_log_time - start_offset) / rate``. ``/clock`` is replayed
from the recording; a recording without ``/clock`` gets one synthesised from the log times
at ``--clock-hz``. A subscriber with ``use_sim_time`` therefore sees the recorded time.

Publishers offer the QoS of :mod:`thor_msgs_py.qos` for THOR topics (reliable; the mode
latched), reliable for any other.

Refused, with one line naming the file and what is wrong (exit 1): a path that does not
exist, a file that is not MCAP, a THOR topic with a foreign schema (e.g. ``/thor/imu`` as
``std_msgs/String``), and a truncated recording (run ``thor-bag-recover`` first, or pass
``--allow-truncated`` to play what is readable). A topic whose type is not installed or
that has no schema is skipped with a warning.

Timing: the player sleeps to about 2 ms before each message and spins for the rest, and
reports the median and 99th percentile of (actual - scheduled) publish time at the end.

A ROS domain on which a ``thor-launch`` flight flies (its lock, :mod:`thor_msgs_py.domain`) is
refused in one line (exit 1) unless ``--allow-busy-domain``: the flight's nodes would take
the recorded sensor samples as their own (the recorded commands and ticks carry the old
flight's id, and are ignored).
"""
from __future__ import annotations

import argparse
import json
import signal
import statistics
import sys
import time
import warnings
from collections import Counter
from collections.abc import Iterator, Sequence
from typing import Any

import thor_msgs_py.env  # noqa: F401  (DDS stays on this machine; before rclpy)
from thor_msgs_py.cli_args import non_negative, positive
from thor_msgs_py import cdr, names, qos, topics_ext
from thor_msgs_py.convert import message_class
from thor_msgs_py.recording import RecordingError, RecordingWarning, iter_raw
from thor_msgs_py.samples import ClockSample

_SPIN_S = 0.002  # busy-wait this long before a message; sleep before that


class PlayError(Exception):
    """The recording cannot be played; the message names the file and the reason."""


def open_recording(path: str, topics: Sequence[str] | None, allow_truncated: bool
                   ) -> tuple[Iterator[tuple[str, str, int, bytes]], list[str]]:
    """Open ``path`` for playing: the message iterator and the warnings found.

    Raises
    ------
    PlayError
        If it does not exist, is not MCAP, has a foreign schema on a THOR topic, or is
        truncated and ``allow_truncated`` is false.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RecordingWarning)
        try:
            messages = iter_raw(path, topics)
        except RecordingError as exc:
            raise PlayError(str(exc)) from None
    found = [str(w.message) for w in caught if issubclass(w.category, RecordingWarning)]
    truncated = [w for w in found if "truncated" in w]
    if truncated and not allow_truncated:
        raise PlayError(f"{truncated[0]}; run thor-bag-recover {path} first, or pass --allow-truncated")
    return messages, found


def schedule(log_ns: int, first_ns: int, offset_ns: int, rate: float) -> float:
    """Seconds after the start at which the message logged at ``log_ns`` is published."""
    return (log_ns - first_ns - offset_ns) * 1e-9 / rate


def _wait_until(t_wall: float) -> None:
    while True:
        left = t_wall - time.monotonic()
        if left <= 0:
            return
        if left > _SPIN_S:
            time.sleep(left - _SPIN_S)


class Player:
    """Publishers per topic, created on first use; counts and timing errors.

    Parameters
    ----------
    node : rclpy.node.Node
    """

    def __init__(self, node: Any) -> None:
        self.node = node
        self.pubs: dict[str, Any] = {}
        self.skipped: dict[str, str] = {}
        self.counts: Counter[str] = Counter()
        self.errors_s: list[float] = []

    def publisher(self, topic: str, type_name: str) -> Any | None:
        """The publisher of ``topic``, or None (skipped, with one warning)."""
        pub = self.pubs.get(topic)
        if pub is not None or topic in self.skipped:
            return pub
        try:
            if not type_name:
                raise ValueError("it has no schema")
            cls = message_class(type_name)
        except ValueError as exc:
            self.skipped[topic] = str(exc)
            print(f"thor-play: warning: skipping {topic}: {exc}", file=sys.stderr)
            return None
        pub = self.node.create_publisher(cls, topic, qos.publisher_qos(topic))
        self.pubs[topic] = pub
        return pub

    def wait_for_subscribers(self, topics: Sequence[str], count: int, timeout_s: float) -> bool:
        """Wait until each publisher of ``topics`` has ``count`` subscribers."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if all(self.pubs[t].get_subscription_count() >= count for t in topics if t in self.pubs):
                return True
            time.sleep(0.02)
        return False


def _first_pass(path: str, topics: Sequence[str] | None, allow_truncated: bool
                ) -> tuple[dict[str, str], int | None, int | None]:
    """Topics with their types, first and last log time (one read of the file)."""
    messages, _ = open_recording(path, topics, allow_truncated)
    types: dict[str, str] = {}
    first = last = None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RecordingWarning)
        for topic, type_name, log_ns, _payload in messages:
            types.setdefault(topic, type_name)
            first = log_ns if first is None else first
            last = log_ns
    return types, first, last


def play(node: Any, args: argparse.Namespace, should_stop: Any) -> dict[str, Any]:
    """Play ``args.path`` once or in a loop; returns the summary (counts, timing)."""
    types, first, last = _first_pass(args.path, args.topics, args.allow_truncated)
    player = Player(node)
    for topic in sorted(set(args.topics or ()) - set(types)):
        print(f"thor-play: warning: {args.path} has no messages on {topic}", file=sys.stderr)
    if first is None or last is None:
        return {"published": {}, "note": "no messages"}
    for topic, type_name in types.items():
        player.publisher(topic, type_name)
    synth_clock = args.clock_hz > 0 and names.TOPIC_CLOCK not in types
    if synth_clock:
        player.publisher(names.TOPIC_CLOCK, cdr.CLOCK)
    if args.wait_for_subscribers:
        if not player.wait_for_subscribers(list(player.pubs), args.wait_for_subscribers, args.wait_timeout):
            print(f"thor-play: warning: not every topic has {args.wait_for_subscribers} subscriber(s) "
                  f"after {args.wait_timeout} s; playing anyway", file=sys.stderr)
    offset_ns = int(args.start_offset * 1e9)
    span_ns = last - first
    loop = 0
    t_start = time.monotonic()
    clock_period_ns = int(1e9 / args.clock_hz) if synth_clock else 0
    while not should_stop():
        messages, _ = open_recording(args.path, args.topics, args.allow_truncated)
        loop_shift = loop * (span_ns + clock_period_ns + 1)
        next_clock = first + offset_ns
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RecordingWarning)
            for topic, type_name, log_ns, payload in messages:
                if should_stop():
                    break
                if log_ns - first < offset_ns:
                    continue
                pub = player.publisher(topic, type_name)
                if pub is None:
                    continue
                while synth_clock and next_clock <= log_ns:
                    t_due = t_start + schedule(next_clock + loop_shift, first, offset_ns, args.rate)
                    _wait_until(t_due)
                    player.pubs[names.TOPIC_CLOCK].publish(cdr.encode_clock(ClockSample(next_clock)))
                    player.counts[names.TOPIC_CLOCK] += 1
                    next_clock += clock_period_ns
                t_due = t_start + schedule(log_ns + loop_shift, first, offset_ns, args.rate)
                _wait_until(t_due)
                pub.publish(payload)
                player.errors_s.append(time.monotonic() - t_due)
                player.counts[topic] += 1
        loop += 1
        if not args.loop:
            break
    # Reliable subscribers get everything before the publishers go.
    for pub in player.pubs.values():
        try:
            from rclpy.duration import Duration

            pub.wait_for_all_acked(timeout=Duration(seconds=2))
        except Exception:  # noqa: BLE001 - best effort at the end
            pass
    errs = sorted(player.errors_s)
    timing = {}
    if errs:
        timing = {"median_error_ms": statistics.median(errs) * 1e3,
                  "p99_error_ms": errs[min(len(errs) - 1, int(0.99 * len(errs)))] * 1e3,
                  "max_error_ms": errs[-1] * 1e3}
    return {"node": topics_ext.NODE_PLAYER, "path": args.path, "published": dict(player.counts),
            "messages": sum(player.counts.values()), "loops": loop, "skipped": player.skipped, **timing}


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="thor-play", description="Replay a THOR recording with its timing.")
    p.add_argument("path", help="rosbag2 folder or bare .mcap file")
    p.add_argument("--rate", type=positive, default=1.0, help="playback speed factor")
    p.add_argument("--start-offset", type=non_negative, default=0.0, help="skip this much recording time, s")
    p.add_argument("--topics", nargs="+", default=None, help="only these topics")
    p.add_argument("--loop", action="store_true", help="play again and again until stopped")
    p.add_argument("--clock-hz", type=non_negative, default=100.0,
                   help="rate of the synthesised /clock if the recording has none (0: none)")
    p.add_argument("--allow-truncated", action="store_true", help="play a truncated recording up to its last chunk")
    p.add_argument("--wait-for-subscribers", type=int, default=0,
                   help="wait until every topic has this many subscribers before playing")
    p.add_argument("--wait-timeout", type=positive, default=10.0, help="s, for --wait-for-subscribers")
    p.add_argument("--summary-file", default="", help="write the JSON summary here")
    p.add_argument("--allow-busy-domain", action="store_true",
                   help="play even into a ROS domain on which a thor-launch flight flies")
    return p


def flight_on_domain(environ: Any = None) -> str | None:
    """Who holds the lock of the ``ROS_DOMAIN_ID`` domain (a thor-launch flight), or None."""
    import os

    from thor_msgs_py.domain import lock_path, try_lock

    env = os.environ if environ is None else environ
    try:
        domain_id = int(env.get("ROS_DOMAIN_ID", "0") or 0)
    except ValueError:
        return None
    lock = try_lock(domain_id)
    if lock is not None:
        lock.close()
        return None
    try:
        pid = lock_path(domain_id).read_text(encoding="utf-8").strip()
    except OSError:
        pid = "?"
    return f"ROS domain {domain_id}: a thor-launch flight (PID {pid}) flies there, and its nodes would take " \
           "the recorded sensor samples; set another ROS_DOMAIN_ID, or --allow-busy-domain"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point ``thor-play``. Exit codes: 0 played, 1 the recording cannot be played, 2 usage."""
    args = parser().parse_args(None if argv is None else list(argv))
    try:
        # Checked before ROS starts, so that a bad file costs nothing.
        open_recording(args.path, args.topics, args.allow_truncated)
    except PlayError as exc:
        print(f"thor-play: {exc}", file=sys.stderr)
        return 1
    busy = None if args.allow_busy_domain else flight_on_domain()
    if busy is not None:
        print(f"thor-play: {busy}", file=sys.stderr)
        return 1
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    stop = {"flag": False}

    def _stop(_signum: int, _frame: Any) -> None:
        stop["flag"] = True

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    rclpy.init(args=["thor-play"], signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(topics_ext.NODE_PLAYER)
    try:
        summary = play(node, args, lambda: stop["flag"])
    except (PlayError, RecordingError) as exc:
        print(f"thor-play: {exc}", file=sys.stderr)
        return 1
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    print("thor-play summary " + json.dumps(summary), flush=True)
    if args.summary_file:
        with open(args.summary_file, "w", encoding="utf-8") as f:
            json.dump(summary, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
