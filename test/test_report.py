"""thor-report: phases, altitude lost and message counts from a recording (no ground truth)."""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from thor_dynamics.report import summarize
from thor_msgs_py import names
from thor_msgs_py.recording import RecordingWriter, read_recording
from thor_msgs_py.samples import ActuatorSample, ImuSample, MagSample, ModeSample, PoseSample


def _synthetic(path: Path) -> None:
    """10 s hover at 1 m, FT 10-12 s dipping to 0.7 m, then cruise east at 8 m/s."""
    with RecordingWriter(path) as w:
        for mode, t in (("HOVER", 0.0), ("FT_A", 10.0), ("FT_B", 11.0), ("CRUISE", 12.0)):
            w.write(names.TOPIC_MODE, ModeSample(int(t * 1e9), mode))
        for k in range(0, 2000):
            t = k / 100.0
            ns = int(round(t * 1e9))
            if t < 10:
                pos = (0.01 * math.sin(t), 0.0, 1.0)
            elif t < 12:
                pos = (0.0, 0.0, 1.0 - 0.3 * math.sin(math.pi * (t - 10) / 2))
            else:
                pos = (8.0 * (t - 12), 0.0, 1.0)
            w.write(names.TOPIC_MOCAP_POSE, PoseSample(ns, pos, (1.0, 0.0, 0.0, 0.0)))
            w.write(names.TOPIC_IMU, ImuSample(ns, (0.0, 0.0, 31.0 if t < 10 else 0.0), (0.0, 0.0, 9.8)))
            w.write(names.TOPIC_MAG, MagSample(ns, (0.0, 4e-5, 1e-5)))
            w.write(names.TOPIC_ACTUATORS, ActuatorSample(ns, (0.5, 0.5, 0.0, 0.0, 0.262, 0.262)))


def test_summary_of_a_synthetic_flight(tmp_path):
    _synthetic(tmp_path / "f")
    s = summarize(read_recording(tmp_path / "f"))
    assert [p["mode"] for p in s["phases"]] == ["HOVER", "FT_A", "FT_B", "CRUISE"]
    assert s["phases"][1]["duration_s"] == pytest.approx(1.0)
    assert s["transition"]["altitude_lost_m"] == pytest.approx(0.3, abs=2e-3)
    assert s["hover"]["extent_x_m"] == pytest.approx(0.02, abs=2e-3)
    assert s["hover"]["omega_z_mean_rad_s"] == pytest.approx(31.0)
    assert s["cruise"]["ground_speed_mean_m_s"] == pytest.approx(8.0, rel=1e-3)
    assert s["messages"][names.TOPIC_IMU] == 2000


def test_report_cli(tmp_path):
    _synthetic(tmp_path / "f")
    exe = Path(sys.executable).parent / "thor-report"
    proc = subprocess.run([str(exe), str(tmp_path / "f"), "--out", str(tmp_path / "r")], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "| FT_B | 11.00 | 12.00 | 1.00 |" in proc.stdout
    for f in ("summary.md", "summary.json", "timeseries.png", "track_xy.png"):
        assert (tmp_path / "r" / f).exists()
    bad = subprocess.run([str(exe), str(tmp_path / "nope")], capture_output=True, text=True)
    assert bad.returncode == 2 and "nope" in bad.stderr and "Traceback" not in bad.stderr


def test_report_and_plot_say_when_imu_samples_are_nan_and_the_recording_is_truncated(tmp_path):
    """NaN IMU samples and a truncated recording: summary.md says both at the top, the
    figures' captions too, thor-plot writes data_quality.md; the statistics skip the NaNs."""
    import shutil

    folder = tmp_path / "f"
    with RecordingWriter(folder, chunk_size=4096) as w:
        w.write(names.TOPIC_MODE, ModeSample(0, "HOVER"))
        for k in range(2000):
            ns = k * 10_000_000
            gyro = (math.nan, 0.0, math.nan) if 500 <= k < 520 else (0.0, 0.0, 31.0)
            w.write(names.TOPIC_IMU, ImuSample(ns, gyro, (0.0, 0.0, 9.8)))
            w.write(names.TOPIC_MOCAP_POSE, PoseSample(ns, (0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0)))
            w.write(names.TOPIC_MAG, MagSample(ns, (0.0, 4e-5, 1e-5)))
            w.write(names.TOPIC_ACTUATORS, ActuatorSample(ns, (0.5, 0.5, 0.0, 0.0, 0.262, 0.262)))
    data = (folder / "f_0.mcap").read_bytes()
    (cut := tmp_path / "cut.mcap").write_bytes(data[:len(data) * 3 // 4])
    exe = Path(sys.executable).parent
    proc = subprocess.run([str(exe / "thor-report"), str(cut), "--out", str(tmp_path / "r")],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    md = (tmp_path / "r" / "summary.md").read_text()
    head = md.split("| phase |")[0]
    print(head)
    assert "## Data quality" in head and "truncated" in head
    assert "20 of " in head and "IMU samples hold NaN or inf (first at t = 5.000 s)" in head
    assert "mean omega_z 31.00 rad/s" in md  # the NaNs are skipped, not averaged in
    assert "truncated" in proc.stderr and "NaN" in proc.stderr
    # thor-plot on the complete recording: the NaNs only
    shutil.rmtree(tmp_path / "r")
    plot = subprocess.run([str(exe / "thor-plot"), str(folder), "--out", str(tmp_path / "p")],
                          capture_output=True, text=True)
    assert plot.returncode == 0, plot.stderr
    notes = (tmp_path / "p" / "data_quality.md").read_text()
    assert "IMU samples hold NaN" in notes and "truncated" not in notes
    assert str(tmp_path / "p" / "data_quality.md") in plot.stdout
    # a clean recording has no such notes
    _synthetic(tmp_path / "clean")
    assert summarize(read_recording(tmp_path / "clean"))["data_quality"] == []
