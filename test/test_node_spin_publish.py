"""The nodes' per-tick fast paths: ``convert.raw_publish`` and ``node_main.spin_batch``."""
from __future__ import annotations

import time

import pytest

import thor_msgs_py.env  # noqa: F401  (before rclpy)
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.task import Future

from thor_msgs_py import cdr, convert, names, qos
from thor_msgs_py.node_main import spin_batch
from thor_msgs_py.samples import ImuSample


def _pub_sub(ctx, topic):
    node = rclpy.create_node("thor_test_fastpath", context=ctx)
    got: list[bytes] = []
    pub = node.create_publisher(convert.topic_class(names.TOPIC_IMU), topic, qos.SENSOR_PUB)
    node.create_subscription(convert.topic_class(names.TOPIC_IMU), topic, got.append, qos.SENSOR_SUB_RELIABLE,
                             raw=True)
    ex = EventsExecutor(context=ctx)
    ex.add_node(node)
    deadline = time.monotonic() + 10
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    assert pub.get_subscription_count() >= 1
    return node, pub, ex, got


def _payloads(n):
    return [cdr.encode(ImuSample(k * 2_000_000, (0.1 * k, -0.2, 31.0), (0.0, 1e-3 * k, 9.81))) for k in range(n)]


def _receive(ex, got, n, timeout_s=10.0):
    deadline = time.monotonic() + timeout_s
    while len(got) < n and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)


def test_raw_publish_sends_what_publisher_publish_sends(ctx):
    """raw_publish(pub) is the handle's publish_raw, and a raw subscriber receives the same
    bytes, in order, as through Publisher.publish."""
    node, pub, ex, got = _pub_sub(ctx, "/thor_test/raw_publish")
    send = convert.raw_publish(pub)
    assert send == pub.handle.publish_raw
    payloads = _payloads(20)
    for p in payloads[:10]:
        pub.publish(p)
    for p in payloads[10:]:
        send(p)
    _receive(ex, got, 20)
    assert [bytes(b) for b in got] == payloads
    node.destroy_node()


def test_raw_publish_of_a_stand_in_is_its_publish():
    class StandIn:
        def __init__(self):
            self.sent = []

        def publish(self, payload):
            self.sent.append(payload)

    s = StandIn()
    convert.raw_publish(s)(b"x")
    assert s.sent == [b"x"]


def test_spin_batch_runs_every_waiting_callback_in_one_call_in_order(ctx):
    """One spin_batch call delivers every message already sent, in order, and returns after
    its period when nothing more comes (it does not block on the never-done future)."""
    node, pub, ex, got = _pub_sub(ctx, "/thor_test/spin_batch")
    payloads = _payloads(30)
    send = convert.raw_publish(pub)
    for p in payloads:
        send(p)
    time.sleep(0.2)  # all 30 are in the reader's history
    never = Future()
    t0 = time.monotonic()
    spin_batch(ex, 0.05, never)
    took = time.monotonic() - t0
    assert [bytes(b) for b in got] == payloads
    assert 0.04 <= took < 2.0  # ran to its period (a loaded machine may add some), not past it by far
    assert not never.done()
    node.destroy_node()
