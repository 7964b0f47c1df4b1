"""QoS profiles of the THOR graph: one per kind of topic, chosen here and nowhere else.

The rule (docs/nodes.md, "QoS"):

* **Sensor data** (``/thor/imu``, ``/thor/mag``, ``/thor/mocap/pose``, ground truth).
  Consumers that only want the newest sample subscribe :data:`SENSOR_SUB`
  (best effort, keep last 10): it matches a best-effort hardware driver as well as the
  simulator, and a late sample is simply superseded. The *simulator* offers
  :data:`SENSOR_PUB` (reliable, keep last :data:`PUB_DEPTH`): a reliable writer serves best-effort
  readers too, and lets a reliable reader (the recorder, a lockstep controller) lose
  nothing.
* **Commands and the lockstep tick** (``/thor/actuators``, ``/thor/sim/tick``,
  ``/thor/command/transition``, the sequencer's ``/thor/sequencer/setpoint``):
  :data:`COMMAND` (reliable, keep last 10) to subscribe, :data:`COMMAND_PUB` (keep last
  :data:`PUB_DEPTH`) to publish. A lost command is a control error, not noise.
* **Mode** (``/thor/mode``): :data:`LATCHED` (reliable, transient local, keep last 1), so
  a node that starts late still learns the current mode.
* **/clock**: :data:`CLOCK_PUB` (reliable, keep last :data:`PUB_DEPTH`) for the simulator and player;
  rclpy's own time source subscribes best effort, which matches.
* **Diagnostics**: :data:`DIAGNOSTICS` (reliable, keep last 100).
* **Recorder**: :data:`RECORD_SUB` asks *best available* reliability and durability, so it
  becomes reliable (and transient local) where every publisher offers it, best effort where
  one does not (the rosbag2 approach). Depth 10000: the reader's history holds what
  arrives while the recorder's Python side is descheduled (a loaded machine), about 5 s
  of IMU at 2x real time; beyond that the oldest samples would be overwritten.
"""
from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any, Final

from rclpy.duration import Duration
from rclpy.qos import (
    QoSDurabilityPolicy,
    QoSHistoryPolicy,
    QoSProfile,
    QoSReliabilityPolicy,
)

from thor_msgs_py import names, topics_ext

_KEEP_LAST = QoSHistoryPolicy.KEEP_LAST

SENSOR_SUB: Final = QoSProfile(history=_KEEP_LAST, depth=10,
                               reliability=QoSReliabilityPolicy.BEST_EFFORT,
                               durability=QoSDurabilityPolicy.VOLATILE)
SENSOR_SUB_RELIABLE: Final = QoSProfile(history=_KEEP_LAST, depth=100,
                                        reliability=QoSReliabilityPolicy.RELIABLE,
                                        durability=QoSDurabilityPolicy.VOLATILE)
#: History of every reliable THOR writer. A reliable KEEP_LAST writer overwrites its oldest
#: sample when the history is full, acknowledged or not: the depth is how far a reader
#: (the recorder, descheduled on a loaded machine) may fall behind before it loses
#: messages. 8000 is 16 s of IMU, 32 s of ticks in sim time; at 6x real time, 2.7 s of wall.
#: The lockstep simulator waits for its readers (:class:`AckGate`) every half depth.
PUB_DEPTH: Final = 8000

SENSOR_PUB: Final = QoSProfile(history=_KEEP_LAST, depth=PUB_DEPTH,
                               reliability=QoSReliabilityPolicy.RELIABLE,
                               durability=QoSDurabilityPolicy.VOLATILE)
COMMAND: Final = QoSProfile(history=_KEEP_LAST, depth=10,
                            reliability=QoSReliabilityPolicy.RELIABLE,
                            durability=QoSDurabilityPolicy.VOLATILE)
#: What a THOR node offers on a command-like topic (:data:`COMMAND` with a deep history).
COMMAND_PUB: Final = QoSProfile(history=_KEEP_LAST, depth=PUB_DEPTH,
                                reliability=QoSReliabilityPolicy.RELIABLE,
                                durability=QoSDurabilityPolicy.VOLATILE)
