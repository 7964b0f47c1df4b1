"""The graph in separate processes: a short lockstep flight through the launcher, its
recording in independent readers, and the player re-publishing it."""
from __future__ import annotations

import statistics
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

import thor_msgs_py.env  # noqa: F401  (before rclpy)
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy

from graph_helpers import cleanup_shm, env as child_env, launch, shm_files, summary_line
from thor_msgs_py import names, topics_ext
from thor_msgs_py.convert import message_class
from thor_msgs_py.recording import RecordingWriter, iter_raw, read_recording

pytestmark = pytest.mark.filterwarnings("ignore:.*no decoder for it")

DURATION_S = 2.0


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    before = shm_files()
    out = tmp_path_factory.mktemp("graph") / "flight"
    proc = launch(out, "--duration", DURATION_S, "--seed", 5, "--controller",
                  "controllers_for_tests:hover_then_abort", "--timeout", 120)
    stdout, stderr = proc.communicate(timeout=180)
    cleanup_shm(before)
    assert proc.returncode == 0, stderr
    return out, summary_line(stdout, "thor-launch")


def test_flight_has_the_mode_sequence_and_every_published_message(flight):
    out, summary = flight
    sim, ctl, rec = (summary["nodes"][n] for n in (topics_ext.NODE_SIM, topics_ext.NODE_CONTROLLER,
                                                  topics_ext.NODE_RECORDER))
    assert summary["exit_codes"] == {topics_ext.NODE_RECORDER: 0, topics_ext.NODE_SIM: 0,
                                     topics_ext.NODE_CONTROLLER: 0}
    assert sim["sim_time_s"] == pytest.approx(DURATION_S) and sim["command_timeouts"] == 0
    # lockstep: the launcher puts every node in SCHED_BATCH unless other, not nice'd work
    # holds the cores (docs/nodes.md, Scheduling); the nodes run in what it chose
    assert summary["sched_policy"] == "batch" or "cores busy" in summary["sched_reason"], summary["sched_reason"]
    assert [n["sched_policy"] for n in (sim, ctl, rec)] == [summary["sched_policy"]] * 3
    # each node froze its start-up objects out of the collector's passes (node_main.freeze_startup_objects)
    # and counted the passes of its run
    assert all(n["gc_frozen"] > 10_000 and n["gc"]["gen0"]["passes"] >= 0 for n in (sim, ctl, rec)), \
        [(n["gc_frozen"], n["gc"]) for n in (sim, ctl, rec)]
    published = defaultdict(int)
    for node in (sim, ctl):
        for topic, n in node["published"].items():
            published[topic] += n
    r = read_recording(out)
    recorded = {t: n for t, (_type, n) in r.topics.items()}
    assert recorded == dict(published)
    assert recorded[names.TOPIC_IMU] == 1000 and recorded[names.TOPIC_ACTUATORS] == 500
    assert r.mode.mode == ["HOVER", "ABORT"]
    assert r.mode.t[0] == 0.0 and r.mode.t[1] == pytest.approx(1.0, abs=0.005)
    # ABORT: motors off from 1 s
    after = r.actuators.t >= 1.0
    assert np.all(r.actuators.positions[after, :2] == 0.0) and np.any(r.actuators.positions[~after, 0] > 0)
    assert not r.truncated and (out / "metadata.yaml").is_file()
    print(f"lockstep flight {DURATION_S} s: sim-time factor {sim['sim_time_factor']:.2f}, "
          f"launcher wall {summary['wall_time_s']:.1f} s")


