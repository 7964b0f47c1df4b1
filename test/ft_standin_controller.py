"""Test stand-in for the attitude/rate controllers (thor_control's are being written elsewhere).

Follows an ``FtSetpoint`` in the wings-at-cruise-angle configuration (a tailsitter on its
two motors): body-rate setpoint = feed-forward + P on the attitude error, a P rate loop
giving the torque demand ``I wdot + w x I w``, allocated by least squares on the torque
Jacobian of the project's model (``thor_dynamics.model.wrench``) with respect to
differential throttle, opposite flaps and equal flaps, recomputed every few steps by
finite differences. Collective throttle holds the vertical thrust. It uses the true state
for the allocation model only (a stand-in, not a controller design).
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

from thor_dynamics.model import wrench
from thor_dynamics.params import VehicleParams
from thor_transition.attitude import quat_conj, quat_mul
from thor_transition.sequencer import FtSetpoint, measurement_from_snapshot

_DIRS = (np.array([1.0, -1.0, 0, 0, 0, 0]), np.array([0, 0, 1.0, -1.0, 0, 0]), np.array([0, 0, 1.0, 1.0, 0, 0]))


class TailsitterRateFollower:
    def __init__(self, p: VehicleParams, true_state: Callable[[], np.ndarray], trim_throttle: float,
                 k_att: float = 4.0, k_rate: float = 25.0, jacobian_every: int = 5) -> None:
        self.p = p
        self.true_state = true_state
        self.u0 = trim_throttle
        self.k_att, self.k_rate = k_att, k_rate
        self.every = jacobian_every
        self.count = 0
        self.B = np.eye(3)
        self.cmd: np.ndarray | None = None

    def _torque(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.array(wrench(x, u, self.p).torque_body, dtype=float)

    def update(self, t: float, sensors, sp: FtSetpoint, dt_s: float) -> np.ndarray:
        m = measurement_from_snapshot(t, sensors)
        th = sp.wing_angle_rad
        if self.cmd is None:
            self.cmd = np.array([self.u0, self.u0, 0.0, 0.0, th, th])
        q = np.asarray(m.quaternion_wxyz, dtype=float)
        w = np.asarray(m.body_rates_rad_s, dtype=float)
        w_sp = np.zeros(3) if sp.body_rate_rad_s is None else np.asarray(sp.body_rate_rad_s, dtype=float)
        if sp.attitude_wxyz is not None:
            e = quat_mul(quat_conj(q), sp.attitude_wxyz)
            w_sp = w_sp + self.k_att * 2.0 * math.copysign(1.0, e[0]) * e[1:]
        inertia = self.p.inertia
        tau_des = inertia @ (self.k_rate * (w_sp - w)) + np.cross(w, inertia @ w)
        x = self.true_state()
        base = self.cmd.copy()
        base[4:6] = th
        base[0:2] = self.u0  # collective fixed at the tailsitter trim; differential from the allocation
        t0 = self._torque(x, base)
        if self.count % self.every == 0:
            for j, d in enumerate(_DIRS):
                self.B[:, j] = (self._torque(x, base + 0.02 * d) - t0) / 0.02
        self.count += 1
        v = np.linalg.lstsq(self.B, tau_des - t0, rcond=None)[0]
        cmd = base + sum(v[j] * _DIRS[j] for j in range(3))
        lim = self.p.actuators.flap_limit_rad
        cmd[0:2] = np.clip(cmd[0:2], 0.0, 1.0)
        cmd[2:4] = np.clip(cmd[2:4], -lim, lim)
        self.cmd = cmd
        return cmd
