"""Sensor models: IMU (gyro, specific force), magnetometer, motion capture, ground truth.

Every random draw comes from the ``np.random.Generator`` passed in, so one seed gives one
recording. Noise is white Gaussian per sample; biases are constant per run (drawn once).
The IMU carries no orientation estimate (``orientation_wxyz=None``): estimation belongs
to the controller side.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from thor_msgs_py.samples import ImuSample, MagSample, OdomSample, PoseSample

from .model import IP, IQ, IW, rotation_matrix
from .params import VehicleParams


def _quat_mul(a: Sequence[float], b: Sequence[float]) -> list[float]:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return [
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ]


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
    biases : bool, optional
        The turn-on biases on or off by themselves (default: as ``noise``). They are drawn
        either way, so the noise that follows is the same draw with or without them.
    """

    def __init__(self, params: VehicleParams, rng: np.random.Generator, noise: bool = True,
                 biases: bool | None = None) -> None:
        self.p = params
        self.rng = rng
        self.noise = noise
        s = params.sensors
        k = 1.0 if (noise if biases is None else biases) else 0.0
        self.gyro_bias = k * rng.normal(0.0, s.gyro_bias_sigma_rad_s, 3)
        self.accel_bias = k * rng.normal(0.0, s.accel_bias_sigma_m_s2, 3)
        self.field_world = np.array(params.environment.magnetic_field_world_t)

    def _n(self, sigma: float, size: int = 3) -> list[float]:
        if not self.noise or sigma == 0.0:
            return [0.0] * size
        return self.rng.normal(0.0, sigma, size).tolist()  # type: ignore[no-any-return]

    # The models below work on Python floats (a few us each instead of tens with 3-element
    # numpy arrays: they run at 500 + 250 Hz in the lockstep loop), in the order of
    # operations of the vector forms written beside them.

    def imu(self, stamp_ns: int, x: np.ndarray, specific_force_body: np.ndarray) -> ImuSample:
        """gyro = omega + b_g + n_g; specific force = f + b_a + n_a (body frame)."""
        s = self.p.sensors
        w = x[IW].tolist()
        bg, ba = self.gyro_bias.tolist(), self.accel_bias.tolist()
        ng = self._n(s.gyro_noise_rad_s)
        f = specific_force_body.tolist()
        na = self._n(s.accel_noise_m_s2)
        return ImuSample(stamp_ns, (w[0] + bg[0] + ng[0], w[1] + bg[1] + ng[1], w[2] + bg[2] + ng[2]),
                         (f[0] + ba[0] + na[0], f[1] + ba[1] + na[1], f[2] + ba[2] + na[2]), None)

    def mag(self, stamp_ns: int, x: np.ndarray) -> MagSample:
        """field_body = R(q)^T field_world + n."""
        r = rotation_matrix(x[IQ].tolist())
        b = self.field_world.tolist()
        n = self._n(self.p.sensors.mag_noise_t)
        return MagSample(stamp_ns, tuple(r[0][i] * b[0] + r[1][i] * b[1] + r[2][i] * b[2] + n[i]
                                         for i in range(3)))  # type: ignore[arg-type]

    def mocap(self, stamp_ns: int, x: np.ndarray) -> PoseSample:
        """position + n_p; attitude q (x) exp(n_theta / 2), in the w >= 0 hemisphere, unit."""
        s = self.p.sensors
        p = x[IP].tolist()
        n_p = self._n(s.mocap_position_noise_m)
        rot = self._n(s.mocap_attitude_noise_rad)
        q = x[IQ].tolist()
        angle = math.sqrt(rot[0] * rot[0] + rot[1] * rot[1] + rot[2] * rot[2])
        if angle > 0:
            h = math.sin(angle / 2)
            q = _quat_mul(q, (math.cos(angle / 2), h * rot[0] / angle, h * rot[1] / angle, h * rot[2] / angle))
        if q[0] < 0:  # one hemisphere, so that a plot of the components has no sign flips
            q = [-c for c in q]
        norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        return PoseSample(stamp_ns, (p[0] + n_p[0], p[1] + n_p[1], p[2] + n_p[2]),
                          (q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm))

    @staticmethod
    def ground_truth(stamp_ns: int, x: np.ndarray) -> OdomSample:
        v = x[0:13].tolist()  # position, velocity, quaternion, angular velocity (model.IP .. IW)
        return OdomSample(stamp_ns, (v[0], v[1], v[2]), (v[6], v[7], v[8], v[9]), (v[3], v[4], v[5]),
                          (v[10], v[11], v[12]))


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