def test_recording_opens_in_rosbags_with_the_right_types_and_counts(flight):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out, _ = flight
    r = read_recording(out)
    with AnyReader([out], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        counts = defaultdict(int)
        first_imu = None
        for conn, _t, raw in reader.messages():
            counts[conn.topic] += 1
            if conn.topic == names.TOPIC_IMU and first_imu is None:
                first_imu = reader.deserialize(raw, conn.msgtype)
    for topic, type_name in types.items():
        assert topics_ext.ALL_TOPIC_TYPES[topic] == type_name
    assert dict(counts) == {t: n for t, (_ty, n) in r.topics.items()}
    assert first_imu.header.frame_id == names.BODY_FRAME
    assert first_imu.angular_velocity.z == pytest.approx(r.imu.gyro[0, 2])


def _subscriber_qos(topic):
    latched = topic == names.TOPIC_MODE
    return QoSProfile(depth=5000, reliability=QoSReliabilityPolicy.RELIABLE,
                      durability=QoSDurabilityPolicy.TRANSIENT_LOCAL if latched else QoSDurabilityPolicy.VOLATILE)


def test_player_republishes_every_message_in_order(flight):
    out, _ = flight
    recorded = defaultdict(list)
    log_times = defaultdict(list)
    types = {}
    for topic, type_name, log_ns, payload in iter_raw(out):
        recorded[topic].append(bytes(payload))
        log_times[topic].append(log_ns)
        types[topic] = type_name
    got = defaultdict(list)
    got_t = defaultdict(list)
    before = shm_files()
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("play_listener", context=ctx)
    try:
        for topic, type_name in types.items():
            def cb(payload, topic=topic):
                got[topic].append(bytes(payload))
                got_t[topic].append(time.monotonic())
            node.create_subscription(message_class(type_name), topic, cb, _subscriber_qos(topic), raw=True)
        ex = EventsExecutor(context=ctx)
        ex.add_node(node)
        player = subprocess.Popen([sys.executable, "-m", "thor_msgs_py.play", str(out), "--wait-for-subscribers", "1"],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=child_env())
        while player.poll() is None:
            ex.spin_once(timeout_sec=0.01)
        end = time.monotonic() + 1.0
        while time.monotonic() < end and sum(map(len, got.values())) < sum(map(len, recorded.values())):
            ex.spin_once(timeout_sec=0.01)
        stdout, stderr = player.communicate()
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        cleanup_shm(before)
    assert player.returncode == 0, stderr
    for topic in recorded:
        assert got[topic] == recorded[topic], f"{topic}: {len(got[topic])} of {len(recorded[topic])}"
    # timing at the subscriber: arrival against the recorded spacing (offset removed)
    t0 = min(min(v) for v in log_times.values())
    pairs = [(lt - t0) * 1e-9 - rt for topic in (names.TOPIC_IMU, names.TOPIC_CLOCK)
             for lt, rt in zip(log_times[topic], got_t[topic])]
    offset = statistics.median(pairs)
    err_ms = sorted(abs(p - offset) * 1e3 for p in pairs)
    play = summary_line(stdout, "thor-play")
    print(f"player timing: publish median error {play['median_error_ms']:.3f} ms "
          f"(p99 {play['p99_error_ms']:.3f} ms); at the subscriber median |error| {statistics.median(err_ms):.3f} ms, "
          f"p99 {err_ms[int(0.99 * len(err_ms))]:.3f} ms over {len(err_ms)} messages")


def _run_player(*args):
    return subprocess.run([sys.executable, "-m", "thor_msgs_py.play", *map(str, args)], capture_output=True,
                          text=True, timeout=60, env=child_env())


def test_player_refuses_truncated_non_mcap_and_foreign_files(flight, tmp_path, capsys):
    from thor_msgs_py import play

    out, _ = flight
    mcap = next(Path(out).glob("*.mcap"))
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    text = tmp_path / "notes.mcap"
    text.write_text("hello")
    foreign = tmp_path / "foreign.mcap"
    from mcap.writer import Writer
    with open(foreign, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="test")
        sid = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
        cid = w.register_channel(names.TOPIC_IMU, "cdr", sid)
        w.add_message(cid, 0, b"\x00\x01\x00\x00\x02\x00\x00\x00a\x00", 0)
        w.finish()
    for path, words in ((cut, ["truncated", "thor-bag-recover"]), (text, ["not an MCAP"]),
                        (foreign, [names.TOPIC_IMU, "std_msgs/msg/String"]), (tmp_path / "nothing", ["no such"])):
        code = play.main([str(path)])  # refused before ROS starts
        err = capsys.readouterr().err
        assert code == 1, (path, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and str(path) in lines[0] and lines[0].startswith("thor-play: ")
        for w in words:
            assert w in lines[0]


def test_player_skips_an_unknown_topic_with_a_warning(tmp_path):
    from thor_msgs_py.samples import ImuSample

    path = tmp_path / "mixed.mcap"
    with RecordingWriter(path) as w:
        w.write(names.TOPIC_IMU, ImuSample(0, (0, 0, 1), (0, 0, 9.8)))
        w.write_raw("/thor/alien", "alien_msgs/msg/Thing", 1000, b"\x00\x01\x00\x00\x01\x00\x00\x00",
                    msgdef="uint32 x")
    before = shm_files()
    proc = _run_player(path, "--rate", "10")
    cleanup_shm(before)
    assert proc.returncode == 0, proc.stderr
    assert "skipping /thor/alien" in proc.stderr
    # no /clock in the file: one is synthesised from the log times
    assert summary_line(proc.stdout, "thor-play")["published"] == {names.TOPIC_IMU: 1, names.TOPIC_CLOCK: 1}


def test_player_refuses_a_domain_on_which_a_flight_flies(flight, tmp_path):
    """A thor-launch flight holds its domain's lock: a player there would feed the flight's
    nodes the recorded sensor samples. One line, exit 1; --allow-busy-domain plays anyway."""
    import os

    from thor_msgs_py.domain import try_lock

    out, _ = flight
    domain = (int(os.environ.get("ROS_DOMAIN_ID", "0")) + 41) % 100 + 1
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from thor_msgs_py.domain import try_lock; "
                               f"lock = try_lock({domain}); print('held' if lock else 'busy', flush=True); "
                               "time.sleep(60)"], stdout=subprocess.PIPE, text=True, env=child_env())
    try:
        assert holder.stdout.readline().strip() == "held"
        env = {**child_env(), "ROS_DOMAIN_ID": str(domain)}
        refused = subprocess.run([sys.executable, "-m", "thor_msgs_py.play", str(out)], capture_output=True,
                                 text=True, timeout=60, env=env)
        before = shm_files()
        allowed = subprocess.run([sys.executable, "-m", "thor_msgs_py.play", str(out), "--rate", "20",
                                  "--allow-busy-domain"], capture_output=True, text=True, timeout=120, env=env)
        cleanup_shm(before)
    finally:
        holder.kill()
        holder.wait()
    assert refused.returncode == 1
    lines = refused.stderr.strip().splitlines()
    assert len(lines) == 1 and f"ROS domain {domain}: a thor-launch flight (PID {holder.pid})" in lines[0]
    assert allowed.returncode == 0, allowed.stderr
    lock = try_lock(domain)  # released with the holder
    assert lock is not None
    lock.close()