LATCHED: Final = QoSProfile(history=_KEEP_LAST, depth=1,
                            reliability=QoSReliabilityPolicy.RELIABLE,
                            durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
CLOCK_PUB: Final = QoSProfile(history=_KEEP_LAST, depth=PUB_DEPTH,
                              reliability=QoSReliabilityPolicy.RELIABLE,
                              durability=QoSDurabilityPolicy.VOLATILE)
DIAGNOSTICS: Final = QoSProfile(history=_KEEP_LAST, depth=100,
                                reliability=QoSReliabilityPolicy.RELIABLE,
                                durability=QoSDurabilityPolicy.VOLATILE)
RECORD_SUB: Final = QoSProfile(history=_KEEP_LAST, depth=10000,
                               reliability=QoSReliabilityPolicy.BEST_AVAILABLE,
                               durability=QoSDurabilityPolicy.BEST_AVAILABLE)

SENSOR_TOPICS: Final = (names.TOPIC_IMU, names.TOPIC_MAG, names.TOPIC_MOCAP_POSE,
                        names.TOPIC_GROUND_TRUTH, names.TOPIC_BATTERY)

PUBLISHER_QOS: Final = {
    **{t: SENSOR_PUB for t in SENSOR_TOPICS},
    names.TOPIC_ACTUATORS: COMMAND_PUB,
    topics_ext.TOPIC_SIM_TICK: COMMAND_PUB,
    topics_ext.TOPIC_SETPOINT_BODY_RATE: COMMAND_PUB,
    topics_ext.TOPIC_TRANSITION_REQUEST: COMMAND_PUB,
    topics_ext.TOPIC_SEQUENCER_SETPOINT: COMMAND_PUB,
    names.TOPIC_MODE: LATCHED,
    names.TOPIC_CLOCK: CLOCK_PUB,
    topics_ext.TOPIC_DIAGNOSTICS: DIAGNOSTICS,
}
"""Topic -> the QoS a THOR publisher (simulator, controller, player) offers on it."""


def writers_matched(pubs: Mapping[str, Any], need: Mapping[str, int]) -> bool:
    """Whether each publisher ``pubs[topic]`` is *matched* with at least ``need[topic]`` readers.

    Matched, not merely discovered: a node's start condition may see the recorder's readers
    (graph information) before this participant has matched its writers with them, and a
    volatile writer sends its first samples to nobody (seen: 31 of 500 commands and the first
    setpoint missing from a recording, under load). The controller and sequencer nodes take
    ticks only once this holds (their ``min_subscribers``, docs/nodes.md "Parameters").
    """
    return all(pubs[topic].get_subscription_count() >= n for topic, n in need.items())


def publisher_qos(topic: str) -> QoSProfile:
    """QoS a THOR publisher offers on ``topic`` (:data:`COMMAND_PUB` for a topic not listed)."""
    return PUBLISHER_QOS.get(topic, COMMAND_PUB)


def describe(profile: QoSProfile) -> str:
    """One-line summary of a profile, e.g. ``'reliable, volatile, keep last 10'``."""
    return (f"{profile.reliability.name.lower()}, {profile.durability.name.lower()}, "
            f"keep last {profile.depth}")


class AckGate:
    """Flow control for a producer that the wall clock does not pace (the lockstep simulator).

    A reliable KEEP_LAST writer overwrites its oldest sample when its history is full,
    acknowledged or not. A producer that runs faster than a reliable reader (the recorder on
    a loaded machine, descheduled for longer than ``depth`` messages take) therefore loses
    that reader's messages for good: a recorder stopped for 2 s in a lockstep flight at 6x
    lost 4753 of 10000 IMU samples. Here the producer, each time one topic has had half its
    history depth published since the last wait, waits until every matched reliable reader
    has acknowledged everything it published on that topic (``Publisher.wait_for_all_acked``).
    The unacked part of a history then never exceeds its depth, so nothing is overwritten
    unread; a reader that keeps up costs one round trip per wait. Best-effort readers are not waited
    for (they acknowledge nothing).

    A reader that has not caught up after ``timeout_s`` of wall time (stopped, dead) is
    counted in ``timeouts`` and the producer carries on: its messages may be lost from there.
    """

    def __init__(self, pubs: Mapping[str, Any], timeout_s: float) -> None:
        self._pubs = dict(pubs)
        self._every = {t: max(1, publisher_qos(t).depth // 2) for t in self._pubs}
        self._mark = dict.fromkeys(self._pubs, 0)
        self._timeout_s = float(timeout_s)
        self.waits = 0
        self.wait_s = 0.0
        self.max_wait_s = 0.0
        self.timeouts: dict[str, int] = {}

    def due(self, published: Mapping[str, int]) -> bool:
        """Whether a topic has had half its depth published since its last wait."""
        mark, every = self._mark, self._every
        return any(published.get(t, 0) - mark[t] >= n for t, n in every.items())

    def wait(self, published: Mapping[str, int]) -> None:
        """For each topic that is :meth:`due`, wait until every reliable reader acknowledged
        all of it (at most ``timeout_s`` in all). The other topics are not near their depth."""
        t0 = time.monotonic()
        deadline = t0 + self._timeout_s
        for topic, pub in self._pubs.items():
            n = published.get(topic, 0)
            if n - self._mark[topic] < self._every[topic]:
                continue
            left = max(0.0, deadline - time.monotonic())
            if not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                self.timeouts[topic] = self.timeouts.get(topic, 0) + 1
            self._mark[topic] = n
        took = time.monotonic() - t0
        self.waits += 1
        self.wait_s += took
        self.max_wait_s = max(self.max_wait_s, took)

    def figures(self) -> dict[str, Any]:
        """Waits, their wall time (total and longest, s) and timeouts per topic."""
        return {"waits": self.waits, "wait_s": self.wait_s, "max_wait_s": self.max_wait_s,
                "timeouts": dict(self.timeouts)}
