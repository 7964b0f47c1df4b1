"""Faults of the graph in separate processes: a killed controller (with and without the
sequencer node), a killed recorder, SIGINT to the launcher."""
from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import textwrap
import time
import warnings
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from graph_helpers import cleanup_shm, env as child_env, kill, launch, launched, shm_files, summary_line, wait_for_text
import thor_msgs_py.env  # noqa: F401  (before rclpy)
from rclpy.serialization import deserialize_message

from thor_msgs_py import cdr, convert, names, topics_ext
from thor_msgs_py.recording import iter_raw, read_recording

pytestmark = pytest.mark.filterwarnings("ignore:.*no decoder for it", "ignore:.*truncated", "ignore:.*metadata.yaml")


def _pids(out):
    path = Path(str(out) + ".logs") / "pids.json"
    deadline = time.monotonic() + 60
    while not path.is_file() and time.monotonic() < deadline:
        time.sleep(0.05)
    return json.loads(path.read_text())


def _kill_controller_in_flight(out) -> dict:
    """SIGKILL the controller of the launcher flight recording to ``out`` ~0.3 s of wall time
    (~1 s of sim time at 2-5x real time) into it; the pids of its nodes."""
    pids = _pids(out)
    wait_for_text(Path(str(out) + ".logs") / "sim.log", "lockstep run of")
    time.sleep(0.3)
    kill(pids[topics_ext.NODE_CONTROLLER])
    return pids


def _indexed_mcap_count(path):
    """Messages of an MCAP read with the mcap library's seeking reader (through the summary's
    chunk indexes)."""
    from mcap.reader import SeekingReader

    with open(path, "rb") as f:
        reader = SeekingReader(f)
        assert reader.get_summary() is not None and reader.get_summary().chunk_indexes
        return sum(1 for _ in reader.iter_messages(log_time_order=False))


def _rosbags_counts(folder):
    from rosbags.rosbag2 import Reader

    with Reader(folder) as reader:
        return {c.topic: sum(1 for _ in reader.messages([c])) for c in reader.connections}


def test_killed_controller_then_killed_recorder(tmp_path):
    """Controller SIGKILLed mid-flight: lost after 3 command timeouts, the fail-safe cuts the
    motors and ends the flight 1 s of sim time later (simulator exit 5, launcher exit 1, a
    fault line). Recorder SIGKILLed later: its bag opens in rosbags and the indexed mcap
    reader as it is, with every chunk it finished; thor-bag-recover closes it unchanged."""
    before = shm_files()
    out = tmp_path / "faults"
    proc = launch(out, "--duration", 20.0, "--chunk-size", 16384, "--command-timeout", 0.1, "--timeout", 120,
                  "--drain", 8.0)
    try:
        pids = _kill_controller_in_flight(out)
        logs = Path(str(out) + ".logs")
        # the flight ends by the fail-safe; the recorder (kept by --drain) is killed after it
        wait_for_text(logs / "sim.log", "thor_sim summary")
        time.sleep(1.0)
        kill(pids[topics_ext.NODE_RECORDER])
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
        cleanup_shm(before)
    assert proc.returncode == 1
    assert f"{topics_ext.NODE_CONTROLLER} exited with code -9" in stderr
    assert f"{topics_ext.NODE_RECORDER} exited with code -9" in stderr
    assert f"{topics_ext.NODE_SIM} exited with code 5" in stderr and "controller lost at t = " in stderr
    summary = summary_line(stdout, "thor-launch")
    sim = summary["nodes"][topics_ext.NODE_SIM]
    assert summary["exit_codes"][topics_ext.NODE_SIM] == 5
    lost = sim["controller_lost_at_s"]
    assert sim["command_timeouts"] == 3 and lost is not None and lost < 19.0
    assert sim["sim_time_s"] == pytest.approx(lost + 1.0, abs=0.005)  # --failsafe 1 s, not the 20 s
    assert any(f.startswith("controller lost at t = ") for f in summary["faults"])
    # killed: metadata.yaml was written at the start; the file reads up to its last chunk
    assert (out / "metadata.yaml").exists()
    r = read_recording(out)
    assert r.truncated and len(r.imu.t) > 0
    n_before = sum(n for _t, n in r.topics.values())
    # the recorder recorded the fail-safe second: sensors after the last command, motors cut
    assert r.imu.t[-1] > r.actuators.t[-1] + 0.5
    mcap_file = next(out.glob("*.mcap"))
    assert sum(_rosbags_counts(out).values()) == n_before == _indexed_mcap_count(mcap_file)
    lost_imu = sim["published"][names.TOPIC_IMU] - r.topics[names.TOPIC_IMU][1]
    print(f"SIGKILLed recorder (16 KiB chunks): {lost_imu} of {sim['published'][names.TOPIC_IMU]} IMU samples "
          f"not in the bag ({lost_imu / 500:.2f} s of sim time)")
    fixed = subprocess.run([sys.executable, "-c", "import sys; from thor_msgs_py.record import recover_main; "
                            "sys.exit(recover_main(sys.argv[1:]))", str(out)],
                           capture_output=True, text=True, timeout=60, env=child_env())
    assert fixed.returncode == 0, fixed.stderr
    assert "repaired" in fixed.stdout
    r2 = read_recording(out)
    assert not r2.truncated and (out / "metadata.yaml").is_file()
    assert sum(n for _t, n in r2.topics.values()) == n_before
    assert r2.topics[names.TOPIC_IMU][1] <= sim["published"][names.TOPIC_IMU]
    np.testing.assert_array_equal(r2.imu.gyro, r.imu.gyro)


