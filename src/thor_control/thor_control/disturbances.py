"""Disturbance plug-ins for closed-loop tests (the simulator's extra-physics interface).

:class:`GustModel` is a seeded random gust: a world-horizontal force (and a small
body-horizontal torque) following independent Ornstein-Uhlenbeck processes, rotated into
the body frame as INTERFACES.md asks (``force_body, torque_body = model(t, state, command)``).
Every draw comes from the generator given to it; the process is advanced on the
simulator's time (a repeated or earlier ``t`` draws nothing), so one seed gives one gust.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np


@dataclass
class GustModel:
    """Random horizontal gust force + tilting torque.

    Parameters
    ----------
    rng : np.random.Generator
        Source of every draw.
    force_sigma_n : float
        Stationary standard deviation of each world-horizontal force component, N.
    torque_sigma_nm : float
        Stationary standard deviation of each body x/y torque component, N m.
    correlation_s : float
        Correlation time of the processes, s.
    """

    rng: np.random.Generator
    force_sigma_n: float = 0.02
    torque_sigma_nm: float = 0.0005
    correlation_s: float = 1.0
    _t: float = field(default=-math.inf, init=False, repr=False)
    _state: np.ndarray = field(default_factory=lambda: np.zeros(4), init=False, repr=False)

    def __post_init__(self) -> None:
        if not (self.force_sigma_n >= 0 and self.torque_sigma_nm >= 0 and self.correlation_s > 0):
            raise ValueError("GustModel: sigmas must be >= 0 and correlation_s > 0")
        sig = np.array([self.force_sigma_n] * 2 + [self.torque_sigma_nm] * 2)
        self._sigma = sig
        self._state = self.rng.normal(0.0, 1.0, 4) * sig

    def __call__(self, t: float, state: Any, command: Mapping[str, float]) -> tuple[list[float], list[float]]:
        if t > self._t:
            dt = 0.0 if not math.isfinite(self._t) else t - self._t
            if dt > 0.0:
                a = math.exp(-dt / self.correlation_s)
                self._state = a * self._state + math.sqrt(1.0 - a * a) * self._sigma * self.rng.normal(0.0, 1.0, 4)
            self._t = t
        w, x, y, z = (float(v) for v in state.quaternion)
        # R^T (world -> body) applied to the world-horizontal force (fx, fy, 0)
        fx, fy = self._state[0], self._state[1]
        r = [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
             [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
             [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]
        f_body = [r[0][i] * fx + r[1][i] * fy for i in range(3)]
        return f_body, [float(self._state[2]), float(self._state[3]), 0.0]
