"""Yaw-rate lock (Eq. 22) in closed loop with sensor noise: hold and step response."""
from __future__ import annotations

import math

import numpy as np
import pytest

from thor_control.yaw_rate import YawRateGains, YawRatePI
from thor_dynamics.scenarios import run_scenario
from thor_msgs_py.recording import read_recording


def test_steady_hover_holds_omega_z(tmp_path, spartan):
    run_scenario(spartan, "hover", 3, tmp_path / "h", duration_s=20.0)
    imu = read_recording(tmp_path / "h").imu
    late = imu.t > 10.0
    rms = math.sqrt(np.mean((imu.gyro[late, 2] - spartan.control.omega_z_target_rad_s) ** 2))
    assert rms < 0.5


def test_omega_steps_settle_without_overshoot(tmp_path, spartan):
    """drag_test steps 28 -> 33 rad/s (Fig. 10): overshoot below 10 % of each step."""
    run_scenario(spartan, "drag_test", 3, tmp_path / "d", duration_s=36.0)
    imu = read_recording(tmp_path / "d").imu
    t = imu.t
    w = np.convolve(imu.gyro[:, 2], np.ones(25) / 25, mode="same")  # 50 ms mean: noise, not overshoot
    targets = [28.0, 29.0, 30.0, 31.0, 32.0, 33.0]
    for k in range(1, len(targets)):
        seg = (t > 6 * k + 0.05) & (t < 6 * k + 5.95)
        step = targets[k] - targets[k - 1]
        overshoot = (w[seg].max() - targets[k]) / step
        assert overshoot < 0.10, (targets[k], overshoot)
        assert abs(imu.gyro[(t > 6 * k + 4.0) & (t < 6 * k + 5.9), 2].mean() - targets[k]) < 0.15


def test_pi_quality_bar():
    pi = YawRatePI(YawRateGains(0.082, 0.04))
    assert pi.update(0.0, 0.0, 0.004) == 0.0  # all-zero input, zero output
    for _ in range(1000):  # saturated high: the integrator stops growing
        pi.update(0.0, 31.0, 0.004)
    i_sat = pi.integral
    pi.update(0.0, 31.0, 0.004)
    assert pi.integral == i_sat and pi.status.saturated
    out = pi.status.output
    assert pi.update(float("nan"), 31.0, 0.004) == out and pi.status.invalid_input
    pi.update(31.0, 31.0, -1.0)
    pi.update(31.0, 31.0, 1e6)
    assert pi.status.dt_clamped_count == 2
    pi.reset(0.45)
    assert pi.update(31.0, 31.0, 0.004) == pytest.approx(0.45)
