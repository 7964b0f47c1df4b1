"""Closed-loop figures of the hover stack, measured in the simulator (docs/control.md).

:func:`fly_hover_box` flies ``CONTROL_SCENARIOS["hover_box"]`` (or its motor-cyclic twin)
with sensor noise and a seeded :class:`~thor_control.disturbances.GustModel`, records it,
and returns the track extent and the azimuth estimator's phase error against the
simulator's ground truth (read from the recording; the controller never sees it).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from thor_dynamics.params import VehicleParams
from thor_dynamics.scenarios import run_scenario
from thor_msgs_py.recording import read_recording

from .azimuth import wrap_angle
from .disturbances import GustModel
from .scenarios import CONTROL_SCENARIOS, box_extent_m, plot_track

#: The "small random gust" of the hover_box figures: sigma of each horizontal force
#: component (N) and of each tilting torque component (N m), correlation 1 s.
SMALL_GUST = (0.02, 0.0005)


@dataclass(frozen=True)
class HoverBoxResult:
    """Figures of one hover_box flight.

    Attributes
    ----------
    extent_m : (max |x|, max |y|) of the mocap track about the setpoint, m.
    height_range_m : (min z, max z) of the mocap track, m.
    azimuth_rms_rad, azimuth_max_rad : estimator phase error against ground truth, rad
        (after the first second, the lock-in).
    max_tilt_rad : largest spin-axis tilt (ground truth), rad.
    duration_s : simulated time flown, s.
    error : the run's error, if it stopped early.
    positions_m : (N, 3) mocap track.
    """

    extent_m: tuple[float, float]
    height_range_m: tuple[float, float]
    azimuth_rms_rad: float
    azimuth_max_rad: float
    max_tilt_rad: float
    duration_s: float
    error: str | None
    positions_m: np.ndarray

    @property
    def inside_box(self) -> bool:
        """Inside the 1.5 m x 1.5 m box of Fig. 12 (|x|, |y| <= 0.75 m) for the whole flight."""
        return max(self.extent_m) <= 0.75


class _Logged:
    """Wraps a controller to keep (stamp_ns, azimuth estimate) per tick."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.log: list[tuple[int, float]] = []

    @property
    def mode(self) -> str:
        return self.inner.mode

    def update(self, t: float, sensors: Any, dt_s: float) -> np.ndarray:
        cmd = self.inner.update(t, sensors, dt_s)
        self.log.append((int(round(t * 1e9)), self.inner.azimuth.azimuth_at(int(round(t * 1e9)))))
        return cmd


def fly_hover_box(p: VehicleParams, seed: int, out: str | Path, duration_s: float = 70.0,
                  gust_scale: float = 1.0, motor_cyclic: bool = False, png: str | Path | None = None) -> HoverBoxResult:
    """Fly the hover_box scenario and measure it.

    Parameters
    ----------
    seed : sensor noise seed; the gust uses ``seed + 1000``.
    out : recording path (must not exist).
    gust_scale : multiplies :data:`SMALL_GUST` (0: no gust).
    png : if given, the x-y track is plotted there (Fig. 12 style).
    """
    sc = CONTROL_SCENARIOS["hover_box_motor_cyclic" if motor_cyclic else "hover_box"]
    x0 = sc.initial_state(p) if sc.initial_state is not None else None
    assert sc.controller is not None and x0 is not None
    from thor_dynamics.model import ModelOptions

    ctl = _Logged(sc.controller(p, ModelOptions(), x0))
    extra: tuple = ()
    if gust_scale > 0:
        gust = GustModel(np.random.default_rng(seed + 1000), force_sigma_n=SMALL_GUST[0] * gust_scale,
                         torque_sigma_nm=SMALL_GUST[1] * gust_scale)
        extra = (("gust", gust),)
    summary = run_scenario(p, sc, seed, out, duration_s=duration_s, extra_physics=extra, controller=ctl)
    rec = read_recording(out)
    pos = rec.pose.position
    gt = rec.ground_truth
    assert gt is not None
    stamps = np.array([s for s, _ in ctl.log], dtype=np.int64)
    est = np.array([a for _, a in ctl.log])
    idx = np.searchsorted(gt.stamp_ns, stamps)
    ok = (idx < len(gt.stamp_ns))
    ok[ok] &= gt.stamp_ns[idx[ok]] == stamps[ok]
    ok &= stamps >= 1_000_000_000
    q = gt.quaternion[idx[ok]]
    true_psi = np.arctan2(2 * (q[:, 1] * q[:, 2] + q[:, 0] * q[:, 3]), 1 - 2 * (q[:, 2] ** 2 + q[:, 3] ** 2))
    err = np.array([wrap_angle(float(a - b)) for a, b in zip(est[ok], true_psi)])
    tilt = np.hypot(2 * (gt.quaternion[:, 1] * gt.quaternion[:, 3] + gt.quaternion[:, 0] * gt.quaternion[:, 2]),
                    2 * (gt.quaternion[:, 2] * gt.quaternion[:, 3] - gt.quaternion[:, 0] * gt.quaternion[:, 1]))
    if png is not None:
        plot_track(pos, str(png), title=f"{p.name} hover_box, seed {seed}, gust x{gust_scale:g}")
    return HoverBoxResult(
        extent_m=box_extent_m(pos),
        height_range_m=(float(pos[:, 2].min()), float(pos[:, 2].max())),
        azimuth_rms_rad=float(math.sqrt(np.mean(err**2))) if err.size else math.nan,
        azimuth_max_rad=float(np.max(np.abs(err))) if err.size else math.nan,
        max_tilt_rad=float(tilt.max()),
        duration_s=summary.duration_s, error=summary.error, positions_m=pos,
    )


