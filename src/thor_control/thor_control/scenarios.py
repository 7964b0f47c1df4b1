"""Closed-loop scenarios flown by this package's controllers (``CONTROL_SCENARIOS``).

Each is a :class:`thor_dynamics.scenarios.Scenario` whose ``controller`` factory builds one
of the controllers here, so it runs with ``run_scenario(p, CONTROL_SCENARIOS[name], ...)``
(and, once the lead registers them, ``thor-sim run --scenario NAME``).

* ``hover_box`` — the 70 s position hold of Fig. 12: hand-launched spinning at the hover
  height (Spartan: its ground-effect equilibrium at the Table A.1 omega_z; Mini: 1 m with
  the collective), setpoint above the origin, flaps as the electronic swashplate.
* ``hover_box_motor_cyclic`` — the same with the differential-throttle cyclic behind the
  flaps (docs/control.md: what the flaps alone cannot hold).
* ``ft_a`` — THOR-Mini only: 5 s of hover at 2 m, then FT-a (Sec. 3.2).
* ``full_flight`` — THOR-Mini only: hand-launched hover at 10 m for 5 s, the forward
  transition (FT-a, FT-b from the heading at that moment, :mod:`thor_control.flight`) to
  the east, 5 s of straight cruise at 8 m/s, then a 25 m orbit (40 s in all).
* ``full_flight_back`` — THOR-Mini only: ``full_flight`` to the east, 8 s of straight cruise,
  then the planned back transition (BT_FLARE: pitch up to upright; BT_SPIN: wings back to the
  hover angle, spin-up) to the monocopter hover (35 s in all).
* ``cruise_orbit`` — THOR-Mini only, transformed: starts in cruise at 8 m/s and 8 m and
  flies a 25 m orbit (Sec. 3.5: 7.9 m/s average at about 8 m).

A gust is not part of a scenario (a Scenario has no physics); pass
``extra_physics=[("gust", GustModel(np.random.default_rng(seed)))]`` to ``run_scenario``.
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
from scipy.optimize import brentq

from thor_dynamics.model import ModelOptions, derivative_numpy, initial_state
from thor_dynamics.params import VehicleParams
from thor_dynamics.scenarios import Scenario, Setpoints, trim_throttle

from .cruise import CruiseConfig, CruiseController, cruise_initial_state
from .ft_a import FtAController, HoverThenFtA
from .hover import HoverController, default_hover_config, hover_controller_factory

#: FT-a scenario: hover this long (s) before the transition starts (Sec. 3.4.2: "at least 5 s").
FT_A_HOVER_S = 5.0
#: FT-a scenario: hover height (m), high enough to see the altitude lost.
FT_A_HEIGHT_M = 2.0


def ground_effect_hover_height(p: VehicleParams, omega_z_rad_s: float | None = None,
                               options: ModelOptions = ModelOptions()) -> float:
    """Height (m) where the craft at ``omega_z`` (steady, trim throttle) neither climbs nor sinks.

    For a vehicle that cannot hover out of ground effect at that spin rate (the Spartan,
    docs/model.md) this is the equilibrium of Sec. 2.4.2; returns 1.0 m if lift exceeds
    weight everywhere in 0.1-1.0 m.
    """
    w = p.control.omega_z_target_rad_s if omega_z_rad_s is None else omega_z_rad_s
    th = p.actuators.hover_wing_angle_rad

    def climb_acc(h: float) -> float:
        u = trim_throttle(p, w, h, options)
        x = initial_state(p, position=(0.0, 0.0, h), omega_z_rad_s=w)
        return float(derivative_numpy(x, np.array([u, u, 0.0, 0.0, th, th]), p, options)[0][5])

    lo, hi = 0.1, 1.0
    if climb_acc(hi) > 0:
        return hi
    if climb_acc(lo) < 0:
        return lo
    return float(brentq(climb_acc, lo, hi, xtol=1e-4))


def _hover_start(p: VehicleParams) -> np.ndarray:
    h = 1.0 if p.actuators.has_collective_servo else ground_effect_hover_height(p)
    return initial_state(p, position=(0.0, 0.0, h), omega_z_rad_s=p.control.omega_z_target_rad_s)


def _ft_a_start(p: VehicleParams) -> np.ndarray:
    return initial_state(p, position=(0.0, 0.0, FT_A_HEIGHT_M), omega_z_rad_s=p.control.omega_z_target_rad_s)


def _ft_a_controller(p: VehicleParams, opts: ModelOptions, x0: np.ndarray) -> HoverThenFtA:
    h = float(x0[2])
    hover = HoverController(p, default_hover_config(p, (0.0, 0.0, h)),
                            trim_throttle(p, p.control.omega_z_target_rad_s, h, opts))
    return HoverThenFtA(hover, FtAController(p), FT_A_HOVER_S)


#: Cruise orbit: centre (m, ENU) and radius (m); the craft starts at the origin heading north.
CRUISE_ORBIT_CENTER_M = (-25.0, 0.0)
CRUISE_ORBIT_RADIUS_M = 25.0


def _cruise_start(p: VehicleParams) -> np.ndarray:
    return cruise_initial_state(p)


def _cruise_orbit_controller(p: VehicleParams, opts: ModelOptions, x0: np.ndarray) -> CruiseController:
    return CruiseController(p, CruiseConfig(orbit_center_m=CRUISE_ORBIT_CENTER_M, orbit_radius_m=CRUISE_ORBIT_RADIUS_M))


#: Hairpin (Fig. 25, manoeuvre 3): straight north for HAIRPIN_AT_S, then the course reversed.
HAIRPIN_AT_S = 8.0


class HairpinCruise:
    """Cruise north, then a course reversal (a hairpin turn, Fig. 25) at ``turn_at_s``.

    The course step is pi - 0.05 rad, so the turn is to the left (counter-clockwise) every time.
    """

    mode = "CRUISE"

    def __init__(self, p: VehicleParams, turn_at_s: float = HAIRPIN_AT_S) -> None:
        self.cruise = CruiseController(p, CruiseConfig())
        self.course0 = self.cruise.config.course_sp_rad
        self.turn_at_s = turn_at_s
        self.turned = False

    def update(self, t: float, sensors: Any, dt_s: float) -> np.ndarray:
        if not self.turned and t >= self.turn_at_s:
            self.turned = True
            self.cruise.config = replace(self.cruise.config, course_sp_rad=math.remainder(self.course0 + math.pi - 0.05,
                                                                                            2 * math.pi))
        return self.cruise.update(t, sensors, dt_s)


def _hairpin_controller(p: VehicleParams, opts: ModelOptions, x0: np.ndarray) -> HairpinCruise:
    return HairpinCruise(p)


#: Full flight (THOR-Mini): hand-launched hover height (m), cruise heading (paper convention:
#: 0 north, clockwise; pi/2 = east, as Fig. 23), straight cruise before the orbit (s), orbit radius (m).
FULL_FLIGHT_HEIGHT_M = 10.0
#: Initial ENU yaw of the hand launch, rad: FT-a then stops the spin near paper heading 0.6,
#: so FT-b starts about 1 rad from the target (the campaign's failures are at |yaw_init| ~ pi).
FULL_FLIGHT_YAW_RAD = -2.0
FULL_FLIGHT_HEADING_RAD = math.pi / 2
FULL_FLIGHT_ORBIT_AFTER_S = 5.0
FULL_FLIGHT_ORBIT_RADIUS_M = 25.0


def _full_flight_start(p: VehicleParams) -> np.ndarray:
    return initial_state(p, position=(0.0, 0.0, FULL_FLIGHT_HEIGHT_M), yaw_rad=FULL_FLIGHT_YAW_RAD,
                         omega_z_rad_s=p.control.omega_z_target_rad_s)


def _full_flight_controller(p: VehicleParams, opts: ModelOptions, x0: np.ndarray) -> Any:
    if not p.actuators.has_collective_servo:
        raise ValueError(f"scenario full_flight: {p.name} has no collective servo, it cannot transform (use THOR-Mini)")
    from .flight import CruisePlan, build_transition_flight  # imports thor_transition (the sequencer)

    return build_transition_flight(p, x0, FULL_FLIGHT_HEADING_RAD,
                                   CruisePlan(orbit_after_s=FULL_FLIGHT_ORBIT_AFTER_S,
                                              orbit_radius_m=FULL_FLIGHT_ORBIT_RADIUS_M), opts=opts)


#: full_flight_back: straight cruise this long (s) before the planned back transition.
FULL_FLIGHT_BACK_AFTER_S = 8.0


def _full_flight_back_controller(p: VehicleParams, opts: ModelOptions, x0: np.ndarray) -> Any:
    if not p.actuators.has_collective_servo:
        raise ValueError(f"scenario full_flight_back: {p.name} has no collective servo, it cannot transform (use THOR-Mini)")
    from .flight import CruisePlan, build_transition_flight

    return build_transition_flight(p, x0, FULL_FLIGHT_HEADING_RAD,
                                   CruisePlan(back_transition_after_s=FULL_FLIGHT_BACK_AFTER_S), opts=opts)


def _hold(t: float, p: VehicleParams) -> Setpoints:
    return Setpoints(omega_z_rad_s=p.control.omega_z_target_rad_s)


CONTROL_SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("hover_box", "70 s position hold over the origin, flaps as swashplate (Fig. 12)", 70.0, _hold,
                 controller=hover_controller_factory(), initial_state=_hover_start),
        Scenario("hover_box_motor_cyclic", "hover_box with differential-throttle cyclic behind the flaps", 70.0,
                 _hold, controller=hover_controller_factory(motor_cyclic=True), initial_state=_hover_start),
        Scenario("ft_a", "Mini: 5 s hover at 2 m, then FT-a (spin to 0, wings to pi/2, body z up; Sec. 3.2)", 8.0,
                 _hold, controller=_ft_a_controller, initial_state=_ft_a_start),
        Scenario("full_flight", "Mini: 5 s hover at 10 m, FT-a + FT-b from the heading at that moment to east, "
                 "cruise 8 m/s, orbit of 25 m radius after 5 s (Secs. 3.2-3.5)", 40.0, _hold,
                 controller=_full_flight_controller, initial_state=_full_flight_start),
        Scenario("full_flight_back", "Mini: full_flight's hover, FT-a, FT-b and cruise to east, then after 8 s "
                 "of straight cruise the planned back transition (flare to upright, spin-up) to the hover", 35.0,
                 _hold, controller=_full_flight_back_controller, initial_state=_full_flight_start),
        Scenario("cruise_hairpin", "Mini in cruise at 8 m/s: north, then a hairpin turn (Fig. 25, manoeuvre 3)", 30.0,
                 _hold, controller=_hairpin_controller, initial_state=_cruise_start),
        Scenario("cruise_orbit", "Mini in cruise: 8 m/s, 8 m, counter-clockwise orbit of 25 m radius (Sec. 3.5)", 40.0,
                 _hold, controller=_cruise_orbit_controller, initial_state=_cruise_start),
    )
}


def box_extent_m(positions_m: np.ndarray, setpoint_m: tuple[float, float] = (0.0, 0.0)) -> tuple[float, float]:
    """Largest |x - x_sp| and |y - y_sp| (m) of a track (N, >=2): inside a 1.5 m box when both <= 0.75."""
    pos = np.asarray(positions_m, dtype=float)
    if pos.ndim != 2 or pos.shape[0] == 0 or pos.shape[1] < 2:
        raise ValueError(f"positions must be (N, 2 or 3) with N > 0, got {pos.shape}")
    return (float(np.max(np.abs(pos[:, 0] - setpoint_m[0]))), float(np.max(np.abs(pos[:, 1] - setpoint_m[1]))))


def plot_track(positions_m: np.ndarray, png_path: str, title: str = "x-y track", box_m: float = 1.5) -> str:
    """Write the x-y track (as Fig. 12) with the box of side ``box_m`` centred on the origin; returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pos = np.asarray(positions_m, dtype=float)
    fig, ax = plt.subplots(figsize=(5.0, 5.0))
    ax.plot(pos[:, 0], pos[:, 1], lw=0.8, label="track (mocap)")
    ax.plot(pos[:1, 0], pos[:1, 1], "go", label="start")
    h = 0.5 * box_m
    ax.plot([-h, h, h, -h, -h], [-h, -h, h, h, -h], "r--", lw=1.0, label=f"{box_m} m box")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_title(title)
    lim = max(h * 1.2, float(np.max(np.abs(pos[:, :2]))) * 1.1 if pos.size else h)
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.grid(True, lw=0.3)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(png_path, dpi=110)
    plt.close(fig)
    return png_path

