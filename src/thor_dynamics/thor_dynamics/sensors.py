"""Sensor models: IMU (gyro, specific force), magnetometer, motion capture, ground truth.

Every random draw comes from the ``np.random.Generator`` passed in, so one seed gives one
recording. Noise is white Gaussian per sample; biases are constant per run (drawn once).
The IMU carries no orientation estimate (``orientation_wxyz=None``): estimation belongs
to the controller side.
"""
from __future__ import annotations

import math

import numpy as np

from thor_msgs_py.samples import ImuSample, MagSample, OdomSample, PoseSample

from .model import IP, IQ, IV, IW, rotation_matrix
from .params import VehicleParams


def _vec3(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])


class SensorSuite:
    """Draws sensor samples from states.

    Parameters
    ----------
    params : VehicleParams
        ``sensors`` group gives noise levels and rates; ``environment`` the Earth field.
    rng : np.random.Generator
        Source of every random draw.
    noise : bool
        False gives ideal sensors (biases and noise zero), for tests.
    """

    def __init__(self, params: VehicleParams, rng: np.random.Generator, noise: bool = True) -> None:
        self.p = params
        self.rng = rng
        self.noise = noise
        s = params.sensors
        k = 1.0 if noise else 0.0
        self.gyro_bias = k * rng.normal(0.0, s.gyro_bias_sigma_rad_s, 3)
        self.accel_bias = k * rng.normal(0.0, s.accel_bias_sigma_m_s2, 3)
        self.field_world = np.array(params.environment.magnetic_field_world_t)

    def _n(self, sigma: float, size: int = 3) -> np.ndarray:
        if not self.noise or sigma == 0.0:
            return np.zeros(size)
        return self.rng.normal(0.0, sigma, size)

    def imu(self, stamp_ns: int, x: np.ndarray, specific_force_body: np.ndarray) -> ImuSample:
        s = self.p.sensors
        gyro = x[IW] + self.gyro_bias + self._n(s.gyro_noise_rad_s)
        acc = specific_force_body + self.accel_bias + self._n(s.accel_noise_m_s2)
        return ImuSample(stamp_ns, _vec3(gyro), _vec3(acc), None)

    def mag(self, stamp_ns: int, x: np.ndarray) -> MagSample:
        r = np.array(rotation_matrix(x[IQ]), dtype=float)
        field = r.T @ self.field_world + self._n(self.p.sensors.mag_noise_t)
        return MagSample(stamp_ns, _vec3(field))

    def mocap(self, stamp_ns: int, x: np.ndarray) -> PoseSample:
        s = self.p.sensors
        pos = x[IP] + self._n(s.mocap_position_noise_m)
        rot = self._n(s.mocap_attitude_noise_rad)
        angle = float(np.linalg.norm(rot))
        if angle > 0:
            dq = np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * rot / angle])
            q = _quat_mul(x[IQ], dq)
        else:
            q = np.array(x[IQ])
        if q[0] < 0:  # one hemisphere, so that a plot of the components has no sign flips
            q = -q
        qn = q / np.linalg.norm(q)
        return PoseSample(stamp_ns, _vec3(pos), (float(qn[0]), float(qn[1]), float(qn[2]), float(qn[3])))

    @staticmethod
    def ground_truth(stamp_ns: int, x: np.ndarray) -> OdomSample:
        q = x[IQ]
        return OdomSample(stamp_ns, _vec3(x[IP]), (float(q[0]), float(q[1]), float(q[2]), float(q[3])), _vec3(x[IV]),
                          _vec3(x[IW]))


class SampleClock:
    """Fires at ``rate_hz`` on a fixed physics grid: the first step at or after each nominal time."""

    def __init__(self, rate_hz: float, dt_s: float) -> None:
        self.period_steps = 1.0 / (rate_hz * dt_s)
        self.next_index = 0.0

    def due(self, step_index: int) -> bool:
        if step_index + 1e-9 >= self.next_index:
            self.next_index += self.period_steps
            while self.next_index <= step_index:
                self.next_index += self.period_steps
            return True
        return False
