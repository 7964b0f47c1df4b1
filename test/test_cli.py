"""The command lines run headless on small inputs; bad input gets a one-line error."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from thor_msgs_py.recording import read_recording

BIN = Path(sys.executable).parent
HERE = Path(__file__).parent


def run(*args, check_rc=None):
    env = dict(os.environ, PYTHONPATH=str(HERE))
    proc = subprocess.run([str(BIN / args[0]), *args[1:]], capture_output=True, text=True, env=env, timeout=300)
    if check_rc is not None:
        assert proc.returncode == check_rc, proc.stderr + proc.stdout
    return proc


@pytest.mark.parametrize("scenario", ["hover", "drag_test", "lift_test", "flap_collective", "open_loop"])
def test_every_scenario_records(tmp_path, scenario):
    out = tmp_path / scenario
    proc = run("thor-sim", "run", "--vehicle", "spartan", "--scenario", scenario, "--seed", "3",
               "--duration", "2", "--out", str(out), check_rc=0)
    summary = json.loads(proc.stdout)
    assert summary["error"] is None and summary["scenario"] == scenario
    rec = read_recording(out)
    assert rec.missing_required == ()
    assert rec.ground_truth is not None
    assert len(rec.imu.t) == pytest.approx(1000, abs=2)


def test_drag_test_tracks_the_omega_steps(tmp_path):
    """Fig. 10 experiment: the PI of Eq. (22) holds each omega_z step (28 -> 33 rad/s)."""
    out = tmp_path / "drag.mcap"
    run("thor-sim", "run", "--scenario", "drag_test", "--duration", "36", "--out", str(out), check_rc=0)
    rec = read_recording(out)
    t, w = rec.imu.t, rec.imu.gyro[:, 2]
    # the first step includes the spin-up from rest and the lift-off; judge the later ones
    for k, target in list(enumerate([28.0, 29.0, 30.0, 31.0, 32.0, 33.0]))[1:]:
        seg = (t > 6 * k + 4.0) & (t < 6 * k + 6.0)
        assert abs(w[seg].mean() - target) < 0.15, (target, w[seg].mean())


def test_plot_writes_pngs(tmp_path):
    out = tmp_path / "rec"
    run("thor-sim", "run", "--duration", "1", "--out", str(out), check_rc=0)
    proc = run("thor-plot", str(out), "--out", str(tmp_path / "plots"), check_rc=0)
    for name in ("timeseries.png", "track_xy.png"):
        f = tmp_path / "plots" / name
        assert f.exists() and f.stat().st_size > 10_000
        assert str(f) in proc.stdout


@pytest.mark.parametrize("args, words", [
    (["--vehicle", "falcon"], "unknown vehicle 'falcon'"),
    (["--scenario", "loop_the_loop"], "--scenario 'loop_the_loop': unknown"),
    (["--disable", "warp_drive"], "unknown effect 'warp_drive'"),
    (["--extra-physics", "no_such_mod:f"], "cannot import module 'no_such_mod'"),
    (["--duration", "-3"], "--duration -3.0: must be > 0"),
    (["--scenario", "full_flight", "--vehicle", "spartan"], "--scenario full_flight --vehicle spartan:"),
])
def test_sim_bad_input(tmp_path, args, words):
    proc = run("thor-sim", "run", "--out", str(tmp_path / "x"), *args)
    assert proc.returncode == 2
    assert words in proc.stderr
    assert "Traceback" not in proc.stderr


def test_sim_refuses_to_overwrite(tmp_path):
    out = tmp_path / "rec"
    run("thor-sim", "run", "--duration", "0.5", "--out", str(out), check_rc=0)
    proc = run("thor-sim", "run", "--duration", "0.5", "--out", str(out))
    assert proc.returncode == 2 and "already exists" in proc.stderr
    run("thor-sim", "run", "--duration", "0.5", "--out", str(out), "--force", check_rc=0)


def test_sim_plugin_failure_exit_code_and_readable_recording(tmp_path):
    out = tmp_path / "rec"
    proc = run("thor-sim", "run", "--duration", "3", "--out", str(out),
               "--extra-physics", "plugins_for_tests:raises_after_one_second")
    assert proc.returncode == 3
    assert "plugins_for_tests:raises_after_one_second" in proc.stderr and "Traceback" not in proc.stderr
    rec = read_recording(out)
    assert rec.imu.t[-1] > 0.9


def test_plot_bad_input(tmp_path):
    bogus = tmp_path / "bogus.mcap"
    bogus.write_bytes(b"not an mcap file at all")
    proc = run("thor-plot", str(bogus))
    assert proc.returncode == 2 and str(bogus) in proc.stderr and "Traceback" not in proc.stderr
    proc = run("thor-plot", str(tmp_path / "missing"))
    assert proc.returncode == 2 and "missing" in proc.stderr
