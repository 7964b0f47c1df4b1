"""Yaw-rate lock, Eq. (22): PI from the omega_z error to both motor commands.

Here, below the control package, because the paper's Sec. 2.4 test flights (the scenarios of
:mod:`thor_dynamics.scenarios`: hover, drag and lift tests) are flown by this law alone, and
the simulator must run them without ``thor_control`` (which imports this package, never the
other way round). ``thor_control.yaw_rate`` re-exports it for the hover stack.

u(t) = K_p e(t) + K_i integral(e dt),  e = omega_z,target - omega_z,measured.

Same throttle to both motors (Sec. 2.3.2: equal propeller speeds cancel the precession
torque in configuration A). The integrator is conditional (it does not move while the
output is saturated in the direction the error pushes), only moves on finite input, and
``dt`` is clamped to [dt_min, dt_max].
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(frozen=True)
class YawRateGains:
    kp: float
    ki: float
    output_min: float = 0.0
    output_max: float = 1.0
    dt_min_s: float = 1e-4
    dt_max_s: float = 0.05


@dataclass
class YawRateStatus:
    output: float = 0.0
    error_rad_s: float = 0.0
    integral: float = 0.0
    saturated: bool = False
    invalid_input: bool = False
    invalid_count: int = 0
    dt_clamped_count: int = 0


@dataclass
class YawRatePI:
    """PI law of Eq. (22) with anti-windup; ``update(measurement, setpoint, dt) -> throttle``."""

    gains: YawRateGains
    integral: float = 0.0
    status: YawRateStatus = field(default_factory=YawRateStatus)

    def reset(self, integral_output: float = 0.0) -> None:
        """Zero the state; ``integral_output`` preloads the integral term (throttle units)."""
        self.integral = integral_output / self.gains.ki if self.gains.ki else 0.0
        self.status = YawRateStatus(output=integral_output, integral=self.integral)

    def update(self, measurement_rad_s: float, setpoint_rad_s: float, dt_s: float) -> float:
        g = self.gains
        st = self.status
        if not (math.isfinite(measurement_rad_s) and math.isfinite(setpoint_rad_s)):
            st.invalid_input = True
            st.invalid_count += 1
            return st.output
        st.invalid_input = False
        if not math.isfinite(dt_s) or dt_s < g.dt_min_s or dt_s > g.dt_max_s:
            st.dt_clamped_count += 1
            dt_s = g.dt_min_s if not math.isfinite(dt_s) or dt_s < g.dt_min_s else g.dt_max_s
        e = setpoint_rad_s - measurement_rad_s
        trial = self.integral + e * dt_s
        unsat = g.kp * e + g.ki * trial
        pushing_high = unsat > g.output_max and e > 0
        pushing_low = unsat < g.output_min and e < 0
        if not (pushing_high or pushing_low):
            self.integral = trial
        raw = g.kp * e + g.ki * self.integral
        out = min(max(raw, g.output_min), g.output_max)
        st.output, st.error_rad_s, st.integral = out, e, self.integral
        st.saturated = out != raw
        return out
