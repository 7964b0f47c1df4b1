"""Faults of the graph in separate processes: a killed controller (with and without the
sequencer node), a killed recorder, SIGINT to the launcher."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from graph_helpers import (cleanup_shm, env as child_env, kill, launch, private_domain, shm_files, summary_line,
                           wait_for_text)
import thor_msgs_py.env  # noqa: F401  (before rclpy)
from rclpy.serialization import deserialize_message

from thor_msgs_py import convert, names, topics_ext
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


def test_killed_controller_then_killed_recorder(tmp_path):
    """Controller SIGKILLed mid-flight: the simulator runs on (last command, counted) and the
    recorder records on. Recorder SIGKILLed later: readable up to its last chunk, and
    thor-bag-recover makes it complete."""
    before = shm_files()
    out = tmp_path / "faults"
    proc = launch(out, "--duration", 6.0, "--chunk-size", 16384, "--command-timeout", 0.1, "--timeout", 120,
                  "--drain", 8.0, "--domain-id", private_domain())
    try:
        pids = _kill_controller_in_flight(out)
        logs = Path(str(out) + ".logs")
        # the flight goes on to its end; the recorder (kept by --drain) is killed after it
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
    summary = summary_line(stdout, "thor-launch")
    sim = summary["nodes"][topics_ext.NODE_SIM]
    assert summary["exit_codes"][topics_ext.NODE_SIM] == 0
    assert sim["sim_time_s"] == pytest.approx(6.0) and sim["command_timeouts"] > 0
    # killed: no metadata.yaml, the MCAP has no footer; what is read stops at a chunk
    assert not (out / "metadata.yaml").exists()
    r = read_recording(out)
    assert r.truncated and len(r.imu.t) > 0
    n_before = sum(n for _t, n in r.topics.values())
    # the recorder kept recording after the controller died (sensors past the last command)
    assert r.imu.t[-1] > r.actuators.t[-1] + 0.5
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
    proc = launch(out, "--vehicle", "mini", "--scenario", "ft_a", "--duration", 4.0, "--sequencer",
                  "--command-timeout", 0.1, "--timeout", 120, "--domain-id", private_domain())
    try:
        _kill_controller_in_flight(out)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
        cleanup_shm(before)
    assert f"{topics_ext.NODE_CONTROLLER} exited with code -9" in stderr
    summary = summary_line(stdout, "thor-launch")
    assert summary["exit_codes"][topics_ext.NODE_SIM] == 0 and summary["exit_codes"][topics_ext.NODE_SEQUENCER] == 0
    sim, seq = summary["nodes"][topics_ext.NODE_SIM], summary["nodes"][topics_ext.NODE_SEQUENCER]
    assert sim["sim_time_s"] == pytest.approx(4.0) and sim["command_timeouts"] > 0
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
    assert r.imu.t[-1] > last_command + 1.0  # recorded on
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