def test_killed_controller_the_sequencer_reports_it_and_goes_to_its_safe_mode(tmp_path):
    """With the sequencer node: the controller SIGKILLed mid-flight; the simulator runs on,
    the sequencer reports the lost controller and goes to ABORT, the recorder records on."""
    before = shm_files()
    out = tmp_path / "lost"
    proc = launch(out, "--vehicle", "mini", "--scenario", "ft_a", "--duration", 8.0, "--sequencer",
                  "--command-timeout", 0.1, "--timeout", 120)
    try:
        _kill_controller_in_flight(out)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
        cleanup_shm(before)
    assert f"{topics_ext.NODE_CONTROLLER} exited with code -9" in stderr
    summary = summary_line(stdout, "thor-launch")
    assert summary["exit_codes"][topics_ext.NODE_SIM] == 5 and summary["exit_codes"][topics_ext.NODE_SEQUENCER] == 0
    sim, seq = summary["nodes"][topics_ext.NODE_SIM], summary["nodes"][topics_ext.NODE_SEQUENCER]
    assert sim["sim_time_s"] == pytest.approx(sim["controller_lost_at_s"] + 1.0, abs=0.005)
    assert sim["command_timeouts"] == 3
    assert seq["abort_reason"] == "controller_lost" and seq["mode"] == "ABORT"
    r = read_recording(out)
    last_command = float(r.actuators.t[-1])
    # found at the first tick it computed more than the timeout (0.1 s of sim time) after the
    # last command (with the simulator running free it may skip ticks: counted)
    assert seq["controller_lost_at_s"] > last_command + 0.1
    # the stamped setpoints switch to ABORT at the tick the fault was found; the unstamped
    # /thor/mode is logged at the recorder's clock, which the free-running simulator has moved on
    sps = [convert.phase_setpoint_from_msg(deserialize_message(bytes(payload), convert.topic_class(
        topics_ext.TOPIC_SEQUENCER_SETPOINT))) for _t, _ty, _log, payload in iter_raw(
        out, topics=[topics_ext.TOPIC_SEQUENCER_SETPOINT])]
    k = next(i for i, sp in enumerate(sps) if sp.phase == "ABORT")
    first_abort = sps[k]
    assert k > 0 and sps[k - 1].stamp_ns * 1e-9 <= last_command + 0.1 + 1e-9
    assert first_abort.stamp_ns - sps[k - 1].stamp_ns == 4_000_000 or seq["skipped_ticks"] > 0
    assert first_abort.stamp_ns * 1e-9 == pytest.approx(seq["controller_lost_at_s"], abs=1e-9)
    assert all(sp.phase == "ABORT" for sp in sps if sp.stamp_ns >= first_abort.stamp_ns)
    assert r.mode.mode[-1] == "ABORT" and r.mode.t[-1] >= seq["controller_lost_at_s"] - 1e-9
    assert r.imu.t[-1] > last_command + 0.9  # recorded on, through the fail-safe
    log = (Path(str(out) + ".logs") / "sequencer.log").read_text()
    assert "controller lost at t = " in log


