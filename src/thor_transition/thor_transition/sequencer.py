"""Forward-transition sequencer (Secs. 3.2-3.4): HOVER -> FT_A -> FT_B -> CRUISE, with ABORT.

A pure class (no ROS): it reads measurements and outputs the phase and a setpoint; the
controllers that follow the setpoint are plugged in (:class:`FtFlightController`), so the
sequencer does not know how attitude, rates or cruise are controlled.

Phases
------
HOVER
    The monocopter hover (yaw-rate lock). A transition request is held until the craft
    has hovered for ``min_hover_s`` (>= 5 s, Sec. 3.4.2) with fresh sensors, and refused
    (the craft stays in HOVER, :attr:`SequencerStatus.refusal` says why) when there is no
    valid table (missing, corrupt or stale: :class:`~thor_transition.tables.TableError`).
FT_A (Sec. 3.2)
    Attitude target upright (body z on world Z) at the current heading, yaw-rate setpoint
    0, wings to the cruise angle. Ends when |omega| < ``stop_rate_rad_s`` and the tilt is
    below ``upright_tilt_rad``, both held for ``settle_s``.
FT_B (Sec. 3.3)
    At its start the heading is measured and ``yaw_init = heading - target heading`` (paper
    convention) picks the table trajectory; the body-rate setpoint is ``F_i(t - t_start,
    yaw_init)``. The attitude setpoint is the reference obtained by integrating the same
    rates from the upright attitude at the measured heading (so a controller may close an
    attitude loop around the feed-forward rates); it ends on the cruise attitude q_f.
    After t_f the rate setpoint is 0 and the attitude target q_f; CRUISE starts once the
    attitude is within ``end_attitude_error_rad`` of q_f.
CRUISE
    Hands over to the cruise controller: :class:`CruiseCommand` (target heading, q_f).
    The sequencer's job is done; it raises no aborts in cruise.
ABORT (safe mode, latched until :meth:`FtSequencer.reset`)
    Causes: attitude error (FT_A tilt, FT_B deviation from the reference), altitude loss
    from the altitude at the start of FT_A, timeout (FT_A too long, FT_B not at q_f by
    t_f + margin), stale or missing sensors. Two stages:

    * ``LEVEL`` (when the craft is not spinning, |omega_z| <= ``abort_spin_rad_s``):
      attitude target the nearest upright attitude (tilt removed, heading kept), zero body rates, wings at
      the cruise angle (in that configuration the two motors lift along body z, a
      tailsitter hover, and the flaps sit in their slipstream), hold the FT start altitude;
    * ``RESPIN`` (once upright and still for ``settle_s``, or at once if the craft is still
      spinning): wings back to the hover angle, yaw-rate target the hover omega_z, no
      attitude target — the passively stable monocopter hover (Sec. 2.2) is the safe state.

    With stale sensors the setpoint is still produced from the last good values.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any, Mapping, Protocol

import numpy as np

from thor_dynamics.params import VehicleParams

from .attitude import (angle_between, cruise_attitude, enu_yaw_from_paper_heading, nearest_upright,
                       paper_heading_of_upright, quat_about_x, quat_conj, quat_mul, tilt_of, upright_from_paper_heading,
                       wrap_pi)
from .tables import FtTable, TableError


class FtPhase(str, Enum):
    """Flight phase; the values are ``thor_msgs_py.names.FLIGHT_MODES`` (``/thor/mode``)."""

    HOVER = "HOVER"
    FT_A = "FT_A"
    FT_B = "FT_B"
    CRUISE = "CRUISE"
    ABORT = "ABORT"
    BT_FLARE = "BT_FLARE"
    BT_SPIN = "BT_SPIN"


class AbortReason(str, Enum):
    ATTITUDE = "attitude_error"
    ALTITUDE = "altitude_loss"
    TIMEOUT = "timeout"
    STALE_SENSORS = "stale_sensors"
    CONTROLLER_LOST = "controller_lost"


@dataclass(frozen=True)
class FtMeasurement:
    """What the sequencer reads at one instant (world ENU, body frame ``thor/base_link``).

    Attributes
    ----------
    t_s : float
        Time now, s.
    quaternion_wxyz : ndarray (4,) or None
        Attitude (w, x, y, z), body -> world; None when unknown.
    body_rates_rad_s : ndarray (3,) or None
        Gyro, body frame, rad/s.
    altitude_m : float or None
        CoM height, m.
    attitude_stamp_s, rates_stamp_s, altitude_stamp_s : float or None
        When each was measured, s (for the staleness check).
    """

    t_s: float
    quaternion_wxyz: np.ndarray | None
    body_rates_rad_s: np.ndarray | None
    altitude_m: float | None
    attitude_stamp_s: float | None = None
    rates_stamp_s: float | None = None
    altitude_stamp_s: float | None = None


def measurement_from_snapshot(t_s: float, sensors: Any) -> FtMeasurement:
    """Build a measurement from a ``thor_dynamics.scenarios.SensorSnapshot`` (mocap pose + gyro)."""
    pose, imu = sensors.pose, sensors.imu
    return FtMeasurement(
        t_s=t_s,
        quaternion_wxyz=None if pose is None else np.array(pose.quaternion_wxyz),
        body_rates_rad_s=None if imu is None else np.array(imu.gyro_rad_s),
        altitude_m=None if pose is None else float(pose.position_m[2]),
        attitude_stamp_s=None if pose is None else pose.stamp_ns * 1e-9,
        rates_stamp_s=None if imu is None else imu.stamp_ns * 1e-9,
        altitude_stamp_s=None if pose is None else pose.stamp_ns * 1e-9,
    )


@dataclass(frozen=True)
class SequencerConfig:
    """Thresholds of the sequencer. Angles rad, rates rad/s, times s, heights m.

    ``target_heading_rad`` is in the paper's convention: 0 = north, clockwise positive
    (pi/2 = east, the target of Fig. 23).
    """

    target_heading_rad: float = math.pi / 2
    min_hover_s: float = 5.0
    stop_rate_rad_s: float = 0.3
    upright_tilt_rad: float = 0.1
    settle_s: float = 0.25
    ft_a_timeout_s: float = 6.0
    ft_a_max_tilt_rad: float = 0.5
    ft_b_max_attitude_error_rad: float = 0.5
    end_attitude_error_rad: float = 0.2
    ft_b_timeout_margin_s: float = 0.75
    max_altitude_loss_m: float = 1.0
    sensor_timeout_s: float = 0.1
    abort_spin_rad_s: float = 3.0
    #: Samples of the FT-b reference prepared at the start of FT-b.
    reference_steps: int = 400
    #: Nose-up pitch of the attitude FT-b ends on, rad, about body x from the paper's level
    #: q_f (Eq. 41). 0 (the paper): level. The simulated wing cruises past its stall, nose up
    #: by the cruise trim (~0.55 rad): a level end state put the wing in attached flow at 6-13
    #: m/s, the capture then pitched it back through the stall, and the craft climbed 1-3 m and
    #: fell 2-5 m (issue 14; docs/transition.md, "Hand-over"). The optimised reference is tilted
    #: by pitch * smoothstep(t / t_f) about body x, its rates by the same rotation's kinematics.
    handover_pitch_rad: float = 0.0
    #: Back transition (BT_FLARE, BT_SPIN; module docstring): length of the flare's attitude
    #: ramp from the cruise attitude to upright, s.
    bt_flare_s: float = 1.5
    #: BT aborts: attitude this far from the flare's reference, rad; this far below the altitude
    #: at the start of the back transition, m; the flare not upright and still by bt_flare_s +
    #: this, s; the spin not within bt_spin_tolerance of the hover omega_z after this, s.
    bt_max_attitude_error_rad: float = 0.6
    bt_max_altitude_loss_m: float = 2.0
    bt_flare_timeout_margin_s: float = 3.0
    bt_spin_timeout_s: float = 10.0
    #: BT_SPIN ends (HOVER) once |omega_z - target| <= this fraction of the target and the tilt is
    #: below upright_tilt_rad, both held for settle_s.
    bt_spin_tolerance: float = 0.1

    def __post_init__(self) -> None:
        for name in ("min_hover_s", "stop_rate_rad_s", "upright_tilt_rad", "settle_s", "ft_a_timeout_s",
                     "ft_a_max_tilt_rad", "ft_b_max_attitude_error_rad", "end_attitude_error_rad",
                     "ft_b_timeout_margin_s", "max_altitude_loss_m", "sensor_timeout_s", "abort_spin_rad_s",
                     "bt_flare_s", "bt_max_attitude_error_rad", "bt_max_altitude_loss_m", "bt_flare_timeout_margin_s",
                     "bt_spin_timeout_s", "bt_spin_tolerance"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"SequencerConfig.{name} must be a positive number, got {v!r}")
        if self.min_hover_s < 5.0:
            raise ValueError(f"SequencerConfig.min_hover_s must be >= 5 s (Sec. 3.4.2), got {self.min_hover_s}")
        if not math.isfinite(self.target_heading_rad):
            raise ValueError("SequencerConfig.target_heading_rad must be finite")
        if not (math.isfinite(self.handover_pitch_rad) and 0.0 <= self.handover_pitch_rad < 1.2):
            raise ValueError(f"SequencerConfig.handover_pitch_rad must be in [0, 1.2) rad, got {self.handover_pitch_rad!r}")


@dataclass(frozen=True)
class CruiseCommand:
    """Hand-over to the cruise controller.

    Attributes
    ----------
    heading_rad : float
        Target heading, paper convention (0 north, clockwise).
    heading_enu_rad : float
        The same direction in ENU (from east, counter-clockwise).
    attitude_wxyz : ndarray (4,)
        Fixed-wing attitude q_f at that heading, body -> world.
    """

    heading_rad: float
    heading_enu_rad: float
    attitude_wxyz: np.ndarray


@dataclass(frozen=True)
class FtSetpoint:
    """What the sequencer asks of the controllers (None: no demand on that quantity).

    Attributes
    ----------
    phase : FtPhase
    attitude_wxyz : ndarray (4,) or None
        Attitude target, body -> world (ENU).
    body_rate_rad_s : ndarray (3,) or None
        Body-rate setpoint (feed-forward in FT-b), body frame.
    yaw_rate_rad_s : float or None
        Spin (omega_z) target: the hover value in HOVER and ABORT/RESPIN, 0 in FT_A.
    wing_angle_rad : float
        Collective (wing angle) command for both wings.
    altitude_m : float or None
        Altitude to hold.
    cruise : CruiseCommand or None
    detail : str
        Abort reason and safe-mode stage, or the refusal of a request.
    """

    phase: FtPhase
    attitude_wxyz: np.ndarray | None = None
    body_rate_rad_s: np.ndarray | None = None
    yaw_rate_rad_s: float | None = None
    wing_angle_rad: float = 0.0
    altitude_m: float | None = None
    cruise: CruiseCommand | None = None
    detail: str = ""


@dataclass
class SequencerStatus:
    """For logging: the phase, when it began, the FT-b choice, aborts and refusals."""

    phase: FtPhase = FtPhase.HOVER
    phase_since_s: float | None = None
    yaw_init_rad: float | None = None
    t_f_s: float | None = None
    abort_reason: AbortReason | None = None
    safe_stage: str = ""
    refusal: str = ""
    transition_requested: bool = False
    back_transition_requested: bool = False
    history: list[tuple[float, str]] = field(default_factory=list)
    #: Altitude at the start of FT_A and of the back transition, m; the lowest altitude measured
    #: since the start of FT_A (over every later phase), m.
    ft_start_altitude_m: float | None = None
    bt_start_altitude_m: float | None = None
    lowest_altitude_m: float | None = None


class FtSequencer:
    """The FT state machine (see module docstring).

    Parameters
    ----------
    p : VehicleParams
        Vehicle (hover omega_z target, wing angles).
    table : FtTable or None
        FT-b tables; None (with ``table_error``) refuses every transition request.
    config : SequencerConfig
    table_error : str
        Why there is no table (shown in the refusal).
    """

    def __init__(self, p: VehicleParams, table: FtTable | None, config: SequencerConfig = SequencerConfig(),
                 table_error: str = "") -> None:
        self.p = p
        self.table = table
        self.config = config
        self.table_error = table_error if table is None else ""
        self.status = SequencerStatus()
        self._hover_since: float | None = None
        self._still_since: float | None = None
        self._last: FtMeasurement | None = None
        self._ft_start_altitude: float | None = None
        self._level_target = np.array([1.0, 0.0, 0.0, 0.0])
        self._abort_detail = ""
        self._ref_t = np.zeros(0)
        self._ref_q = np.zeros((0, 4))
        self._ref_w = np.zeros((0, 3))
        self._cruise_sp: tuple[float, FtSetpoint] | None = None
        self._bt_start_altitude: float | None = None
        self._bt: tuple[np.ndarray, np.ndarray, float] = (np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3), 0.0)

    @classmethod
    def from_table_file(cls, p: VehicleParams, path: str | Path, config: SequencerConfig = SequencerConfig()) -> "FtSequencer":
        """Load the table; a missing, corrupt or stale one gives a sequencer that refuses FT (stays in HOVER)."""
        try:
            return cls(p, FtTable.load(path, p), config)
        except TableError as exc:
            return cls(p, None, config, table_error=str(exc))

    # ------------------------------------------------------------------ commands
    def request_transition(self) -> bool:
        """Ask for the forward transition; False (with ``status.refusal``) when it cannot happen."""
        if self.table is None:
            self.status.refusal = f"forward transition refused, no valid FT table: {self.table_error}"
            return False
        if self.status.phase != FtPhase.HOVER:
            self.status.refusal = f"forward transition refused in phase {self.status.phase.value}"
            return False
        self.status.transition_requested = True
        self.status.refusal = ""
        return True

    def request_back_transition(self) -> bool:
        """Ask for the planned back transition cruise -> hover (BT_FLARE, BT_SPIN, HOVER);
        accepted in CRUISE only (False, with ``status.refusal``, elsewhere)."""
        if self.status.phase != FtPhase.CRUISE:
            self.status.refusal = f"back transition refused in phase {self.status.phase.value} (only from CRUISE)"
            return False
        self.status.back_transition_requested = True
        self.status.refusal = ""
        return True

    def reset(self) -> None:
        """Back to HOVER (after an abort, once the craft is in its hover again)."""
        self.status = SequencerStatus()
        self._reset_state()

    @property
    def phase(self) -> FtPhase:
        return self.status.phase

    # ------------------------------------------------------------------ the machine
    def update(self, m: FtMeasurement) -> FtSetpoint:
        """Advance the machine with a measurement and return the setpoint for the controllers."""
        fresh = self._fresh(m)
        if fresh:
            self._last = m
        ph = self.status.phase
        if self.status.phase_since_s is None:
            self.status.phase_since_s = m.t_s
        if fresh and self.status.ft_start_altitude_m is not None:
            low = self.status.lowest_altitude_m
            self.status.lowest_altitude_m = float(m.altitude_m) if low is None else min(low, float(m.altitude_m))  # type: ignore[arg-type]
        if ph == FtPhase.HOVER:
            return self._hover(m, fresh)
        if ph in (FtPhase.FT_A, FtPhase.FT_B, FtPhase.BT_FLARE, FtPhase.BT_SPIN) and not fresh:
            self._abort(m.t_s, AbortReason.STALE_SENSORS, "sensors stale or missing")
            return self._safe(m)
        if ph == FtPhase.FT_A:
            return self._ft_a(m)
        if ph == FtPhase.FT_B:
            return self._ft_b(m)
        if ph == FtPhase.CRUISE:
            if self.status.back_transition_requested and fresh:
                return self._start_bt(m)
            return self._cruise_setpoint()
        if ph == FtPhase.BT_FLARE:
            return self._bt_flare(m)
        if ph == FtPhase.BT_SPIN:
            return self._bt_spin(m)
        return self._safe(m)

    # ------------------------------------------------------------------ phases
    def _hover(self, m: FtMeasurement, fresh: bool) -> FtSetpoint:
        c = self.config
        if not fresh:
            self._hover_since = None
            if self.status.transition_requested:
                self.status.refusal = "waiting: sensors stale or missing"
        elif self._hover_since is None:
            self._hover_since = m.t_s
        if (self.status.transition_requested and fresh and self._hover_since is not None
                and m.t_s - self._hover_since >= c.min_hover_s):
            self.status.transition_requested = False
            self._ft_start_altitude = float(m.altitude_m)  # type: ignore[arg-type]
            self.status.ft_start_altitude_m = self.status.lowest_altitude_m = self._ft_start_altitude
            self._enter(FtPhase.FT_A, m.t_s)
            return self._ft_a(m)
        return FtSetpoint(FtPhase.HOVER, yaw_rate_rad_s=self.p.control.omega_z_target_rad_s,
                          wing_angle_rad=self.p.actuators.hover_wing_angle_rad, detail=self.status.refusal)

    def _ft_a(self, m: FtMeasurement) -> FtSetpoint:
        c = self.config
        q = np.asarray(m.quaternion_wxyz, dtype=float)
        w = np.asarray(m.body_rates_rad_s, dtype=float)
        tilt = tilt_of(q)
        if self._altitude_lost(m):
            return self._safe(m)
        if tilt > c.ft_a_max_tilt_rad:
            self._abort(m.t_s, AbortReason.ATTITUDE, f"tilt {tilt:.2f} rad in FT_A > {c.ft_a_max_tilt_rad}")
            return self._safe(m)
        if m.t_s - float(self.status.phase_since_s) > c.ft_a_timeout_s:  # type: ignore[arg-type]
            self._abort(m.t_s, AbortReason.TIMEOUT, f"rotation not stopped within {c.ft_a_timeout_s} s")
            return self._safe(m)
        still = float(np.linalg.norm(w)) < c.stop_rate_rad_s and tilt < c.upright_tilt_rad
        if not still:
            self._still_since = None
        elif self._still_since is None:
            self._still_since = m.t_s
        if self._still_since is not None and m.t_s - self._still_since >= c.settle_s:
            return self._start_ft_b(m)
        return FtSetpoint(FtPhase.FT_A, attitude_wxyz=nearest_upright(q),
                          body_rate_rad_s=None, yaw_rate_rad_s=0.0,
                          wing_angle_rad=self.p.actuators.cruise_wing_angle_rad, altitude_m=self._ft_start_altitude)

    def _start_ft_b(self, m: FtMeasurement) -> FtSetpoint:
        assert self.table is not None
        heading = paper_heading_of_upright(np.asarray(m.quaternion_wxyz, dtype=float))
        yaw_init = wrap_pi(heading - self.config.target_heading_rad)
        q_start = upright_from_paper_heading(heading)
        t_ref, q_ref = self.table.replay(yaw_init, self.config.reference_steps, q0=q_start)
        w_ref = self.table.rates(t_ref, np.full_like(t_ref, yaw_init))
        self._ref_t = t_ref
        self._ref_q, self._ref_w = tilt_reference(t_ref, q_ref, w_ref, self.config.handover_pitch_rad)
        self.status.yaw_init_rad = yaw_init
        self.status.t_f_s = float(t_ref[-1])
        self._enter(FtPhase.FT_B, m.t_s)
        return self._ft_b(m)

    def _ft_b(self, m: FtMeasurement) -> FtSetpoint:
        c = self.config
        tau = m.t_s - float(self.status.phase_since_s)  # type: ignore[arg-type]
        t_f = float(self.status.t_f_s)  # type: ignore[arg-type]
        q = np.asarray(m.quaternion_wxyz, dtype=float)
        if self._altitude_lost(m):
            return self._safe(m)
        q_f = handover_attitude(c.target_heading_rad, c.handover_pitch_rad)
        if tau >= t_f:
            if angle_between(q, q_f) <= c.end_attitude_error_rad:
                self._enter(FtPhase.CRUISE, m.t_s)
                return self._cruise_setpoint()
            if tau > t_f + c.ft_b_timeout_margin_s:
                self._abort(m.t_s, AbortReason.TIMEOUT,
                            f"attitude {angle_between(q, q_f):.2f} rad from q_f at t_f + {c.ft_b_timeout_margin_s} s")
                return self._safe(m)
            q_target, w_sp = q_f, np.zeros(3)
        else:
            q_target = self._reference(tau)
            w_sp = np.array([np.interp(tau, self._ref_t, self._ref_w[:, i]) for i in range(3)])
        err = angle_between(q, q_target)
        if err > c.ft_b_max_attitude_error_rad:
            self._abort(m.t_s, AbortReason.ATTITUDE, f"attitude {err:.2f} rad off the FT-b reference")
            return self._safe(m)
        return FtSetpoint(FtPhase.FT_B, attitude_wxyz=q_target, body_rate_rad_s=w_sp, yaw_rate_rad_s=None,
                          wing_angle_rad=self.p.actuators.cruise_wing_angle_rad, altitude_m=self._ft_start_altitude)

    # ------------------------------------------------------------------ back transition
    def _start_bt(self, m: FtMeasurement) -> FtSetpoint:
        """CRUISE -> BT_FLARE: the flare's reference turns the measured attitude to the nearest
        upright one (the heading kept), about a fixed body axis, by smoothstep(t / bt_flare_s)."""
        q0 = np.asarray(m.quaternion_wxyz, dtype=float)
        q0 = q0 / np.linalg.norm(q0)
        q_up = nearest_upright(q0)
        rel = quat_mul(quat_conj(q0), q_up)  # body-frame rotation q0 -> q_up
        if rel[0] < 0:
            rel = -rel
        angle = 2.0 * math.atan2(float(np.linalg.norm(rel[1:])), float(rel[0]))
        axis = rel[1:] / max(float(np.linalg.norm(rel[1:])), 1e-12)
        self._bt = (q0, axis, angle)
        self.status.back_transition_requested = False
        self._bt_start_altitude = float(m.altitude_m)  # type: ignore[arg-type]
        self.status.bt_start_altitude_m = self._bt_start_altitude
        self._enter(FtPhase.BT_FLARE, m.t_s)
        return self._bt_flare(m)

    def _bt_reference(self, tau: float) -> tuple[np.ndarray, np.ndarray]:
        q0, axis, angle = self._bt
        T = self.config.bt_flare_s
        x = min(max(tau / T, 0.0), 1.0)
        s_ = 3 * x * x - 2 * x ** 3
        s_dot = (6 * x - 6 * x * x) / T
        half = 0.5 * angle * s_
        q = quat_mul(q0, np.array([math.cos(half), *(math.sin(half) * axis)]))
        return q, axis * angle * s_dot

    def _bt_flare(self, m: FtMeasurement) -> FtSetpoint:
        c = self.config
        tau = m.t_s - float(self.status.phase_since_s)  # type: ignore[arg-type]
        q = np.asarray(m.quaternion_wxyz, dtype=float)
        w = np.asarray(m.body_rates_rad_s, dtype=float)
        loss = float(self._bt_start_altitude or 0.0) - float(m.altitude_m)  # type: ignore[arg-type]
        if loss > c.bt_max_altitude_loss_m:
            self._abort(m.t_s, AbortReason.ALTITUDE, f"lost {loss:.2f} m since the start of the back transition")
            return self._safe(m)
        q_ref, w_ref = self._bt_reference(tau)
        err = angle_between(q, q_ref)
        if err > c.bt_max_attitude_error_rad:
            self._abort(m.t_s, AbortReason.ATTITUDE, f"attitude {err:.2f} rad off the flare's reference")
            return self._safe(m)
        if tau > c.bt_flare_s + c.bt_flare_timeout_margin_s:
            self._abort(m.t_s, AbortReason.TIMEOUT, f"not upright and still within {c.bt_flare_s + c.bt_flare_timeout_margin_s} s")
            return self._safe(m)
        if tau >= c.bt_flare_s:
            still = float(np.linalg.norm(w)) < c.stop_rate_rad_s and tilt_of(q) < c.upright_tilt_rad
            if not still:
                self._still_since = None
            elif self._still_since is None:
                self._still_since = m.t_s
            if self._still_since is not None and m.t_s - self._still_since >= c.settle_s:
                self._enter(FtPhase.BT_SPIN, m.t_s)
                return self._bt_spin(m)
        return FtSetpoint(FtPhase.BT_FLARE, attitude_wxyz=q_ref, body_rate_rad_s=w_ref, yaw_rate_rad_s=None,
                          wing_angle_rad=self.p.actuators.cruise_wing_angle_rad, altitude_m=self._bt_start_altitude)

    def _bt_spin(self, m: FtMeasurement) -> FtSetpoint:
        c = self.config
        tau = m.t_s - float(self.status.phase_since_s)  # type: ignore[arg-type]
        q = np.asarray(m.quaternion_wxyz, dtype=float)
        w = np.asarray(m.body_rates_rad_s, dtype=float)
        target = self.p.control.omega_z_target_rad_s
        loss = float(self._bt_start_altitude or 0.0) - float(m.altitude_m)  # type: ignore[arg-type]
        if loss > c.bt_max_altitude_loss_m:
            self._abort(m.t_s, AbortReason.ALTITUDE, f"lost {loss:.2f} m since the start of the back transition")
            return self._safe(m)
        if tau > c.bt_spin_timeout_s:
            self._abort(m.t_s, AbortReason.TIMEOUT, f"omega_z {float(w[2]):.1f} rad/s not within "
                        f"{100 * c.bt_spin_tolerance:.0f} % of {target} rad/s after {c.bt_spin_timeout_s} s")
            return self._safe(m)
        spun = abs(float(w[2]) - target) <= c.bt_spin_tolerance * target and tilt_of(q) < c.upright_tilt_rad
        if not spun:
            self._still_since = None
        elif self._still_since is None:
            self._still_since = m.t_s
        if self._still_since is not None and m.t_s - self._still_since >= c.settle_s:
            self._enter(FtPhase.HOVER, m.t_s)
            self._hover_since = m.t_s
            return FtSetpoint(FtPhase.HOVER, yaw_rate_rad_s=target, wing_angle_rad=self.p.actuators.hover_wing_angle_rad)
        return FtSetpoint(FtPhase.BT_SPIN, attitude_wxyz=None, body_rate_rad_s=None, yaw_rate_rad_s=target,
                          wing_angle_rad=self.p.actuators.hover_wing_angle_rad, altitude_m=self._bt_start_altitude)

    def _cruise_setpoint(self) -> FtSetpoint:
        # the same every tick of CRUISE for a target heading: made once (it was 10 % of a cruise tick)
        h = self.config.target_heading_rad
        if self._cruise_sp is None or self._cruise_sp[0] != h:
            cmd = CruiseCommand(heading_rad=wrap_pi(h), heading_enu_rad=enu_yaw_from_paper_heading(h),
                                attitude_wxyz=handover_attitude(h, self.config.handover_pitch_rad))
            self._cruise_sp = (h, FtSetpoint(FtPhase.CRUISE, attitude_wxyz=cmd.attitude_wxyz,
                                             wing_angle_rad=self.p.actuators.cruise_wing_angle_rad, cruise=cmd))
        return self._cruise_sp[1]

    def _safe(self, m: FtMeasurement) -> FtSetpoint:
        """Setpoint of the ABORT safe mode (module docstring), from the last good measurement."""
        c = self.config
        last = self._last if self._last is not None else m
        st = self.status
        reason = f"{st.abort_reason.value if st.abort_reason else '?'}: {self._abort_detail}"
        if st.safe_stage == "LEVEL" and last.quaternion_wxyz is not None and last.body_rates_rad_s is not None:
            level = (tilt_of(np.asarray(last.quaternion_wxyz)) < 1.5 * c.upright_tilt_rad
                     and float(np.linalg.norm(last.body_rates_rad_s)) < c.stop_rate_rad_s)
            if not level:
                self._still_since = None
            elif self._still_since is None:
                self._still_since = last.t_s
            if self._still_since is not None and last.t_s - self._still_since >= c.settle_s:
                st.safe_stage = "RESPIN"
                st.history.append((last.t_s, "ABORT/RESPIN"))
        hold = self._ft_start_altitude if self._bt_start_altitude is None else self._bt_start_altitude
        if st.safe_stage == "LEVEL":
            return FtSetpoint(FtPhase.ABORT, attitude_wxyz=self._level_target,
                              body_rate_rad_s=np.zeros(3), yaw_rate_rad_s=0.0,
                              wing_angle_rad=self.p.actuators.cruise_wing_angle_rad,
                              altitude_m=hold, detail=f"{reason}; LEVEL")
        return FtSetpoint(FtPhase.ABORT, attitude_wxyz=None, body_rate_rad_s=None,
                          yaw_rate_rad_s=self.p.control.omega_z_target_rad_s,
                          wing_angle_rad=self.p.actuators.hover_wing_angle_rad,
                          altitude_m=hold, detail=f"{reason}; RESPIN")

    # ------------------------------------------------------------------ helpers
    def _reset_state(self) -> None:
        self._hover_since = None
        self._still_since = None
        self._last = None
        self._ft_start_altitude = None
        self._level_target = np.array([1.0, 0.0, 0.0, 0.0])
        self._abort_detail = ""
        self._ref_t = np.zeros(0)
        self._ref_q = np.zeros((0, 4))
        self._ref_w = np.zeros((0, 3))
        self._bt_start_altitude = None

    def _enter(self, phase: FtPhase, t_s: float) -> None:
        self.status.phase = phase
        self.status.phase_since_s = t_s
        self.status.history.append((t_s, phase.value))
        self._still_since = None

    def controller_lost(self, t_s: float, detail: str) -> bool:
        """The controller that flies these setpoints stopped answering (the sequencer node saw
        no command for its timeout): go to the ABORT safe mode from any other phase, so that a
        controller that comes back, or a pilot's, flies the safe setpoint. True if it aborted now."""
        if self.status.phase == FtPhase.ABORT:
            return False
        self._abort(t_s, AbortReason.CONTROLLER_LOST, detail)
        return True

    def _abort(self, t_s: float, reason: AbortReason, detail: str) -> None:
        spinning = True
        if self._last is not None and self._last.body_rates_rad_s is not None:
            spinning = abs(float(self._last.body_rates_rad_s[2])) > self.config.abort_spin_rad_s
        self.status.abort_reason = reason
        self._abort_detail = detail
        self.status.safe_stage = "RESPIN" if spinning else "LEVEL"
        q_last = None if self._last is None else self._last.quaternion_wxyz
        self._level_target = np.array([1.0, 0.0, 0.0, 0.0]) if q_last is None else nearest_upright(np.asarray(q_last))
        self._enter(FtPhase.ABORT, t_s)

    def _altitude_lost(self, m: FtMeasurement) -> bool:
        loss = float(self._ft_start_altitude) - float(m.altitude_m)  # type: ignore[arg-type]
        if loss > self.config.max_altitude_loss_m:
            self._abort(m.t_s, AbortReason.ALTITUDE, f"lost {loss:.2f} m since the start of the transition")
            return True
        return False

    def _fresh(self, m: FtMeasurement) -> bool:
        if m.quaternion_wxyz is None or m.body_rates_rad_s is None or m.altitude_m is None:
            return False
        q = list(map(float, m.quaternion_wxyz))
        isfinite = math.isfinite
        if not (all(map(isfinite, q)) and all(map(isfinite, map(float, m.body_rates_rad_s)))
                and isfinite(float(m.altitude_m))):
            return False
        n2 = 0.0
        for v in q:  # the squares summed in order, as sum() of floats does (Python 3.11)
            n2 += v * v
        if math.sqrt(n2) < 0.5:
            return False
        for s in (m.attitude_stamp_s, m.rates_stamp_s, m.altitude_stamp_s):
            if s is None or m.t_s - s > self.config.sensor_timeout_s:
                return False
        return True

    def _reference(self, tau: float) -> np.ndarray:
        """FT-b reference attitude at ``tau`` s into FT-b (normalised linear interpolation of the replay)."""
        k = int(np.clip(np.searchsorted(self._ref_t, tau) - 1, 0, len(self._ref_t) - 2))
        a = (tau - self._ref_t[k]) / (self._ref_t[k + 1] - self._ref_t[k])
        q0, q1 = self._ref_q[k], self._ref_q[k + 1]
        q = (1.0 - a) * q0 + a * (q1 if np.dot(q0, q1) >= 0 else -q1)
        return q / np.linalg.norm(q)


