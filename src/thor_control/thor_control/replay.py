"""Record what a controller read and answered in a headless flight, and replay it.

A :class:`ControllerTrace` holds, per control tick, the sensor snapshot the controller was
given (the newest IMU, magnetometer and mocap samples, with their stamps), ``t``, ``dt`` and
the command it returned, and its mode. :func:`replay` feeds the same snapshots to another
controller (open loop: its commands do not act on anything), so that two implementations of
a law can be compared output for output (``test_control_speed.py``) and timed per tick and
per flight mode (``thor-control-bench --full-flight``).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from thor_dynamics.scenarios import SensorSnapshot
from thor_msgs_py.samples import ImuSample, MagSample, PoseSample

#: Column layout of :attr:`ControllerTrace.sensors` (a stamp of -1: no sample yet).
SENSOR_COLUMNS = ("imu_ns", "gyro_x", "gyro_y", "gyro_z", "sf_x", "sf_y", "sf_z",
                  "mag_ns", "b_x", "b_y", "b_z",
                  "pose_ns", "p_x", "p_y", "p_z", "q_w", "q_x", "q_y", "q_z")


@dataclass
class ControllerTrace:
    """Per control tick: ``t`` (s), ``dt`` (s), ``sensors`` (n, 19; :data:`SENSOR_COLUMNS`),
    ``commands`` (n, 6; ACTUATOR_NAMES order), ``modes`` (n,) str."""

    t: np.ndarray
    dt: np.ndarray
    sensors: np.ndarray
    commands: np.ndarray
    modes: np.ndarray

    def save(self, path: str | Path) -> Path:
        """Write a compressed ``.npz``."""
        np.savez_compressed(path, t=self.t, dt=self.dt, sensors=self.sensors, commands=self.commands,
                            modes=self.modes.astype("U8"))
        return Path(path)

    @classmethod
    def load(cls, path: str | Path) -> "ControllerTrace":
        with np.load(path) as z:
            return cls(z["t"], z["dt"], z["sensors"], z["commands"], z["modes"].astype(str))

    def snapshot(self, k: int) -> SensorSnapshot:
        """The sensor snapshot of tick ``k`` (new sample objects; stamps as recorded)."""
        r = self.sensors[k]
        imu = None if r[0] < 0 else ImuSample(int(r[0]), (r[1], r[2], r[3]), (r[4], r[5], r[6]))
        mag = None if r[7] < 0 else MagSample(int(r[7]), (r[8], r[9], r[10]))
        pose = None if r[11] < 0 else PoseSample(int(r[11]), (r[12], r[13], r[14]), (r[15], r[16], r[17], r[18]))
        return SensorSnapshot(imu=imu, mag=mag, pose=pose)


def _row(s: SensorSnapshot) -> list[float]:
    out: list[float] = []
    out += [-1.0] * 7 if s.imu is None else [float(s.imu.stamp_ns), *s.imu.gyro_rad_s, *s.imu.specific_force_m_s2]
    out += [-1.0] * 4 if s.mag is None else [float(s.mag.stamp_ns), *s.mag.field_t]
    out += [-1.0] * 8 if s.pose is None else [float(s.pose.stamp_ns), *s.pose.position_m, *s.pose.quaternion_wxyz]
    return out


class TraceRecorder:
    """Wraps a controller (``scenarios.Controller``) and records what it reads and answers."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self._t: list[float] = []
        self._dt: list[float] = []
        self._s: list[list[float]] = []
        self._u: list[np.ndarray] = []
        self._m: list[str] = []

    @property
    def mode(self) -> str:
        return str(self.inner.mode)

    def update(self, t: float, sensors: SensorSnapshot, dt_s: float) -> np.ndarray:
        row = _row(sensors)
        u = np.asarray(self.inner.update(t, sensors, dt_s), dtype=float)
        self._t.append(t)
        self._dt.append(dt_s)
        self._s.append(row)
        self._u.append(u.copy())
        self._m.append(self.mode)
        return u

    def trace(self) -> ControllerTrace:
        return ControllerTrace(np.array(self._t), np.array(self._dt), np.array(self._s, dtype=float),
                               np.array(self._u), np.array(self._m))


def replay(controller: Any, trace: ControllerTrace, timed: bool = False, cpu: bool = False
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Feed the trace's snapshots to ``controller``.

    ``cpu``: time the updates in this thread's CPU time (``time.thread_time``) instead of wall
    time (on a shared machine the wall time of an update counts the other jobs' time slices).

    Returns
    -------
    commands : (n, 6)
    modes : (n,) str, the controller's mode after each update
    wall_s : (n,) seconds per update (with ``timed``), else None
    """
    n = len(trace.t)
    out = np.zeros((n, 6))
    modes = []
    wall = np.zeros(n) if timed else None
    snaps = [trace.snapshot(k) for k in range(n)]
    update = controller.update
    clock = time.thread_time if cpu else time.perf_counter
    for k in range(n):
        t0 = clock()
        out[k] = update(float(trace.t[k]), snaps[k], float(trace.dt[k]))
        if wall is not None:
            wall[k] = clock() - t0
        modes.append(str(controller.mode))
    return out, np.array(modes), wall