def test_sigint_to_the_launcher_closes_every_bag_and_loses_nothing(tmp_path):
    before = shm_files()
    out = tmp_path / "interrupted"
    proc = launch(out, "--duration", 60.0, "--timeout", 120)
    try:
        wait_for_text(Path(str(out) + ".logs") / "sim.log", "lockstep run of")
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
        cleanup_shm(before)
    assert proc.returncode == 0, stderr
    summary = summary_line(stdout, "thor-launch")
    assert summary["stopped_by_signal"] == signal.SIGINT
    sim = summary["nodes"][topics_ext.NODE_SIM]
    assert 0 < sim["sim_time_s"] < 60.0
    r = read_recording(out)
    assert not r.truncated and (out / "metadata.yaml").is_file()
    recorded = {t: n for t, (_ty, n) in r.topics.items()}
    for topic, n in sim["published"].items():
        if topic != topics_ext.TOPIC_DIAGNOSTICS:
            assert recorded.get(topic) == n, (topic, stderr, summary)
    ctl = summary["nodes"][topics_ext.NODE_CONTROLLER]
    assert recorded[names.TOPIC_ACTUATORS] == ctl["published"][names.TOPIC_ACTUATORS]


def test_launcher_rejects_bad_arguments_in_one_line(tmp_path):
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    for args, word in ((["--out", tmp_path / "full"], "never overwritten"),
                       (["--out", tmp_path / "a", "--params-file", tmp_path / "none.yaml"], "--params-file"),
                       (["--out", tmp_path / "b", "--chunk-size", "10"], "--chunk-size")):
        proc = subprocess.run([sys.executable, "-m", "thor_msgs_py.launch", "flight", *map(str, args)],
                              capture_output=True, text=True, timeout=60, env=child_env())
        assert proc.returncode == 2
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and word in lines[0]


def test_launcher_reports_a_node_that_fails_to_start(tmp_path):
    before = shm_files()
    proc = launch(tmp_path / "bad", "--vehicle", "no_such_vehicle", "--duration", 1.0, "--timeout", 60)
    stdout, stderr = proc.communicate(timeout=120)
    cleanup_shm(before)
    assert proc.returncode == 1
    assert f"{topics_ext.NODE_SIM} exited with code 2" in stderr and "no_such_vehicle" in stderr


def test_bag_recover_cli_names_a_missing_recording(tmp_path):
    proc = subprocess.run([sys.executable, "-c", "import sys; from thor_msgs_py.record import recover_main; "
                           "sys.exit(recover_main(sys.argv[1:]))", str(tmp_path / "nope")],
                          capture_output=True, text=True, timeout=60, env=child_env())
    assert proc.returncode == 1
    assert proc.stderr.strip().count("\n") == 0 and "nope" in proc.stderr and "no such" in proc.stderr


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


