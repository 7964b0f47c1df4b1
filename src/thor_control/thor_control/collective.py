"""Collective: altitude P law on the wing pitch (Sec. 2, "collective pitch ... altitude control").

THOR-Mini (Table A.2) has a collective servo: both wings are pitched together about the
hover angle 0.262 rad,

    theta_cmd = theta_hover + K_c (z_sp - z) - K_d v_z,

K_c = ``collective_kp`` = 0.5 rad/m (Table A.2), K_d = 0 by default (the table's P law; the
climb inflow of the blade elements already damps the vertical motion). The servo's own rate
limit (1 rad/s) acts in the simulator; the command is clamped to a hover band so that a
large altitude error cannot push the wings into the transition range.

THOR-Spartan (Table A.1) has its wings locked at 0.262 rad and no collective servo. Its
altitude is the ground-effect equilibrium of the fixed omega_z (Sec. 2.4.2: "at every step
increase in omega_z, the craft would briefly climb before reaching an equilibrium"); the
hover controller runs no altitude loop for it, and keeps the whole flap range (pi/8) for
the cyclic: the flaps' cyclic authority is already the limiting factor of the position
hold (docs/control.md), and a flap collective of Eq. (26) moves the lift by only
2 k_fl C_l_delta (pi/8) omega^2 = 0.08 N of 4.9 N.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(frozen=True)
class CollectiveGains:
    """Gains and limits of :class:`AltitudeCollective`.

    Attributes
    ----------
    kp_rad_per_m : float
        Table A.2 ``collective_kp``.
    kd_rad_s_per_m : float
        Damping on the climb rate (0 = the table's P law).
    trim_rad : float
        Wing angle at zero error (the hover angle, 0.262 rad).
    min_rad, max_rad : float
        Command band.
    """

    kp_rad_per_m: float
    trim_rad: float
    kd_rad_s_per_m: float = 0.0
    min_rad: float = 0.12
    max_rad: float = 0.42
    dt_min_s: float = 1e-4
    dt_max_s: float = 0.1


@dataclass
class CollectiveStatus:
    output_rad: float = 0.0
    error_m: float = 0.0
    saturated: bool = False
    invalid_input: bool = False
    invalid_count: int = 0


@dataclass
class AltitudeCollective:
    """``update(height_m, height_sp_m, dt_s, climb_rate_m_s=0) -> wing-angle command (rad)``."""

    gains: CollectiveGains
    status: CollectiveStatus = field(default_factory=CollectiveStatus)

    def __post_init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.status = CollectiveStatus(output_rad=self.gains.trim_rad)

    def update(self, height_m: float, height_sp_m: float, dt_s: float, climb_rate_m_s: float = 0.0) -> float:
        g, st = self.gains, self.status
        if not (math.isfinite(height_m) and math.isfinite(height_sp_m) and math.isfinite(climb_rate_m_s)):
            st.invalid_input = True
            st.invalid_count += 1
            return st.output_rad
        st.invalid_input = False
        e = height_sp_m - height_m
        raw = g.trim_rad + g.kp_rad_per_m * e - g.kd_rad_s_per_m * climb_rate_m_s
        out = min(max(raw, g.min_rad), g.max_rad)
        st.output_rad, st.error_m, st.saturated = out, e, out != raw
        return out
