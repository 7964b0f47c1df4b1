"""Cyclic control: the electronic swashplate (Sec. 2, Sec. 2.4.3) and the tilt/position loops.

Complex notation for world-horizontal vectors: ``z = x + i y`` (ENU).

* Tilt: the world-horizontal components of the body z axis, ``R[0:2, 2]`` (rad for small
  tilts); it does not change when q becomes -q.
* Cyclic command ``c = A exp(i phi)``: the flaps are deflected once per revolution,

      delta_starboard = delta_0 + A cos(psi - phi),   delta_port = delta_0 - A cos(psi - phi),

  psi the azimuth of the starboard wing (ENU yaw of body x, :mod:`thor_control.azimuth`),
  delta_0 the flap collective. The opposite flap lifts of Eq. (26) at +-x_f give a
  once-per-revolution torque about body y whose revolution average is a world-fixed
  torque of direction phi - pi/2; the spinning craft (angular momentum I_zz omega_z)
  precesses toward it. The measured response of the spin axis is a tilt *rate*

      d tilt / dt = b c    (revolution average, small tilt),

  with ``b = |b| exp(i beta)``: a pure gyroscope with an instant actuator has beta = -pi/2;
  the measured beta includes the aerodynamic damping of the blade elements and the
  control hold (:func:`thor_control.identify.cyclic_response` measures it). The swashplate
  inverts b: a wanted tilt rate r gives c = r / b (phase-lag compensation).
* Optional second channel, differential throttle: the same law on the two motors,
  ``u_S = u + d cos(psi - phi_m)``, ``u_P = u - d cos(psi - phi_m)``. The z component of the
  two thrusts (Eq. 12-13, thrust along the chord at the wing angle) and the precession
  torque of Eq. (17) give it about 50x the flaps' authority per unit command. The paper
  leaves "precession based control" as future work (Sec. 2.3.2, Sec. 4); here it only
  takes what the flaps cannot (allocation: flaps first).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def tilt_from_quaternion(q_wxyz: np.ndarray) -> np.ndarray:
    """World-horizontal components (2,) of the body z axis, from q (w, x, y, z) body -> world.

    Quadratic in q, so q and -q give the same tilt.
    """
    w, x, y, z = (float(v) for v in q_wxyz)
    n2 = w * w + x * x + y * y + z * z
    if not n2 > 0.0:
        return np.array([math.nan, math.nan])
    return np.array([2.0 * (x * z + w * y), 2.0 * (y * z - w * x)]) / n2


def tilt_rate_world(gyro_body_rad_s: np.ndarray, azimuth_rad: float) -> np.ndarray:
    """World-horizontal rate (2,) of the body z axis from body rates, small tilt, rad/s.

    d(z_b)/dt = R (omega x e_z) = R (omega_y, -omega_x, 0); for a small tilt R is the
    rotation by the azimuth about world z.
    """
    c, s = math.cos(azimuth_rad), math.sin(azimuth_rad)
    a, b = float(gyro_body_rad_s[1]), -float(gyro_body_rad_s[0])
    return np.array([c * a - s * b, s * a + c * b])


@dataclass(frozen=True)
class CyclicChannel:
    """Revolution-averaged response of the tilt to one cyclic channel: d tilt/dt = b c.

    Attributes
    ----------
    gain : float
        |b|: tilt rate (rad/s) per unit cyclic amplitude (flaps: per rad of deflection;
        motors: per unit of differential throttle).
    phase_rad : float
        beta = arg b, rad (-pi/2 for an ideal gyroscope and instant actuator).
    limit : float
        Largest cyclic amplitude this channel may use (rad or throttle).
    """

    gain: float
    phase_rad: float
    limit: float

    def command_for(self, rate: complex) -> complex:
        """The cyclic command c = rate / b (unclamped)."""
        return rate / (self.gain * complex(math.cos(self.phase_rad), math.sin(self.phase_rad)))

    @property
    def max_rate(self) -> float:
        """Largest tilt rate (rad/s) the channel gives at full amplitude."""
        return self.gain * self.limit


@dataclass
class SwashplateStatus:
    rate_demand: tuple[float, float] = (0.0, 0.0)
    flap_cyclic: tuple[float, float] = (0.0, 0.0)
    motor_cyclic: tuple[float, float] = (0.0, 0.0)
    flap_saturated: bool = False
    motor_saturated: bool = False
    invalid_input: bool = False
    invalid_count: int = 0


@dataclass
class Swashplate:
    """Electronic swashplate: a wanted tilt rate -> flap (and motor) deflections this instant.

    Parameters
    ----------
    flaps : CyclicChannel
        Flap channel; its ``limit`` is also shared with the flap collective (|delta| <= pi/8).
    motors : CyclicChannel or None
        Differential-throttle channel, used only for what the flaps cannot give.
    """

    flaps: CyclicChannel
    motors: CyclicChannel | None = None
    status: SwashplateStatus = field(default_factory=SwashplateStatus)

    def __post_init__(self) -> None:
        self._last: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def reset(self) -> None:
        self.status = SwashplateStatus()
        self._last = (0.0, 0.0, 0.0)

    def update(self, rate_demand: np.ndarray, azimuth_rad: float, flap_collective_rad: float = 0.0
               ) -> tuple[float, float, float]:
        """Deflections for the coming control period.

        Parameters
        ----------
        rate_demand : (2,) wanted world-horizontal tilt rate of the spin axis, rad/s.
        azimuth_rad : azimuth psi of the starboard wing at the middle of the command hold.
        flap_collective_rad : delta_0 (rad); the cyclic gets what is left of the flap range.

        Returns
        -------
        (flap_port_rad, flap_starboard_rad, differential_throttle)
            ``differential_throttle`` d: add to the starboard motor, subtract from the port.
        """
        st = self.status
        r = complex(float(rate_demand[0]), float(rate_demand[1]))
        if not (math.isfinite(r.real) and math.isfinite(r.imag) and math.isfinite(azimuth_rad)
                and math.isfinite(flap_collective_rad)):
            st.invalid_input = True
            st.invalid_count += 1
            r = complex(*st.rate_demand)
            if not math.isfinite(azimuth_rad):
                return self._last
            flap_collective_rad = 0.0 if not math.isfinite(flap_collective_rad) else flap_collective_rad
        else:
            st.invalid_input = False
        lim = self.flaps.limit
        d0 = min(max(flap_collective_rad, -lim), lim)
        room = lim - abs(d0)
        c_f = self.flaps.command_for(r)
        st.flap_saturated = abs(c_f) > room
        if st.flap_saturated:
            c_f = c_f * (room / abs(c_f)) if abs(c_f) > 0 else 0j
        c_m = 0j
        if self.motors is not None and st.flap_saturated:
            rest = r - self.flaps.gain * complex(math.cos(self.flaps.phase_rad), math.sin(self.flaps.phase_rad)) * c_f
            c_m = self.motors.command_for(rest)
            st.motor_saturated = abs(c_m) > self.motors.limit
            if st.motor_saturated:
                c_m *= self.motors.limit / abs(c_m)
        else:
            st.motor_saturated = False
        a_f = abs(c_f) * math.cos(azimuth_rad - math.atan2(c_f.imag, c_f.real))
        a_m = abs(c_m) * math.cos(azimuth_rad - math.atan2(c_m.imag, c_m.real))
        st.rate_demand = (r.real, r.imag)
        st.flap_cyclic = (c_f.real, c_f.imag)
        st.motor_cyclic = (c_m.real, c_m.imag)
        self._last = (d0 - a_f, d0 + a_f, a_m)
        return self._last


@dataclass(frozen=True)
class TiltGains:
    """Tilt loop: wanted tilt rate = k_tilt (tilt_sp - tilt) - k_rate tilt_rate.

    Attributes
    ----------
    k_tilt_per_s : float
        1/s. Tuned (not in the paper's tables), see docs/control.md.
    k_rate : float
        Dimensionless damping on the measured tilt rate.
    max_rate_rad_s : float
        Clamp on the demand, rad/s.
    """

    k_tilt_per_s: float = 3.0
    k_rate: float = 0.0
    max_rate_rad_s: float = 1.0
    dt_min_s: float = 1e-4
    dt_max_s: float = 0.05


@dataclass
class TiltStatus:
    output: tuple[float, float] = (0.0, 0.0)
    error: tuple[float, float] = (0.0, 0.0)
    saturated: bool = False
    invalid_input: bool = False
    invalid_count: int = 0


@dataclass
class TiltController:
    """P (+ rate damping) law from the spin-axis tilt to a wanted tilt rate (world, rad/s)."""

    gains: TiltGains = field(default_factory=TiltGains)
    status: TiltStatus = field(default_factory=TiltStatus)

    def reset(self) -> None:
        self.status = TiltStatus()

    def update(self, tilt: np.ndarray, tilt_sp: np.ndarray, dt_s: float,
               tilt_rate: np.ndarray | None = None) -> np.ndarray:
        """Wanted tilt rate (2,), rad/s. ``dt_s`` is unused by this stateless law (kept
        for the common ``update(measurement, setpoint, dt)`` form)."""
        g, st = self.gains, self.status
        vals = np.concatenate([np.asarray(tilt, float).reshape(2), np.asarray(tilt_sp, float).reshape(2)])
        rate = np.zeros(2) if tilt_rate is None else np.asarray(tilt_rate, float).reshape(2)
        if not (np.all(np.isfinite(vals)) and np.all(np.isfinite(rate))):
            st.invalid_input = True
            st.invalid_count += 1
            return np.array(st.output)
        st.invalid_input = False
        e = vals[2:] - vals[:2]
        out = g.k_tilt_per_s * e - g.k_rate * rate
        n = float(np.hypot(out[0], out[1]))
        st.saturated = n > g.max_rate_rad_s
        if st.saturated:
            out = out * (g.max_rate_rad_s / n)
        st.output, st.error = (float(out[0]), float(out[1])), (float(e[0]), float(e[1]))
        return out


@dataclass(frozen=True)
class PositionGains:
    """Position hold: tilt_sp = (kp e + ki int(e) - kv v) / g, clamped to ``max_tilt_rad``.

    Attributes
    ----------
    kp_per_s2 : float
        Wanted horizontal acceleration per metre of error, 1/s². Table A.1/A.2
        ``cyclic_kp`` = 0.3 (the paper gives no unit; read as this).
    kv_per_s : float
        Velocity damping, 1/s (tuned).
    ki_per_s3 : float
        Integral gain, 1/s³ (0: the paper's P law).
    max_tilt_rad : float
        Clamp on the tilt setpoint (rad); the integrator stops while clamped.
    velocity_filter_s : float
        Time constant of the first-order filter on the differenced mocap position, s.
    """

    kp_per_s2: float = 0.3
    kv_per_s: float = 0.8
    ki_per_s3: float = 0.0
    max_tilt_rad: float = 0.02
    velocity_filter_s: float = 0.1
    gravity_m_s2: float = 9.81
    dt_min_s: float = 1e-4
    dt_max_s: float = 0.1


@dataclass
class PositionStatus:
    output: tuple[float, float] = (0.0, 0.0)
    error_m: tuple[float, float] = (0.0, 0.0)
    velocity_m_s: tuple[float, float] = (0.0, 0.0)
    integral: tuple[float, float] = (0.0, 0.0)
    saturated: bool = False
    invalid_input: bool = False
    invalid_count: int = 0
    dt_clamped_count: int = 0


@dataclass
class PositionHold:
    """Horizontal position (mocap, world) -> tilt setpoint of the spin axis (2,)."""

    gains: PositionGains = field(default_factory=PositionGains)
    status: PositionStatus = field(default_factory=PositionStatus)

    def __post_init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._last_pos: np.ndarray | None = None
        self._vel = np.zeros(2)
        self._integral = np.zeros(2)
        self.status = PositionStatus()

    def update(self, position_m: np.ndarray, setpoint_m: np.ndarray, dt_s: float) -> np.ndarray:
        """Tilt setpoint (2,), rad. ``dt_s``: time since the previous position sample."""
        g, st = self.gains, self.status
        pos = np.asarray(position_m, float).reshape(-1)[:2]
        sp = np.asarray(setpoint_m, float).reshape(-1)[:2]
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(sp))):
            st.invalid_input = True
            st.invalid_count += 1
            return np.array(st.output)
        st.invalid_input = False
        if not math.isfinite(dt_s) or dt_s < g.dt_min_s or dt_s > g.dt_max_s:
            st.dt_clamped_count += 1
            dt_s = g.dt_min_s if not math.isfinite(dt_s) or dt_s < g.dt_min_s else g.dt_max_s
        if self._last_pos is not None:
            raw_v = (pos - self._last_pos) / dt_s
            a = dt_s / (g.velocity_filter_s + dt_s)
            self._vel = self._vel + a * (raw_v - self._vel)
        self._last_pos = pos
        e = sp - pos
        trial = self._integral + e * dt_s
        acc = g.kp_per_s2 * e + g.ki_per_s3 * trial - g.kv_per_s * self._vel
        out = acc / g.gravity_m_s2
        n = float(np.hypot(out[0], out[1]))
        st.saturated = n > g.max_tilt_rad
        if st.saturated:
            out = out * (g.max_tilt_rad / n)
        else:
            self._integral = trial  # conditional integration: frozen while clamped
        st.output = (float(out[0]), float(out[1]))
        st.error_m = (float(e[0]), float(e[1]))
        st.velocity_m_s = (float(self._vel[0]), float(self._vel[1]))
        st.integral = (float(self._integral[0]), float(self._integral[1]))
        return out

    @property
    def velocity_m_s(self) -> np.ndarray:
        """Filtered horizontal velocity estimate (2,), world, m/s."""
        return self._vel.copy()