def _udp_sockets(pid):
    """(local address, port, rx_queue bytes) of every UDP socket of process ``pid``."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    out = []
    with open("/proc/net/udp") as f:
        for line in f.read().splitlines()[1:]:
            fields = line.split()
            if fields[9] in inodes:
                ip, port = fields[1].split(":")
                addr = ".".join(str(int(ip[i:i + 2], 16)) for i in (6, 4, 2, 0))
                out.append((addr, int(port, 16), int(fields[4].split(":")[1], 16)))
    with open("/proc/net/udp6") as f:
        assert not any(line.split()[9] in inodes for line in f.read().splitlines()[1:]), "an IPv6 socket"
    return out


def _assert_nothing_from_outside_is_read(pids, domain_id):
    """Every socket Fast DDS reads is bound to 127.0.0.1; the others (send sockets) are never
    read: a datagram sent to them stays in their receive queue."""
    from thor_msgs_py.domain import discovery_port

    rtps_ports = {discovery_port(domain_id, p) + k for p in range(120) for k in (0, 1)}
    others = []
    segments = set()
    for name, pid in pids.items():
        socks = _udp_sockets(pid)
        assert socks, name
        assert any(port in rtps_ports and addr == "127.0.0.1" for addr, port, _rx in socks), (name, socks)
        with open(f"/proc/{pid}/maps") as f:  # each maps its own segment and those it reads from
            segments |= {line.split()[-1] for line in f if "/dev/shm/fastrtps_" in line and "port" not in line}
        for addr, port, _rx in socks:
            # a socket on another address is probed below, whatever its port: a send socket's
            # ephemeral port can fall inside the domain's RTPS port range (with a random domain id
            # above ~100 that range lies within the kernel's ephemeral ports), and a receiving
            # socket, RTPS port or not, would read the probe
            if addr != "127.0.0.1":
                others.append((name, pid, addr, port))
    # one shared-memory transport per process (a second one sent every sample twice)
    assert len(segments) == len(pids), segments
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for _name, _pid, addr, port in others:
        probe.sendto(b"not RTPS", ("127.0.0.1" if addr == "0.0.0.0" else addr, port))
    time.sleep(1.0)
    for name, pid, addr, port in others:
        rx = {p: q for _a, p, q in _udp_sockets(pid)}
        assert rx.get(port, 0) > 0, f"{name}: the datagram sent to {addr}:{port} was read"
    return others


def test_a_sigkilled_launcher_takes_its_nodes_with_it_and_the_bag_is_closed(tmp_path):
    """SIGKILL of thor-launch mid-flight: the kernel's parent-death signal (SIGTERM) stops
    every node within seconds, the recorder closing its bag. On the way: every socket the
    nodes read is on 127.0.0.1."""
    before = shm_files()
    out = tmp_path / "orphans"
    proc = launch(out, "--duration", 60.0, "--timeout", 120)
    try:
        pids = _pids(out)
        wait_for_text(Path(str(out) + ".logs") / "sim.log", "lockstep run of")
        domain = int(re.search(r"ROS domain (\d+)", proc.stdout.readline()).group(1))
        others = _assert_nothing_from_outside_is_read(pids, domain)
        kill(proc.pid)
        proc.wait(timeout=30)
        deadline = time.monotonic() + 15.0
        while any(_alive(p) for p in pids.values()) and time.monotonic() < deadline:
            time.sleep(0.1)
        gone_after = 15.0 - (deadline - time.monotonic())
        alive = {n: p for n, p in pids.items() if _alive(p)}
    finally:
        for p in _pids(out).values():
            kill(p)
        if proc.poll() is None:
            proc.kill()
        cleanup_shm(before)
    assert not alive, f"still running {gone_after:.1f} s after the launcher's SIGKILL: {alive}"
    print(f"nodes gone {gone_after:.1f} s after SIGKILL of the launcher; send-only sockets off loopback: {others}")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = read_recording(out)  # closed by the recorder on its SIGTERM: no warning
    assert not r.truncated and (out / "metadata.yaml").is_file() and len(r.imu.t) > 100


def test_in_realtime_a_killed_recorder_loses_one_chunk_and_a_killed_controller_ends_the_flight(tmp_path):
    """Realtime (sim time = wall time), with a controller that takes 3 s to start: sim time
    waits for it. The recorder SIGKILLed 1.5 s into the flight leaves a
    bag the foreign readers open, ending at most a chunk period (0.25 s) plus delivery before
    the kill; the controller SIGKILLed at 2.5 s is lost controller_lost_s (0.25 s) after its
    last command, and the fail-safe ends the flight 1 s later (exit 5)."""
    before = shm_files()
    out = tmp_path / "rt"
    proc = launch(out, "--mode", "realtime", "--duration", 20.0, "--timeout", 120,
                  "--controller", "controllers_for_tests:slow_to_start")
    try:
        pids = _pids(out)
        wait_for_text(Path(str(out) + ".logs") / "sim.log", "realtime run of")
        started = time.monotonic()
        time.sleep(1.5)
        kill(pids[topics_ext.NODE_RECORDER])
        killed_at = time.monotonic() - started
        time.sleep(1.0)
        kill(pids[topics_ext.NODE_CONTROLLER])
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
        cleanup_shm(before)
    assert proc.returncode == 1
    summary = summary_line(stdout, "thor-launch")
    sim = summary["nodes"][topics_ext.NODE_SIM]
    assert summary["exit_codes"][topics_ext.NODE_SIM] == 5, stderr
    # sim time started once the controller (3 s to start) was up and had answered tick 0
    assert sim["graph_wait_s"] > 3.0 and sim["first_command_wait_s"] is not None
    lost, newest = sim["controller_lost_at_s"], sim["newest_command_s"]
    assert 0.25 <= lost - newest <= 0.26, (lost, newest)  # controller_lost_s after its last command
    assert sim["sim_time_s"] == pytest.approx(lost + 1.0, abs=0.005)
    assert "fault: controller lost at t = " in stderr
    r = read_recording(out)  # readable as it is (a warning: not closed)
    assert r.truncated and r.actuators.t[0] == 0.0 and r.imu.t[0] == 0.0  # tick 0 answered, then sim time
    mcap_file = next(out.glob("*.mcap"))
    n = sum(c for _t, c in r.topics.values())
    assert sum(_rosbags_counts(out).values()) == n == _indexed_mcap_count(mcap_file)
    loss_s = killed_at - float(r.imu.t[-1])
    # the kill is timed by the wall clock, the bag by sim time, which falls behind the wall clock
    # by up to the sim's largest lag on a loaded machine (0.49 s "lost" once with 2 cores busy)
    lag_s = float(sim["max_lag_ms"]) / 1e3
    print(f"realtime recorder SIGKILLed at {killed_at:.2f} s: the bag ends at {r.imu.t[-1]:.3f} s "
          f"({loss_s:.3f} s lost; sim time at most {lag_s:.3f} s behind the wall clock); controller lost "
          f"{lost - newest:.3f} s after its last command")
    assert -0.05 < loss_s < 0.25 + 0.2 + lag_s


def test_a_recorder_stopped_for_4_s_in_a_lockstep_flight_slows_it_and_loses_nothing(tmp_path):
    # Without the simulator's flow control (ack_timeout_s:=0) the IMU writer's history (8000
    # samples, ~2.7 s of wall at 6x) wraps while the recorder cannot acknowledge: the same
    # stop lost 640 of 10000 IMU samples (the recorder's `lost` counted all 640).
    out = tmp_path / "bag"
    with launched(out, "--duration", 20.0, "--timeout", 120) as proc:
        pids = _pids(out)
        wait_for_text(Path(str(out) + ".logs") / "sim.log", "lockstep run of")
        time.sleep(0.3)
        kill(pids[topics_ext.NODE_RECORDER], signal.SIGSTOP)
        time.sleep(4.0)
        kill(pids[topics_ext.NODE_RECORDER], signal.SIGCONT)
        stdout, stderr = proc.communicate(timeout=180)
    assert proc.returncode == 0, stderr
    summary = summary_line(stdout, "thor-launch")
    sim = summary["nodes"][topics_ext.NODE_SIM]
    ctl = summary["nodes"][topics_ext.NODE_CONTROLLER]
    gate = sim["ack_gate"]
    print(f"recorder stopped 4 s: the simulator waited {gate['wait_s']:.2f} s in {gate['waits']} waits "
          f"(longest {gate['max_wait_s']:.2f} s), sim-time factor {sim['sim_time_factor']:.2f}")
    assert summary["faults"] == [] and gate["timeouts"] == {}
    assert gate["max_wait_s"] > 1.0  # it did wait for the stopped recorder
    assert summary["nodes"][topics_ext.NODE_RECORDER]["lost"] == {}
    recorded = {t: n for t, (_ty, n) in read_recording(out).topics.items()}
    for topic, n in sim["published"].items():
        if topic != topics_ext.TOPIC_DIAGNOSTICS:
            assert recorded.get(topic) == n, topic
    assert recorded[names.TOPIC_ACTUATORS] == ctl["published"][names.TOPIC_ACTUATORS] == 5000


def test_a_reader_the_simulator_cannot_wait_for_is_a_fault_and_the_recorder_counts_what_it_lost():
    from thor_msgs_py.launch import faults

    found = faults({topics_ext.NODE_SIM: {"ack_gate": {"timeouts": {"/thor/imu": 2}}},
                    topics_ext.NODE_RECORDER: {"lost": {"/thor/imu": 4753, "/clock": 0}}})
    assert found == ["a reliable reader did not catch up within ack_timeout_s (/thor/imu 2x): the simulator "
                     "ran on, messages may be missing from it",
                     "the recorder lost 4753 /thor/imu messages before they reached it (not in the recording)"]
    assert faults({topics_ext.NODE_SIM: {"ack_gate": {"timeouts": {}}}, topics_ext.NODE_RECORDER: {"lost": {}}}) == []


def test_two_launchers_two_seconds_apart_fly_on_two_domains_without_crosstalk(tmp_path):
    before = shm_files()
    procs = {}
    try:
        procs["a"] = launch(tmp_path / "a", "--duration", 8.0, "--timeout", 120)
        time.sleep(2.0)
        procs["b"] = launch(tmp_path / "b", "--duration", 3.0, "--timeout", 120)
        results = {k: p.communicate(timeout=180) for k, p in procs.items()}
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
        cleanup_shm(before)
    summaries = {}
    for k, p in procs.items():
        assert p.returncode == 0, results[k][1]
        summaries[k] = summary_line(results[k][0], "thor-launch")
    a, b = summaries["a"], summaries["b"]
    print(f"two launchers 2 s apart: A on domain {a['domain_id']}, B on {b['domain']}")
    assert a["domain_id"] != b["domain_id"] and a["flight_id"] != b["flight_id"]
    assert "in use by thor-launch" in b["domain"], b["domain"]
    for k, s in summaries.items():
        sim, ctl = s["nodes"][topics_ext.NODE_SIM], s["nodes"][topics_ext.NODE_CONTROLLER]
        assert s["faults"] == [] and sim["rejected_commands"] == {} and sim["command_timeouts"] == 0
        r = read_recording(tmp_path / k)
        recorded = {t: n for t, (_ty, n) in r.topics.items()}
        for topic, n in sim["published"].items():
            if topic != topics_ext.TOPIC_DIAGNOSTICS:
                assert recorded.get(topic) == n, (k, topic)  # its own flight, all of it, nothing else
        assert recorded[names.TOPIC_ACTUATORS] == ctl["published"][names.TOPIC_ACTUATORS]
        assert r.imu.t[0] == 0.0 and r.mode.t[0] == 0.0


def _stray_command_publisher(domain_id):
    """A process on ``domain_id`` publishing /thor/actuators of another flight every 10 ms
    (what a thor-play of a bag does)."""
    code = textwrap.dedent("""
        import sys, time
        import thor_msgs_py.env
        import rclpy
        from thor_msgs_py import convert, names, qos
        from thor_msgs_py.samples import ActuatorSample
        rclpy.init()
        node = rclpy.create_node("stray_player")
        pub = node.create_publisher(convert.topic_class(names.TOPIC_ACTUATORS), names.TOPIC_ACTUATORS,
                                    qos.COMMAND_PUB)
        codec = convert.CommandCodec("an_old_flight")
        print("up", flush=True)
        k = 0
        while True:
            pub.publish(codec.encode(ActuatorSample(k * 4_000_000, (1.0, 1.0, 0.3, 0.3, 1.0, 1.0))))
            k += 1
            time.sleep(0.01)
    """)
    env = {**child_env(), "ROS_DOMAIN_ID": str(domain_id)}
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, env=env)
    assert proc.stdout.readline().strip() == "up"
    return proc


def test_a_busy_domain_asked_for_is_refused_and_with_allow_busy_a_stray_publisher_does_not_stop_the_flight(tmp_path):
    from thor_msgs_py.domain import participants_on

    before = shm_files()
    domain = (int(os.environ.get("ROS_DOMAIN_ID", "0")) + 37) % 100 + 1
    stray = _stray_command_publisher(domain)
    try:
        deadline = time.monotonic() + 10
        while not participants_on(domain) and time.monotonic() < deadline:
            time.sleep(0.05)
        refused = subprocess.run([sys.executable, "-m", "thor_msgs_py.launch", "flight", "--out", str(tmp_path / "x"),
                                  "--domain-id", str(domain)], capture_output=True, text=True, timeout=60,
                                 env=child_env())
        # realtime: 4 s of wall time in which the stray's commands reach the simulator, whatever
        # the discovery delay between the two processes (seen up to 2.5 s)
        proc = launch(tmp_path / "busy", "--mode", "realtime", "--duration", 4.0, "--domain-id", domain,
                      "--allow-busy-domain", "--timeout", 120)
        stdout, stderr = proc.communicate(timeout=180)
    finally:
        stray.kill()
        stray.wait()
        cleanup_shm(before)
    print(f"busy --domain-id: {refused.stderr.strip()}")
    assert refused.returncode == 2 and not (tmp_path / "x").exists()
    lines = refused.stderr.strip().splitlines()
    assert len(lines) == 1 and f"ROS domain {domain} is in use" in lines[0] and "PID" in lines[0], lines
    assert proc.returncode == 0, stderr  # it started although another node publishes /thor/actuators
    summary = summary_line(stdout, "thor-launch")
    sim = summary["nodes"][topics_ext.NODE_SIM]
    print(f"beside a stray /thor/actuators publisher (--allow-busy-domain): accepted {sim['commands_accepted']} "
          f"for {sim['ticks']} ticks, rejected {sim['rejected_commands']}")
    assert sim["sim_time_s"] == pytest.approx(4.0) and sim["controller_lost_at_s"] is None
    assert sim["rejected_commands"].get("foreign", 0) > 10 and sim["commands_accepted"] > 900
    assert any("of another flight" in f for f in summary["faults"])
    # the recorder takes both (one domain); the flight id tells them apart
    frames = defaultdict(int)
    for _topic, _type, _log, payload in iter_raw(tmp_path / "busy", topics=[names.TOPIC_ACTUATORS]):
        frames[cdr.decode_joint_state(bytes(payload)).frame_id] += 1
    assert frames[summary["flight_id"]] == summary["nodes"][topics_ext.NODE_CONTROLLER]["published"][names.TOPIC_ACTUATORS]
    assert frames["an_old_flight"] > 10


def test_a_plugin_raising_system_exit_ends_the_flight_as_its_error(tmp_path):
    before = shm_files()
    out = tmp_path / "exit"
    proc = launch(out, "--duration", 2.0, "--extra-physics", "plugins_for_tests:system_exit_at_half_a_second",
                  "--timeout", 120)
    stdout, stderr = proc.communicate(timeout=180)
    cleanup_shm(before)
    assert proc.returncode == 1
    assert f"{topics_ext.NODE_SIM} exited with code 3" in stderr
    assert "plugins_for_tests:system_exit_at_half_a_second" in stderr and "SystemExit" in stderr
    r = read_recording(out)
    assert not r.truncated and r.imu.t[-1] == pytest.approx(0.5, abs=0.01)