def handover_attitude(heading_rad: float, pitch_rad: float) -> np.ndarray:
    """The attitude FT-b ends on: q_f of the paper heading, nose up by ``pitch_rad`` about body x."""
    q_f = cruise_attitude(heading_rad)
    return q_f if pitch_rad == 0.0 else quat_mul(q_f, quat_about_x(pitch_rad))


def tilt_reference(t: np.ndarray, q: np.ndarray, w: np.ndarray, pitch_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """The FT-b reference turned nose up by ``pitch_rad * s(t)`` about body x, s the smoothstep
    3 x^2 - 2 x^3 of x = t / t_f (0 and 1 with zero slope at both ends).

    q'(t) = q(t) (x) Rx(phi(t)); its body rates are w' = Rx(phi)^T w + phi_dot e_x (from
    q'_dot = 1/2 q' (x) (0, w')), so the tilted reference is still the integral of its rates.

    Returns
    -------
    q' (n, 4), w' (n, 3)
    """
    if pitch_rad == 0.0:
        return q, w
    x = np.clip(t / t[-1], 0.0, 1.0)
    phi = pitch_rad * (3 * x ** 2 - 2 * x ** 3)
    phi_dot = pitch_rad * (6 * x - 6 * x ** 2) / t[-1]
    r = np.column_stack([np.cos(phi / 2), np.sin(phi / 2), np.zeros_like(phi), np.zeros_like(phi)])
    q2 = quat_mul(q, r)
    c, s_ = np.cos(phi), np.sin(phi)
    w2 = np.column_stack([w[:, 0] + phi_dot, c * w[:, 1] + s_ * w[:, 2], -s_ * w[:, 1] + c * w[:, 2]])
    return q2, w2


class SetpointFollower(Protocol):
    """A controller that turns a setpoint into actuator commands (e.g. from ``thor_control``).

    It gets the raw sensor snapshot (what a ``scenarios.Controller`` reads) as well as the
    sequencer's setpoint, so existing controllers are wrapped in a line or two.
    """

    def update(self, t: float, sensors: Any, setpoint: FtSetpoint, dt_s: float) -> np.ndarray:
        """Command (6,) in ``thor_msgs_py.names.ACTUATOR_NAMES`` order."""
        ...


class FtFlightController:
    """The sequencer plus one plugged-in follower per phase; a ``scenarios.Controller``.

    Parameters
    ----------
    sequencer : FtSequencer
    followers : mapping FtPhase -> SetpointFollower
        Every phase needs one (the same object may serve several phases).
    """

    def __init__(self, sequencer: FtSequencer, followers: Mapping[FtPhase, SetpointFollower]) -> None:
        # the back transition's phases are optional: without followers for them it is refused
        missing = [ph.value for ph in FtPhase if ph not in followers and ph not in (FtPhase.BT_FLARE, FtPhase.BT_SPIN)]
        if missing:
            raise ValueError(f"followers: no controller for phase(s) {', '.join(missing)}")
        self.sequencer = sequencer
        self.followers = dict(followers)
        self.last_setpoint: FtSetpoint | None = None

    @property
    def mode(self) -> str:
        """Flight mode for ``/thor/mode``."""
        return self.sequencer.phase.value

    def request_transition(self) -> bool:
        return self.sequencer.request_transition()

    def request_back_transition(self) -> bool:
        """The planned back transition cruise -> hover (the sequencer's; CRUISE only); refused
        when no follower flies BT_FLARE and BT_SPIN."""
        if FtPhase.BT_FLARE not in self.followers or FtPhase.BT_SPIN not in self.followers:
            self.sequencer.status.refusal = "back transition refused: no follower for BT_FLARE and BT_SPIN"
            return False
        return self.sequencer.request_back_transition()

    def update(self, t: float, sensors: Any, dt_s: float) -> np.ndarray:
        """``sensors``: a ``thor_dynamics.scenarios.SensorSnapshot``."""
        sp = self.sequencer.update(measurement_from_snapshot(t, sensors))
        self.last_setpoint = sp
        return np.asarray(self.followers[sp.phase].update(t, sensors, sp, dt_s), dtype=float)


__all__ = ["AbortReason", "CruiseCommand", "FtFlightController", "FtMeasurement", "FtPhase", "FtSequencer",
           "FtSetpoint", "SequencerConfig", "SequencerStatus", "SetpointFollower", "measurement_from_snapshot"]
