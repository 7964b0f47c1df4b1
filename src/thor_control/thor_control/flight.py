"""The whole flight: hover -> FT-a -> FT-b -> cruise, thor_control's laws behind the FT sequencer.

:func:`build_transition_flight` wires one follower per phase of
:class:`thor_transition.sequencer.FtFlightController` (the sequencer decides the phase and
the setpoint, the followers turn it into commands; docs/transition.md):

==========  ===================================================================
HOVER       :class:`~thor_control.hover.HoverController` (omega_z lock, cyclic position hold, collective)
FT_A        :class:`~thor_control.ft_a.FtAController` (Sec. 3.2: spin to 0, body z up, wings to pi/2)
FT_B        :class:`~thor_control.ft_b.FtBRateFollower` on the table rates + the reference attitude (Sec. 3.3)
CRUISE      :class:`~thor_control.cruise.CruiseController` on the target heading, then an orbit (Sec. 3.5)
ABORT       LEVEL: the FT-b follower holding the sequencer's upright target (a tailsitter hover);
            RESPIN: a fresh HoverController at the position where RESPIN began (``respin_enabled``)
==========  ===================================================================

The transition is requested at construction; the sequencer holds the request until the
craft has hovered for 5 s (Sec. 3.4.2) and starts FT-b from the heading FT-a leaves.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from thor_dynamics.params import VehicleParams
from thor_dynamics.scenarios import trim_throttle
from thor_transition.attitude import angle_between, nearest_upright
from thor_transition.sequencer import FtFlightController, FtPhase, FtSequencer, FtSetpoint, SequencerConfig
from thor_transition.tables import FtTable, default_table_path

from .cruise import (SECTION_STALL_RAD, CruiseConfig, CruiseController, body_alpha_at_local, cruise_attitude,
                     cruise_effectiveness_table, post_stall_trim, thrust_at_local)
from .ft_a import quat_rotate
from .ft_a import EffectivenessTable, FtAController
from .ft_b import FtBConfig, FtBRateFollower, SpeedScheduledAllocation
from .hover import HoverController, default_hover_config


#: Airspeeds of the cruise law's effectiveness tables (m/s): FT-b ends at 7-14 m/s.
CRUISE_AIRSPEEDS_M_S = (4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0)


@dataclass(frozen=True)
class CruisePlan:
    """What to fly once in cruise.

    Attributes
    ----------
    airspeed_m_s : cruise airspeed setpoint, m/s.
    altitude_m : cruise altitude, m; None: the altitude at the start of the transition.
    orbit_after_s : after this long in cruise, orbit (None: keep the target heading).
    orbit_radius_m : orbit radius, m; the centre is put on the left of the track at the
        switch (counter-clockwise orbit entered tangentially).
    capture_rate_rad_s, capture_attitude_rad, capture_max_s : at the start of CRUISE the FT-b
        follower turns the craft from q_f to the cruise trim attitude until |omega| <
        capture_rate (rad/s) and the attitude is within capture_attitude (rad) of it, for at
        most capture_max (s).
    course_rate_rad_s : rate at which the course setpoint turns from the track at the start
        of the cruise law to the target heading, rad/s.
    gains : the cruise law's gains (its airspeed, altitude and course are set from the above).
    """

    airspeed_m_s: float = 8.0
    altitude_m: float | None = None
    orbit_after_s: float | None = None
    orbit_radius_m: float = 25.0
    #: After this long in cruise, request the planned back transition to the hover (BT_FLARE,
    #: BT_SPIN, HOVER; None: stay in cruise).
    back_transition_after_s: float | None = None
    capture_rate_rad_s: float = 0.3
    capture_attitude_rad: float = 0.15
    capture_max_s: float = 1.5
    course_rate_rad_s: float = 0.2
    #: Attitude gain (1/s) and rate limits (rad/s) of the capture (None: the FT-b follower's):
    #: past ~10 m/s the flight path turns up with the attached wing's lift at ~3 rad/s, and the
    #: nose must outrun it to stall the wing (docs/control.md, "Cruise hand-over").
    capture_k_attitude_per_s: tuple[float, float, float] | None = (10.0, 4.0, 4.0)
    capture_max_rate_rad_s: tuple[float, float, float] | None = (6.0, 6.0, 6.0)
    #: FT-b ends nose up by this much from the paper's level q_f (the sequencer's
    #: ``handover_pitch_rad``): the cruise trim pitch, so that the wing is never put back into
    #: attached flow between FT-b and cruise (docs/control.md, "Cruise hand-over").
    handover_pitch_rad: float = 0.0
    #: Look the cruise trim (angle of attack past the stall, thrust) up at the measured speed
    #: from the model's level-flight trim (:func:`~thor_control.cruise.post_stall_trim`) in the
    #: capture and the cruise law, instead of the fixed 0.55 rad and m g sin(pitch).
    post_stall_trim: bool = True
    #: The cruise law's stall floor margin (``CruiseConfig.stall_floor_margin_rad``), rad; None: off.
    stall_floor_margin_rad: float | None = 0.026
    #: The cruise law's total-energy thrust gains (``CruiseConfig.k_height_thrust_n_per_m``,
    #: ``k_climb_thrust_n_s_per_m``), N/m and N s/m.
    height_thrust_gains: tuple[float, float] = (2.0, 2.0)
    #: Add that share (``height_thrust_gains`` on the height error to the cruise altitude and the
    #: climb rate) to the capture's trim thrust too, before its slipstream cap (docs/control.md,
    #: "Cruise hand-over").
    capture_energy_thrust: bool = True
    #: The lowest thrust (N) the capture's slipstream cap may leave below the trim schedule's first
    #: speed (the cruise law's ``min_thrust_n`` at and above it): pitching up through the attached
    #: band at 4.5-6 m/s on the flaps' 1 N the craft sank 0.5 m; 1.5-3.5 N measured alike, 4 N
    #: re-attached the flow and climbed 3 m (docs/control.md, "Cruise hand-over").
    capture_low_speed_thrust_floor_n: float = 2.5
    #: Tuned on the FT-b hand-over (docs/control.md): 2.5x the climb damping and 2.5x the speed
    #: gain of the orbit's defaults (with the defaults the craft, leaving FT-b nose-level at
    #: 7-12 m/s, swung 5-10 m in height: a phugoid); the speed setpoint ramped down at 1 m/s^2
    #: from the 11-13 m/s the near-pi turns leave (the step braked the craft to 5 m/s), and up
    #: from the 4.5-6 m/s the capture of the short FT-b leaves (the step's 3-5 N of thrust threw
    #: the craft up by 1 m, and its integral held it 0.5 m high for seconds).
    gains: CruiseConfig = CruiseConfig(k_climb_rad_s_per_m=0.2, k_speed_n_s_per_m=1.5, min_thrust_n=1.0,
                                       k_overspeed_pitch_rad_s_per_m=0.1, alt_integral_limit_rad=0.25,
                                       scheduled_airspeeds_m_s=CRUISE_AIRSPEEDS_M_S, airspeed_ramp_m_s2=1.0,
                                       airspeed_ramp_from_below=True)


def legacy_cruise_plan(**overrides: Any) -> CruisePlan:
    """The cruise plan of commit 62b8217 (before issue 14): the one the recorded controller
    trace of ``test_control_speed.py`` was flown with."""
    return replace(CruisePlan(handover_pitch_rad=0.0, post_stall_trim=False, stall_floor_margin_rad=None,
                              height_thrust_gains=(0.0, 0.0), capture_energy_thrust=False,
                              capture_low_speed_thrust_floor_n=0.0, capture_k_attitude_per_s=None,
                              capture_max_rate_rad_s=None,
                              gains=replace(CruisePlan().gains, airspeed_ramp_from_below=False)), **overrides)


def resolve_plan(p: VehicleParams, plan: CruisePlan) -> CruisePlan:
    """The plan with the model-derived parts of its cruise gains filled in (the trim schedule)."""
    g = plan.gains
    if plan.post_stall_trim and g.trim_schedule is None:
        g = replace(g, trim_schedule=post_stall_trim(p))
    if plan.stall_floor_margin_rad is not None and g.stall_floor_margin_rad is None:
        g = replace(g, stall_floor_margin_rad=plan.stall_floor_margin_rad)
    if plan.height_thrust_gains != (g.k_height_thrust_n_per_m, g.k_climb_thrust_n_s_per_m):
        g = replace(g, k_height_thrust_n_per_m=plan.height_thrust_gains[0],
                    k_climb_thrust_n_s_per_m=plan.height_thrust_gains[1])
    return plan if g is plan.gains else replace(plan, gains=g)


class _Hover:
    def __init__(self, hover: HoverController) -> None:
        self.hover = hover
        self.last: np.ndarray | None = None

    def update(self, t: float, sensors: Any, sp: FtSetpoint, dt_s: float) -> np.ndarray:
        self.last = self.hover.update(t, sensors, dt_s)
        return self.last


class _FtA:
    def __init__(self, ft_a: FtAController, hover: _Hover) -> None:
        self.ft_a, self.hover, self.started = ft_a, hover, False

    def update(self, t: float, sensors: Any, sp: FtSetpoint, dt_s: float) -> np.ndarray:
        if not self.started:
            self.started = True
            if self.hover.last is not None:
                self.ft_a.start_from_wing_angle(float(self.hover.last[4]))
            if sp.altitude_m is not None:
                self.ft_a._height_sp = float(sp.altitude_m)
        return self.ft_a.update(t, sensors, dt_s)


class _SpinUp:
    """BT_SPIN (the back transition's spin-up; docs/control.md, "Back transition"): a fresh
    :class:`HoverController` holding the position where BT_SPIN began at the altitude of the
    back transition's start. Its omega_z PI (Eq. 22) saturates both motors while its collective
    brings the wings from pi/2 back to the hover angle at the servo rate, and the chord-wise
    thrust spins the craft up; while the wings still point that thrust upward (sin(theta) of
    it lifts the craft) the throttle is capped at what holds the altitude (an altitude PD on
    the vertical thrust less the wings' lift, taken as the weight times (omega_z / target)^2),
    and the PI's integral is set back to the capped throttle (no wind-up). Without the cap the
    abort's re-spin climbed 6 m (docs/control.md, "Re-spin").
    """

    def __init__(self, flight: "TransitionFlight") -> None:
        self.flight = flight
        self.hover: HoverController | None = None
        self._wing = flight.p.actuators.cruise_wing_angle_rad
        self._z_sp = 0.0
        self.capped_ticks = 0

    def update(self, t: float, sensors: Any, sp: FtSetpoint, dt_s: float) -> np.ndarray:
        p = self.flight.p
        fb = self.flight.ft_b
        pos = fb.position_world_m
        pos = np.zeros(3) if pos is None else pos
        if self.hover is None:
            self._z_sp = float(pos[2]) if sp.altitude_m is None else float(sp.altitude_m)
            h = max(self._z_sp, p.geometry.rest_height_m)
            self.hover = HoverController(p, default_hover_config(p, (float(pos[0]), float(pos[1]), h)),
                                         trim_throttle(p, p.control.omega_z_target_rad_s, h))
        u = np.asarray(self.hover.update(t, sensors, dt_s), dtype=float)
        a = p.actuators
        dt = min(max(dt_s, 1e-4), 0.05) if math.isfinite(dt_s) else 0.004
        rate = min(max((float(u[4]) - self._wing) / a.wing_time_constant_s, -a.wing_rate_limit_rad_s),
                   a.wing_rate_limit_rad_s)
        self._wing += rate * dt  # the servo's position (the simulator's first order + rate limit)
        imu = sensors.imu
        wz = 0.0 if imu is None else float(imu.gyro_rad_s[2])
        m, g = p.rigid_body.mass_kg, p.environment.gravity_m_s2
        vz = float(fb.velocity_world_m_s[2])
        lift = m * g * min(1.0, (wz / p.control.omega_z_target_rad_s) ** 2)
        need = m * (g + 2.0 * (self._z_sp - float(pos[2])) - 2.0 * vz) - lift
        per_motor = max(need, 0.0) / (2.0 * max(math.sin(self._wing), 0.2))
        mot = p.motor
        u_cap = min(max((per_motor - mot.thrust_offset_static_n) / mot.thrust_gain_static_n, 0.0), 1.0)
        mean = 0.5 * (float(u[0]) + float(u[1]))
        if mean > u_cap:
            self.capped_ticks += 1
            d = 0.5 * (float(u[1]) - float(u[0]))
            u[0], u[1] = u_cap - d, u_cap + d
            self.hover.yaw.reset(u_cap)
        return u


class _Late:
    """Follower of FT_B, CRUISE and ABORT (the flight's own methods)."""

    def __init__(self, flight: "TransitionFlight") -> None:
        self.flight = flight

    def update(self, t: float, sensors: Any, sp: FtSetpoint, dt_s: float) -> np.ndarray:
        return self.flight._follow(t, sensors, sp, dt_s)


class TransitionFlight(FtFlightController):
    """:class:`FtFlightController` with thor_control's followers; a ``scenarios.Controller``.

    Attributes (besides the base class's)
    ----------
    ft_b : FtBRateFollower  (also LEVEL / RESPIN of the abort)
    cruise : CruiseController or None (built at the start of CRUISE)
    respin_enabled : RESPIN flies a fresh HoverController (default); False holds the craft
        upright as a tailsitter instead and sets ``respin_unavailable``.
    """

    def __init__(self, p: VehicleParams, sequencer: FtSequencer, hover: HoverController, ft_a: FtAController,
                 ft_b: FtBRateFollower, plan: CruisePlan, cruise_table: EffectivenessTable | None = None,
                 cruise_allocation: SpeedScheduledAllocation | None = None) -> None:
        self.p = p
        self.plan = plan
        self.ft_b = ft_b
        self.cruise: CruiseController | None = None
        self.cruise_since_s: float | None = None
        self.respin_unavailable = False
        #: RESPIN of the abort flies a fresh HoverController (False: keep the tailsitter hold).
        self.respin_enabled = True
        self._respin: HoverController | None = None
        self._cruise_table = cruise_table
        self._cruise_allocation = cruise_allocation
        self._orbiting = False
        self._capture_until: float | None = None
        self._course_sp: float | None = None
        #: The plan's back transition was requested (and accepted) in cruise.
        self.back_transition_requested = False
        #: Cruise altitude when the plan has none and this flight's sequencer does not run (set by
        #: :class:`SetpointFlight` from the sequencer node's FT_A setpoint), m.
        self.cruise_altitude_m: float | None = None
        self._flaring = False
        self._hover = _Hover(hover)
        self._ft_a = _FtA(ft_a, self._hover)
        late = _Late(self)
        self._spin = _SpinUp(self)
        super().__init__(sequencer, {FtPhase.HOVER: self._hover, FtPhase.FT_A: self._ft_a,
                                     FtPhase.FT_B: late, FtPhase.CRUISE: late, FtPhase.ABORT: late,
                                     FtPhase.BT_FLARE: late, FtPhase.BT_SPIN: self._spin})

    def update(self, t: float, sensors: Any, dt_s: float) -> np.ndarray:
        """As :meth:`FtFlightController.update`; the FT-b follower sees every pose (estimates stay warm)."""
        self.ft_b.observe(sensors)
        if self._spin.hover is not None and self._hover.hover is not self._spin.hover:
            self._hover.hover = self._spin.hover  # the hover after a back transition: the spin-up's
        return super().update(t, sensors, dt_s)

    def _follow(self, t: float, sensors: Any, sp: FtSetpoint, dt_s: float) -> np.ndarray:
        if sp.phase == FtPhase.CRUISE:
            return self._cruise(t, sensors, sp, dt_s)
        if sp.phase == FtPhase.ABORT and sp.attitude_wxyz is None:
            if self.respin_enabled:
                return self._respin_update(t, sensors, dt_s)
            # RESPIN asked with the re-spin off: hold the tailsitter upright at the cruise wing angle
            self.respin_unavailable = True
            q = self.ft_b.quaternion_wxyz
            target = None if q is None else nearest_upright(q)
            return self.ft_b.update(t, sensors, target, None, dt_s, self.p.actuators.cruise_wing_angle_rad,
                                    sp.altitude_m)
        if sp.phase == FtPhase.BT_FLARE and not self._flaring:
            self._flaring = True
            self.ft_b.reset()  # the flare starts from the cruise law's commands, not the capture's integrator
        return self.ft_b.update(t, sensors, sp.attitude_wxyz, sp.body_rate_rad_s, dt_s, sp.wing_angle_rad,
                                sp.altitude_m)

    def _respin_update(self, t: float, sensors: Any, dt_s: float) -> np.ndarray:
        """RESPIN: a fresh :class:`HoverController` holding the position where RESPIN began.

        From the LEVEL stage (upright, still, wings at pi/2) its omega_z PI (Eq. 22) saturates
        both motors while its collective brings the wings back to the hover angle at the servo
        rate; the chord-wise thrust spins the craft up (measured: 35 rad/s 1.5 s later, a 6 m
        climb on the way, back at the height 10 s later; docs/control.md).
        """
        if self._respin is None:
            pos = self.ft_b.position_world_m
            pos = np.zeros(3) if pos is None else pos
            h = max(float(pos[2]), self.p.geometry.rest_height_m)
            self._respin = HoverController(self.p, default_hover_config(self.p, (float(pos[0]), float(pos[1]), h)),
                                           trim_throttle(self.p, self.p.control.omega_z_target_rad_s, h))
        return self._respin.update(t, sensors, dt_s)

    def _cruise_altitude(self) -> float | None:
        """The cruise altitude: the plan's, else the FT start altitude (None: not known)."""
        alt = self.plan.altitude_m if self.plan.altitude_m is not None else self.cruise_altitude_m
        return self.sequencer._ft_start_altitude if alt is None else alt

    def _cruise(self, t: float, sensors: Any, sp: FtSetpoint, dt_s: float) -> np.ndarray:
        plan = self.plan
        if self._capture_until is None:
            self._capture_until = t + plan.capture_max_s
        if self.cruise is None and t < self._capture_until:
            # Eq. (41) leaves the end rates free: FT-b ends turning at up to ~1.5 rad/s. The
            # FT-b follower (whose rate loop works at those rates) brings them to zero on the
            # level attitude q_f before the cruise law, tuned for small rates, takes over.
            # It aims at the cruise trim attitude (q_f has no angle of attack) with the cruise
            # trim thrust, not FT-b's, which would keep accelerating the now level craft at ~1 g.
            imu = sensors.imu
            w = np.zeros(3) if imu is None else np.asarray(imu.gyro_rad_s, dtype=float)
            assert sp.cruise is not None
            g = plan.gains
            # along the track the craft flies (FT-b may end with 20 deg of sideslip); the cruise
            # law then turns the course to the target at course_rate_rad_s
            v = self.ft_b.velocity_world_m_s
            track = (math.atan2(float(v[1]), float(v[0])) if math.hypot(float(v[0]), float(v[1])) > 1.0
                     else float(sp.cruise.heading_enu_rad))
            pitch_c = g.pitch_trim_rad
            thrust = self.p.rigid_body.mass_kg * self.p.environment.gravity_m_s2 * math.sin(g.pitch_trim_rad)
            if g.trim_schedule is not None:
                speed = float(np.linalg.norm(v))
                pitch_c = float(np.interp(speed, g.trim_schedule[0], g.trim_schedule[1]))
                thrust = float(np.interp(speed, g.trim_schedule[0], g.trim_schedule[2]))
            q_trim = cruise_attitude(track, pitch_c, 0.0)
            alt, pos = self._cruise_altitude(), self.ft_b.position_world_m
            if plan.capture_energy_thrust and alt is not None and pos is not None:
                # the cruise law's total-energy share already here: the nose-up rotation at 4-6 m/s
                # (the elevator's down-force, the stalled drag) sinks the craft at up to 2.5 m/s, and
                # the cruise law then met that sink with 10-15 N of thrust (the slipstream
                # re-attached the flow: a 1 m zoom)
                kh, kc = plan.height_thrust_gains
                thrust += kh * (alt - float(pos[2])) - kc * float(v[2])
            q = self.ft_b.quaternion_wxyz
            near = q is not None and angle_between(q, q_trim) < plan.capture_attitude_rad
            if g.trim_schedule is not None and q is not None and speed >= 0.5 * g.trim_schedule[0][0]:
                # while the wing is still in attached flow (FT-b ends nose level), the thrust at
                # the floor the flaps need: the slipstream of the trim thrust raises both the
                # stall angle and the attached lift (Eqs. 30-31), and pitching up through it at
                # 6-13 m/s threw the craft up at 2-3 m/s
                nose = quat_rotate(q, np.array([0.0, 0.0, 1.0]))
                alpha = math.asin(max(-1.0, min(1.0, float(nose[2])))) - math.atan2(float(v[2]), math.hypot(float(v[0]), float(v[1])))
                margin = g.stall_floor_margin_rad or 0.0
                # below the trim schedule's speeds (the short FT-b ends at 4.5-6 m/s) the attached lift
                # is small and the rotation on the flaps' floor sank the craft at up to 2.5 m/s
                floor = (g.min_thrust_n if speed >= g.trim_schedule[0][0]
                         else max(g.min_thrust_n, plan.capture_low_speed_thrust_floor_n))
                thrust = min(thrust, max(thrust_at_local(self.p, SECTION_STALL_RAD + margin, speed, alpha), floor))
            if float(np.linalg.norm(w)) > plan.capture_rate_rad_s or not near:
                # the trim thrust, not less: the flaps that pitch the nose up sit in the slipstream
                return self.ft_b.update(t, sensors, q_trim, None, dt_s, sp.wing_angle_rad, None, thrust_n=thrust,
                                        k_attitude_per_s=plan.capture_k_attitude_per_s,
                                        max_rate_rad_s=plan.capture_max_rate_rad_s)
        if self.cruise is None:
            assert sp.cruise is not None
            alt = self._cruise_altitude()
            if alt is None:
                pos = self.ft_b.position_world_m
                alt = 0.0 if pos is None else float(pos[2])
            cfg = replace(plan.gains, airspeed_sp_m_s=plan.airspeed_m_s, altitude_sp_m=float(alt),
                          course_sp_rad=float(sp.cruise.heading_enu_rad), orbit_center_m=None)
            self.cruise = CruiseController(self.p, cfg, table=self._cruise_table,
                                           scheduled_allocation=self._cruise_allocation)
            pos, q, stamp = self.ft_b.position_world_m, self.ft_b.quaternion_wxyz, self.ft_b.pose_stamp_ns
            if pos is not None and q is not None and stamp is not None:
                self.cruise.prime(pos, self.ft_b.velocity_world_m_s, stamp, q)
            self.cruise_since_s = t
            v = self.ft_b.velocity_world_m_s
            self._course_sp = (math.atan2(float(v[1]), float(v[0])) if math.hypot(float(v[0]), float(v[1])) > 1.0
                               else float(sp.cruise.heading_enu_rad))
        if not self._orbiting and self._course_sp is not None and sp.cruise is not None:
            # the course setpoint turns from the track FT-b leaves to the target heading at a
            # bounded rate: a step of 20-30 deg banked the craft hard while it was still sinking
            step = plan.course_rate_rad_s * (dt_s if math.isfinite(dt_s) and dt_s > 0 else 0.004)
            target = float(sp.cruise.heading_enu_rad)
            err = math.remainder(target - self._course_sp, 2.0 * math.pi)
            # on the target exactly once within a step (course_sp + err may miss it by an ulp,
            # and the config would then be replaced on every tick)
            self._course_sp = target if abs(err) <= step else math.remainder(self._course_sp + math.copysign(step, err),
                                                                               2.0 * math.pi)
            if self._course_sp != self.cruise.config.course_sp_rad:  # (a replace a tick was 10 % of it)
                self.cruise.config = replace(self.cruise.config, course_sp_rad=self._course_sp)
        if (plan.back_transition_after_s is not None and not self.back_transition_requested
                and self.cruise_since_s is not None and t - self.cruise_since_s >= plan.back_transition_after_s):
            self.back_transition_requested = self.request_back_transition()
        if (plan.orbit_after_s is not None and not self._orbiting and self.cruise_since_s is not None
                and t - self.cruise_since_s >= plan.orbit_after_s):
            self._orbiting = True
            pos = self.ft_b.position_world_m
            v = self.ft_b.velocity_world_m_s
            chi = math.atan2(float(v[1]), float(v[0])) if math.hypot(float(v[0]), float(v[1])) > 1.0 \
                else self.cruise.config.course_sp_rad
            left = np.array([-math.sin(chi), math.cos(chi)])
            centre = (np.zeros(2) if pos is None else pos[:2]) + plan.orbit_radius_m * left
            self.cruise.config = replace(self.cruise.config, orbit_center_m=(float(centre[0]), float(centre[1])),
                                         orbit_radius_m=plan.orbit_radius_m)
        return self.cruise.update(t, sensors, dt_s)


class SetpointFlight:
    """The whole-flight followers of :class:`TransitionFlight` on the sequencer node's setpoints.

    For the node graph (``thor-launch flight --sequencer``): the controller node hands over each
    :class:`thor_msgs_py.convert.PhaseSetpoint` (``set_phase_setpoint``); this turns it into the
    sequencer's :class:`FtSetpoint` and calls the same follower per phase (HOVER, FT_A, FT_B and the
    cruise capture, CRUISE, BT_FLARE, BT_SPIN, ABORT) as the headless flight, so both fly one law.
    A ``scenarios.Controller`` (``mode`` = the phase of the newest setpoint).
    """

    def __init__(self, flight: TransitionFlight) -> None:
        self.flight = flight
        self.setpoint: Any = None
        self._converted: tuple[Any, FtSetpoint] | None = None

    @property
    def mode(self) -> str:
        return "HOVER" if self.setpoint is None else str(self.setpoint.phase)

    def set_phase_setpoint(self, sp: Any) -> None:
        self.setpoint = sp

    def _ft_setpoint(self) -> FtSetpoint:
        sp = self.setpoint
        if sp is None:
            return FtSetpoint(FtPhase.HOVER, yaw_rate_rad_s=self.flight.p.control.omega_z_target_rad_s,
                              wing_angle_rad=self.flight.p.actuators.hover_wing_angle_rad)
        if self._converted is not None and self._converted[0] is sp:
            return self._converted[1]
        from thor_transition.attitude import enu_yaw_from_paper_heading
        from thor_transition.sequencer import CruiseCommand, handover_attitude

        def arr(v: Any) -> np.ndarray | None:
            return None if v is None else np.nan_to_num(np.asarray(v, dtype=float))

        cruise = None
        if sp.cruise_heading_rad is not None:
            h = float(sp.cruise_heading_rad)
            enu = float(sp.cruise_heading_enu_rad) if sp.cruise_heading_enu_rad is not None \
                else enu_yaw_from_paper_heading(h)
            cruise = CruiseCommand(h, enu, handover_attitude(h, self.flight.plan.handover_pitch_rad))
        out = FtSetpoint(FtPhase(sp.phase), attitude_wxyz=arr(sp.attitude_wxyz), body_rate_rad_s=arr(sp.body_rate_rad_s),
                         yaw_rate_rad_s=sp.yaw_rate_rad_s, wing_angle_rad=float(sp.wing_angle_rad),
                         altitude_m=sp.altitude_m, cruise=cruise)
        if out.phase == FtPhase.FT_A and sp.altitude_m is not None and self.flight.cruise_altitude_m is None:
            self.flight.cruise_altitude_m = float(sp.altitude_m)  # the FT start altitude: the cruise's
        self._converted = (sp, out)
        return out

    def update(self, t: float, sensors: Any, dt_s: float) -> np.ndarray:
        f = self.flight
        f.ft_b.observe(sensors)
        if f._spin.hover is not None and f._hover.hover is not f._spin.hover:
            f._hover.hover = f._spin.hover
        sp = self._ft_setpoint()
        f.last_setpoint = sp
        return np.asarray(f.followers[sp.phase].update(t, sensors, sp, dt_s), dtype=float)

    @property
    def last_setpoint(self) -> FtSetpoint | None:
        return self.flight.last_setpoint


def build_setpoint_flight(p: VehicleParams, opts: Any, x0: np.ndarray, plan: CruisePlan = CruisePlan()) -> SetpointFlight:
    """A :class:`SetpointFlight` for ``p`` hovering at ``x0[0:3]`` (the controller node's
    ``follow_sequencer`` follower; the factory form ``(params, model_options, x0)``)."""
    flight = build_transition_flight(p, x0, plan=plan, opts=opts)
    return SetpointFlight(flight)


def build_transition_flight(p: VehicleParams, x0: np.ndarray, target_heading_rad: float = math.pi / 2,
                            plan: CruisePlan = CruisePlan(), table: FtTable | None = None,
                            table_path: str | Path | None = None, opts: Any = None,
                            ft_b_config: FtBConfig | None = None,
                            ft_a_table: EffectivenessTable | None = None,
                            ft_b_allocation: SpeedScheduledAllocation | None = None,
                            cruise_table: EffectivenessTable | None = None,
                            cruise_allocation: SpeedScheduledAllocation | None = None,
                            sequencer_config: SequencerConfig | None = None) -> TransitionFlight:
    """The whole-flight controller for the THOR-Mini, hovering at the start position ``x0[0:3]``.

    Parameters
    ----------
    p : VehicleParams (THOR-Mini)
    x0 : (15,) initial state (hand-launched spinning hover); the hover setpoint is its position.
    target_heading_rad : cruise heading, the paper's convention (0 north, clockwise).
    plan : what to fly in cruise.
    table, table_path : FT-b tables (default: the shipped one of ``p``). A missing or stale
        table gives a flight that stays in HOVER (the sequencer refuses the request).
    ft_b_config : gains of the FT-b follower.
    ft_a_table, ft_b_allocation, cruise_table, cruise_allocation : prebuilt parts to share between flights (campaigns).
    sequencer_config : thresholds of the sequencer (its target heading is replaced).
    """
    from thor_dynamics.model import ModelOptions

    opts = ModelOptions() if opts is None else opts
    plan = resolve_plan(p, plan)
    scfg = replace(SequencerConfig() if sequencer_config is None else sequencer_config,
                   target_heading_rad=target_heading_rad, handover_pitch_rad=plan.handover_pitch_rad)
    if table is not None:
        seq = FtSequencer(p, table, scfg)
    else:
        path = default_table_path("mini") if table_path is None else table_path
        seq = FtSequencer.from_table_file(p, path, scfg)
    h = float(x0[2])
    w = float(x0[12]) if float(x0[12]) > 1.0 else p.control.omega_z_target_rad_s
    hover = HoverController(p, default_hover_config(p, (float(x0[0]), float(x0[1]), h)),
                            trim_throttle(p, w, h, opts))
    ft_a = FtAController(p, table=ft_a_table)
    follower = FtBRateFollower(p, ft_b_config, allocation=ft_b_allocation)
    # the cruise law's tables now, not at the hand-over: built there they took one control
    # tick of ~0.1-0.2 s (a late tick in realtime)
    if cruise_table is None:
        cruise_table = cruise_effectiveness_table(p, plan.airspeed_m_s)
    if cruise_allocation is None and plan.gains.scheduled_airspeeds_m_s is not None:
        cruise_allocation = SpeedScheduledAllocation(p, plan.gains.scheduled_airspeeds_m_s, plan.gains.allocation)
    flight = TransitionFlight(p, seq, hover, ft_a, follower, plan, cruise_table, cruise_allocation)
    flight.request_transition()
    return flight
