"""Hover controller: omega_z lock + azimuth + cyclic position hold + collective.

The cascade (each piece a small law of its own module):

* motors: the omega_z PI of Eq. (22) (:class:`~thor_control.yaw_rate.YawRatePI`), same
  throttle to both motors (Sec. 2.3.2);
* azimuth psi of the starboard wing from magnetometer + gyro
  (:class:`~thor_control.azimuth.AzimuthEstimator`), evaluated at the middle of the coming
  command hold (the first part of the phase-lag compensation: 0.06 rad at 31 rad/s and
  250 Hz);
* position hold on the mocap pose (:class:`~thor_control.cyclic.PositionHold`, P gain
  ``cyclic_kp`` of Table A.1/A.2) -> tilt setpoint of the spin axis;
* tilt loop (:class:`~thor_control.cyclic.TiltController`, tilt from the mocap quaternion,
  tilt rate from the gyro) -> wanted tilt rate;
* the electronic swashplate (:class:`~thor_control.cyclic.Swashplate`): tilt rate ->
  once-per-revolution flap deflections, with the measured response phase compensated
  (second part of the phase-lag compensation, ``flap_channel`` below);
* collective (:class:`~thor_control.collective.AltitudeCollective`, Mini only): altitude P
  on the wing pitch, gain ``collective_kp``.

The controller sees only :class:`~thor_dynamics.scenarios.SensorSnapshot` (IMU, mag, mocap).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from thor_dynamics.params import VehicleParams

from .azimuth import AzimuthEstimator, AzimuthGains
from .collective import AltitudeCollective, CollectiveGains
from .cyclic import (CyclicChannel, PositionGains, PositionHold, Swashplate, TiltController, TiltGains,
                     tilt_from_quaternion, tilt_rate_world)
from .yaw_rate import YawRateGains, YawRatePI

#: Swashplate phase compensation, rad: the phase of b assumed when inverting the cyclic
#: response (c = r / b). The centre of the window that holds the Spartan in the gust in a
#: closed-loop scan over the phase (docs/control.md: -210..-240 deg hold, -195 and -260 do
#: not). Open-loop bursts (identify.cyclic_response) give -106 deg (Spartan) and -138 deg
#: (Mini), which do not stabilise the loop. The Mini was not scanned; it holds with the same.
SPARTAN_FLAP_PHASE_RAD = math.radians(-225.0)
MINI_FLAP_PHASE_RAD = math.radians(-225.0)


@dataclass(frozen=True)
class HoverConfig:
    """Everything the hover controller needs besides the vehicle parameters.

    Attributes
    ----------
    position_sp_m : (3,) world ENU setpoint, m (z used only with a collective servo).
    omega_z_sp_rad_s : spin-rate setpoint, rad/s (Table A.1/A.2 target).
    flap_channel, motor_channel : swashplate channels (motor_channel None: flaps only).
    tilt, position, azimuth : gains of the loops.
    collective : altitude law, None without a collective servo (Spartan).
    """

    position_sp_m: tuple[float, float, float]
    omega_z_sp_rad_s: float
    flap_channel: CyclicChannel
    motor_channel: CyclicChannel | None
    tilt: TiltGains
    position: PositionGains
    azimuth: AzimuthGains
    collective: CollectiveGains | None
    yaw_rate: YawRateGains


def default_hover_config(p: VehicleParams, position_sp_m: tuple[float, float, float] | None = None,
                         motor_cyclic: bool = False) -> HoverConfig:
    """Gains for ``p``: Table A.1/A.2 where the paper gives them, tuned elsewhere (docs/control.md).

    ``motor_cyclic`` adds the differential-throttle channel behind the flaps.
    """
    has_servo = p.actuators.has_collective_servo
    if position_sp_m is None:
        position_sp_m = (0.0, 0.0, 1.0 if has_servo else 0.31)
    # |b| from identify.cyclic_response (flaps: per rad; motors: per unit throttle)
    flap_gain = 0.0488 if has_servo else 0.0149
    phase = MINI_FLAP_PHASE_RAD if has_servo else SPARTAN_FLAP_PHASE_RAD
    flaps = CyclicChannel(flap_gain, phase, p.actuators.flap_limit_rad)
    motors = None
    if motor_cyclic:
        motors = CyclicChannel(9.69 if has_servo else 5.95, math.radians(11.1 if has_servo else -2.1), 0.05)
    collective = (CollectiveGains(p.control.collective_kp, p.actuators.hover_wing_angle_rad)
                  if has_servo else None)
    return HoverConfig(
        position_sp_m=tuple(float(v) for v in position_sp_m),  # type: ignore[arg-type]
        omega_z_sp_rad_s=p.control.omega_z_target_rad_s,
        flap_channel=flaps, motor_channel=motors,
        tilt=TiltGains(k_tilt_per_s=1.5, k_rate=0.05, max_rate_rad_s=1.0),
        position=PositionGains(kp_per_s2=p.control.cyclic_kp, kv_per_s=0.8, max_tilt_rad=0.02,
                               gravity_m_s2=p.environment.gravity_m_s2),
        azimuth=AzimuthGains(),
        collective=collective,
        yaw_rate=YawRateGains(p.control.yaw_rate_kp, p.control.yaw_rate_ki),
    )


@dataclass
class HoverStatus:
    """Snapshot for logging (the laws' own statuses are on the controller)."""

    t_s: float = 0.0
    azimuth_rad: float = 0.0
    tilt: tuple[float, float] = (0.0, 0.0)
    tilt_sp: tuple[float, float] = (0.0, 0.0)
    cyclic_active: bool = False
    ticks: int = 0
    dt_clamped_count: int = 0


class HoverController:
    """The hover :class:`~thor_dynamics.scenarios.Controller` (mode ``HOVER``).

    Parameters
    ----------
    p : VehicleParams
    config : HoverConfig or None (``default_hover_config(p)``)
    throttle_preload : float
        Initial integral term of the omega_z PI (throttle), e.g. the trim throttle.
    """

    mode = "HOVER"

    def __init__(self, p: VehicleParams, config: HoverConfig | None = None, throttle_preload: float = 0.0) -> None:
        self.p = p
        self.config = default_hover_config(p) if config is None else config
        c = self.config
        self.yaw = YawRatePI(c.yaw_rate)
        self.yaw.reset(throttle_preload)
        self.azimuth = AzimuthEstimator(p.environment.magnetic_field_world_t, c.azimuth)
        self.position = PositionHold(c.position)
        self.tilt = TiltController(c.tilt)
        self.swashplate = Swashplate(c.flap_channel, c.motor_channel)
        self.collective = AltitudeCollective(c.collective) if c.collective is not None else None
        self.position_sp = np.array(c.position_sp_m, dtype=float)
        self.status = HoverStatus()
        self._wing = p.actuators.hover_wing_angle_rad
        self._pose_ns: int | None = None
        self._tilt = np.zeros(2)
        self._tilt_sp = np.zeros(2)
        self._climb = 0.0
        self._last_z: float | None = None

    def set_position_setpoint(self, position_m: Any) -> None:
        """New world setpoint (3,), m."""
        sp = np.asarray(position_m, dtype=float).reshape(3)
        if not np.all(np.isfinite(sp)):
            raise ValueError(f"position setpoint must be 3 finite values, got {sp.tolist()}")
        self.position_sp = sp

    def update(self, t: float, sensors: Any, dt_s: float) -> np.ndarray:
        """Command (6,) in ACTUATOR_NAMES order for the period [t, t + dt_s)."""
        st = self.status
        st.t_s, st.ticks = t, st.ticks + 1
        lo, hi = self.config.yaw_rate.dt_min_s, self.config.yaw_rate.dt_max_s
        dt = dt_s
        if not (math.isfinite(dt_s) and lo <= dt_s <= hi):
            st.dt_clamped_count += 1
            dt = lo if not math.isfinite(dt_s) or dt_s < lo else hi
        stamp = int(round(t * 1e9))
        imu, mag, pose = sensors.imu, sensors.mag, sensors.pose
        psi_mid = self.azimuth.update(imu, mag, stamp + int(round(0.5 * dt * 1e9)))
        psi_now = self.azimuth.azimuth_at(stamp)
        thr = self.yaw.status.output
        gyro = None
        if imu is not None:
            gyro = np.asarray(imu.gyro_rad_s, dtype=float)
            thr = self.yaw.update(float(gyro[2]), self.config.omega_z_sp_rad_s, dt)
        if pose is not None and pose.stamp_ns != self._pose_ns:
            dt_pose = 1.0 / self.p.sensors.mocap_rate_hz if self._pose_ns is None else (pose.stamp_ns - self._pose_ns) * 1e-9
            self._pose_ns = pose.stamp_ns
            self._tilt = tilt_from_quaternion(np.asarray(pose.quaternion_wxyz))
            self._tilt_sp = self.position.update(np.asarray(pose.position_m), self.position_sp, dt_pose)
            z = float(pose.position_m[2])
            if self._last_z is not None and dt_pose > 0:
                a = dt_pose / (0.1 + dt_pose)
                self._climb += a * ((z - self._last_z) / dt_pose - self._climb)
            self._last_z = z
            if self.collective is not None:
                self._wing = self.collective.update(z, float(self.position_sp[2]), dt_pose, self._climb)
        fp = fs = dthr = 0.0
        st.cyclic_active = self.azimuth.locked and self._pose_ns is not None
        if st.cyclic_active:
            rate = None if gyro is None else tilt_rate_world(gyro, psi_now)
            demand = self.tilt.update(self._tilt, self._tilt_sp, dt, rate)
            fp, fs, dthr = self.swashplate.update(demand, psi_mid, 0.0)
        # keep both motors inside 0..1 while keeping their mean at the PI's throttle
        room = min(thr, 1.0 - thr)
        dthr = max(-room, min(room, dthr))
        st.azimuth_rad = psi_now
        st.tilt = (float(self._tilt[0]), float(self._tilt[1]))
        st.tilt_sp = (float(self._tilt_sp[0]), float(self._tilt_sp[1]))
        return np.array([thr - dthr, thr + dthr, fp, fs, self._wing, self._wing])

    def statuses(self) -> dict[str, Any]:
        """Every law's status, for logging."""
        return {"hover": self.status, "yaw_rate": self.yaw.status, "azimuth": self.azimuth.status,
                "position": self.position.status, "tilt": self.tilt.status, "swashplate": self.swashplate.status,
                "collective": None if self.collective is None else self.collective.status}


def hover_controller_factory(motor_cyclic: bool = False,
                             position_sp_m: tuple[float, float, float] | None = None,
                             ) -> Callable[[VehicleParams, Any, np.ndarray], HoverController]:
    """A ``Scenario.controller`` factory: (params, model options, x0) -> HoverController.

    The omega_z PI is preloaded with the trim throttle at the start height and spin rate.
    """

    def make(p: VehicleParams, opts: Any, x0: np.ndarray) -> HoverController:
        from thor_dynamics.scenarios import trim_throttle

        cfg = default_hover_config(p, position_sp_m, motor_cyclic)
        if position_sp_m is None and not p.actuators.has_collective_servo:
            cfg = replace(cfg, position_sp_m=(0.0, 0.0, float(x0[2])))
        w = float(x0[12]) if float(x0[12]) > 1.0 else cfg.omega_z_sp_rad_s
        preload = trim_throttle(p, w, max(float(x0[2]), p.geometry.rest_height_m), opts) if float(x0[12]) > 1.0 else 0.0
        return HoverController(p, cfg, preload)

    return make
