"""Wing azimuth (heading of body x) from magnetometer + gyro at the spin rate.

The electronic swashplate (Sec. 2) needs, at every control tick, the azimuth psi of the
starboard wing: the ENU yaw of body x (0 = east, counter-clockwise positive; the paper's
heading is 0 = magnetic north, clockwise: ``heading_paper = pi/2 - psi``). The craft spins
at ~5 rev/s, so psi moves 0.12 rad in one 4 ms control period; the paper's north LED is
the same measurement (Sec. 2.1: the LED lights when the wing passes magnetic north,
"detected via on-board magnetometers").

Estimator: a second-order phase-locked loop. Between samples the azimuth is propagated
with the gyro's z rate minus an estimated bias; each magnetometer sample gives a measured
azimuth

    psi_mag = gamma - atan2(b_y, b_x),

gamma the ENU direction of the horizontal Earth field, (b_x, b_y) the body-frame field;
the wrapped innovation e corrects psi by ``l_phase e`` and the rate bias by
``l_bias e / dt_mag``. Samples are taken in stamp order, each propagated to its own stamp,
so the 100 Hz magnetometer and the 500 Hz gyro need not be aligned. A tilt of the spin axis
leaks the vertical field into (b_x, b_y): the error is ~ tilt * B_up / B_horizontal
(0.3 tilt for the Singapore field), a once-per-revolution ripple, small in hover.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

from thor_msgs_py.samples import ImuSample, MagSample


def wrap_angle(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class AzimuthGains:
    """Loop gains of :class:`AzimuthEstimator`.

    Attributes
    ----------
    l_phase : float
        Fraction of the azimuth innovation applied per magnetometer sample (0..1).
    l_bias : float
        Fraction of (innovation / sample interval) taken into the gyro-bias estimate, rad/s.
    max_gap_s : float
        A gap between samples longer than this (s) restarts the lock from the next
        magnetometer sample (the propagated azimuth is no longer trusted).
    """

    l_phase: float = 0.12
    l_bias: float = 0.004
    max_gap_s: float = 0.25


@dataclass
class AzimuthStatus:
    """For logging: the last innovation, the estimates, and counters."""

    azimuth_rad: float = 0.0
    rate_rad_s: float = 0.0
    gyro_bias_rad_s: float = 0.0
    innovation_rad: float = 0.0
    locked: bool = False
    invalid_input: bool = False
    invalid_count: int = 0
    mag_updates: int = 0


@dataclass
class AzimuthEstimator:
    """Azimuth psi (rad, ENU yaw of body x) of the spinning craft from mag + gyro.

    Parameters
    ----------
    field_world_t : sequence of 3 float
        Earth field, world frame (ENU), T (``VehicleParams.environment.magnetic_field_world_t``).
    gains : AzimuthGains
    """

    field_world_t: Sequence[float]
    gains: AzimuthGains = field(default_factory=AzimuthGains)
    status: AzimuthStatus = field(default_factory=AzimuthStatus)

    def __post_init__(self) -> None:
        fx, fy = float(self.field_world_t[0]), float(self.field_world_t[1])
        if math.hypot(fx, fy) <= 0.0 or not (math.isfinite(fx) and math.isfinite(fy)):
            raise ValueError("field_world_t: the Earth field needs a finite, non-zero horizontal component")
        self._gamma = math.atan2(fy, fx)
        self.reset()

    def reset(self) -> None:
        """Forget the lock; the next magnetometer sample sets the azimuth."""
        self._t_ns: int | None = None
        self._psi = 0.0
        self._rate = 0.0
        self._bias = 0.0
        self._last_imu_ns: int | None = None
        self._last_mag_ns: int | None = None
        self.status = AzimuthStatus()

    # ------------------------------------------------------------------ samples
    def _propagate(self, stamp_ns: int) -> None:
        if self._t_ns is None:
            return
        dt = (stamp_ns - self._t_ns) * 1e-9
        if dt > self.gains.max_gap_s:
            self._t_ns = None
            self.status.locked = False
            return
        if dt > 0.0:
            self._psi = wrap_angle(self._psi + (self._rate - self._bias) * dt)
            self._t_ns = stamp_ns

    def _gyro(self, sample: ImuSample) -> None:
        wz = float(sample.gyro_rad_s[2])
        if not math.isfinite(wz):
            self.status.invalid_input = True
            self.status.invalid_count += 1
            return
        self._propagate(sample.stamp_ns)
        self._rate = wz

    def _mag(self, sample: MagSample) -> None:
        bx, by = float(sample.field_t[0]), float(sample.field_t[1])
        if not (math.isfinite(bx) and math.isfinite(by)) or math.hypot(bx, by) == 0.0:
            self.status.invalid_input = True
            self.status.invalid_count += 1
            return
        psi_mag = wrap_angle(self._gamma - math.atan2(by, bx))
        st = self.status
        if self._t_ns is None:
            self._psi, self._t_ns = psi_mag, sample.stamp_ns
            st.locked, st.innovation_rad = True, 0.0
        else:
            dt_mag = max((sample.stamp_ns - (self._last_mag_ns or sample.stamp_ns)) * 1e-9, 1e-3)
            self._propagate(sample.stamp_ns)
            if self._t_ns is None:  # the gap was too long: relock on this sample
                self._psi, self._t_ns = psi_mag, sample.stamp_ns
                st.locked, st.innovation_rad = True, 0.0
            else:
                e = wrap_angle(psi_mag - self._psi)
                self._psi = wrap_angle(self._psi + self.gains.l_phase * e)
                # psi_dot = rate - bias: a positive innovation means the rate was too low
                self._bias -= self.gains.l_bias * e / dt_mag
                st.innovation_rad = e
        st.mag_updates += 1
        st.invalid_input = False

    def update(self, imu: ImuSample | None, mag: MagSample | None, stamp_ns: int) -> float:
        """Take any new samples (in stamp order) and return psi at ``stamp_ns``.

        Parameters
        ----------
        imu, mag : latest samples or None; a sample already seen is ignored.
        stamp_ns : int
            Time at which the azimuth is wanted (e.g. the middle of the coming command
            hold), ns. Extrapolated with the current rate, so it may be ahead of the samples.

        Returns
        -------
        float
            psi in rad, [-pi, pi); the last estimate if nothing valid has been seen.
        """
        new: list[tuple[int, int, object]] = []
        if imu is not None and imu.stamp_ns != self._last_imu_ns:
            self._last_imu_ns = imu.stamp_ns
            new.append((imu.stamp_ns, 0, imu))
        if mag is not None and mag.stamp_ns != self._last_mag_ns:
            new.append((mag.stamp_ns, 1, mag))
        for _, kind, sample in sorted(new, key=lambda s: (s[0], s[1])):
            if kind == 0:
                self._gyro(sample)  # type: ignore[arg-type]
            else:
                self._mag(sample)  # type: ignore[arg-type]
                self._last_mag_ns = sample.stamp_ns  # type: ignore[attr-defined]
        return self.azimuth_at(stamp_ns)

    def azimuth_at(self, stamp_ns: int) -> float:
        """psi (rad) extrapolated to ``stamp_ns`` with the bias-corrected gyro rate."""
        st = self.status
        psi = self._psi
        if self._t_ns is not None:
            psi = wrap_angle(psi + (self._rate - self._bias) * (stamp_ns - self._t_ns) * 1e-9)
        st.azimuth_rad, st.rate_rad_s, st.gyro_bias_rad_s = psi, self._rate - self._bias, self._bias
        return psi

    @property
    def locked(self) -> bool:
        """True once a magnetometer sample has set the azimuth (and no long gap since)."""
        return self._t_ns is not None

    @property
    def rate_rad_s(self) -> float:
        """Bias-corrected spin rate about body z, rad/s."""
        return self._rate - self._bias