@dataclass(frozen=True)
class FtAResult:
    """Figures of one FT-a flight (ground truth, after the switch at ``t_start_s``).

    Attributes
    ----------
    t_start_s : FT-a start, s.
    time_to_stop_s : time from the start until |omega_z| stays below 0.5 rad/s, s (nan: never).
    altitude_lost_m : start height minus the lowest height during FT-a, m.
    max_tilt_rad : largest angle between body z and world Z during FT-a, rad.
    final_wing_angle_rad : mean of the two wings at the end, rad.
    final_omega_rad_s : body rates at the end (3,), rad/s.
    error : the run's error, if it stopped early.
    """

    t_start_s: float
    time_to_stop_s: float
    altitude_lost_m: float
    max_tilt_rad: float
    final_wing_angle_rad: float
    final_omega_rad_s: tuple[float, float, float]
    error: str | None


def fly_ft_a(p: VehicleParams, seed: int, out: str | Path, duration_s: float | None = None) -> FtAResult:
    """Fly ``CONTROL_SCENARIOS["ft_a"]`` (THOR-Mini) and measure it."""
    from .scenarios import FT_A_HOVER_S

    sc = CONTROL_SCENARIOS["ft_a"]
    summary = run_scenario(p, sc, seed, out, duration_s=duration_s)
    gt = read_recording(out).ground_truth
    assert gt is not None
    after = gt.t >= FT_A_HOVER_S
    i0 = int(np.argmax(after))
    wz = gt.angular_velocity_body[:, 2]
    q = gt.quaternion
    cos_tilt = 1 - 2 * (q[:, 1] ** 2 + q[:, 2] ** 2)
    tilt = np.arccos(np.clip(cos_tilt, -1.0, 1.0))
    moving = np.nonzero(after & (np.abs(wz) >= 0.5))[0]
    stop = math.nan
    if moving.size == 0 or moving[-1] < len(wz) - 1:
        last = moving[-1] + 1 if moving.size else i0
        stop = float(gt.t[last] - FT_A_HOVER_S)
    x = summary.final_state
    return FtAResult(
        t_start_s=FT_A_HOVER_S, time_to_stop_s=stop,
        altitude_lost_m=float(gt.position[i0, 2] - np.min(gt.position[after, 2])),
        max_tilt_rad=float(np.max(tilt[after])),
        final_wing_angle_rad=0.5 * (x[13] + x[14]),
        final_omega_rad_s=(float(x[10]), float(x[11]), float(x[12])), error=summary.error,
    )


@dataclass(frozen=True)
class CruiseResult:
    """Figures of a cruise orbit after ``settle_s`` (ground truth).

    Attributes
    ----------
    radius_error_m : (mean, max |.|) of distance-to-centre minus the orbit radius, m.
    speed_m_s : (mean, min, max) of the speed, m/s.
    altitude_error_m : max |z - altitude setpoint|, m.
    turned_rad : course angle turned after ``settle_s`` (positive: counter-clockwise), rad.
    error : the run's error, if it stopped early.
    """

    radius_error_m: tuple[float, float]
    speed_m_s: tuple[float, float, float]
    altitude_error_m: float
    turned_rad: float
    error: str | None


def fly_cruise_orbit(p: VehicleParams, seed: int, out: str | Path, duration_s: float = 40.0,
                     settle_s: float = 20.0) -> CruiseResult:
    """Fly ``CONTROL_SCENARIOS["cruise_orbit"]`` (THOR-Mini) and measure it after ``settle_s``."""
    from .cruise import CruiseConfig
    from .scenarios import CRUISE_ORBIT_CENTER_M, CRUISE_ORBIT_RADIUS_M

    summary = run_scenario(p, CONTROL_SCENARIOS["cruise_orbit"], seed, out, duration_s=duration_s)
    gt = read_recording(out).ground_truth
    assert gt is not None
    late = gt.t >= settle_s
    pos, vel = gt.position[late], gt.velocity_world[late]
    r = np.hypot(pos[:, 0] - CRUISE_ORBIT_CENTER_M[0], pos[:, 1] - CRUISE_ORBIT_CENTER_M[1]) - CRUISE_ORBIT_RADIUS_M
    speed = np.linalg.norm(vel, axis=1)
    course = np.unwrap(np.arctan2(vel[:, 1], vel[:, 0]))
    return CruiseResult(
        radius_error_m=(float(np.mean(r)), float(np.max(np.abs(r)))),
        speed_m_s=(float(np.mean(speed)), float(np.min(speed)), float(np.max(speed))),
        altitude_error_m=float(np.max(np.abs(pos[:, 2] - CruiseConfig().altitude_sp_m))),
        turned_rad=float(course[-1] - course[0]) if course.size else 0.0, error=summary.error,
    )
