"""Headless scenarios reproducing the paper's experiments, recorded in the INTERFACES.md format.

No ROS graph is needed: the simulator core, the sensor models and the yaw-rate PI of
Eq. (22) (:mod:`thor_dynamics.omega_lock`) run in one loop, and the recording is written with
``thor_msgs_py.recording``. The controller sees only the simulated sensors (the gyro),
never the true state.

**Registry.** :func:`all_scenarios` is these plus the scenarios that higher packages
register: through an ``importlib.metadata`` entry point of the group
:data:`SCENARIO_ENTRY_POINT_GROUP` (``thor.scenarios``; thor_control declares its
``CONTROL_SCENARIOS`` there in its setup.py), or at run time with
:func:`register_scenarios`. This package never imports the packages above it (a test
blocks ``thor_control`` and imports every module here).

Scenarios (``--scenario``):

* ``hover`` — spin up on the skids to the table's omega_z target and lift off into the
  ground-effect equilibrium (Sec. 2.4.2).
* ``drag_test`` — omega_z target steps 28 -> 33 rad/s (the drag test, Fig. 10).
* ``lift_test`` — omega_z steps near the ground, hand-launched at 0.5 m (Fig. 11).
* ``ground_lift_test`` — a lift test from the ground: spin up on the skids, omega_z steps
  that lift off, hold, land and lift off again, so that the craft flies through z < R/2
  where Eq. (25) as printed applies c_ge (the diagnosis can fit c_ge only there). It
  lifts off only if the lift on the skids exceeds the weight: with the Cheeseman-Bennett
  form, or with the printed form and c_ge >~ 1.2 (on THOR-Spartan); with the table's
  c_ge = 0.15 the lift on the skids is 15 % of the free lift and the craft stays down.
* ``flap_collective`` — omega_z steps, then both flaps used as collective (Fig. 13).
* ``open_loop`` — constant throttle from the ground, no controller (omega_z settles where
  the drive torque equals the drag torque of Eq. 21).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Protocol

import numpy as np
from scipy.optimize import brentq

from thor_msgs_py import names
from thor_msgs_py.recording import RecordingWriter
from thor_msgs_py.samples import ActuatorSample, ImuSample, MagSample, ModeSample, PoseSample

from .model import ModelOptions, derivative_numpy, initial_state
from .omega_lock import YawRateGains, YawRatePI
from .params import VehicleParams
from .sensors import SampleClock, SensorSuite
from .simulator import SimConfig, Simulator


@dataclass(frozen=True)
class Setpoints:
    """What a scenario asks for at one instant."""

    omega_z_rad_s: float | None = None
    #: Open-loop throttle (both motors) instead of the omega_z PI.
    throttle: float | None = None
    flap_collective_rad: float = 0.0


@dataclass
class SensorSnapshot:
    """The latest sample of each sensor (None before the first): what a controller may use."""

    imu: ImuSample | None = None
    mag: MagSample | None = None
    pose: PoseSample | None = None


class Controller(Protocol):
    """What :func:`run_scenario` closes the loop with (a pure object, no ROS)."""

    @property
    def mode(self) -> str:
        """Flight mode for ``/thor/mode`` (names.FLIGHT_MODES); an attribute or a property."""
        ...

    def update(self, t: float, sensors: SensorSnapshot, dt_s: float) -> np.ndarray:
        """Command (6, ACTUATOR_NAMES order) for the next control period."""
        ...


class OmegaLockController:
    """The paper's Sec. 2.4 test flights: Eq. (22) PI on both motors, scheduled setpoints.

    Flaps follow the schedule's collective; the wings stay at the hover angle.
    """

    mode = "HOVER"

    def __init__(self, p: VehicleParams, schedule: Callable[[float, VehicleParams], Setpoints],
                 integral_output: float = 0.0) -> None:
        self.p = p
        self.schedule = schedule
        self.pi = YawRatePI(YawRateGains(p.control.yaw_rate_kp, p.control.yaw_rate_ki))
        self.pi.reset(integral_output)
        self.wing = p.actuators.hover_wing_angle_rad

    def update(self, t: float, sensors: SensorSnapshot, dt_s: float) -> np.ndarray:
        sp = self.schedule(t, self.p)
        if sp.throttle is not None:
            thr = sp.throttle
        elif sensors.imu is None:
            thr = self.pi.status.output
        else:
            target = self.p.control.omega_z_target_rad_s if sp.omega_z_rad_s is None else sp.omega_z_rad_s
            thr = self.pi.update(sensors.imu.gyro_rad_s[2], target, dt_s)
        f = sp.flap_collective_rad
        return np.array([thr, thr, f, f, self.wing, self.wing])


ControllerFactory = Callable[[VehicleParams, ModelOptions, np.ndarray], Controller]


@dataclass(frozen=True)
class Scenario:
    """A named experiment: duration, start, and the controller that flies it.

    ``controller`` builds the controller from (params, model options, initial state); the
    default is :class:`OmegaLockController` on ``schedule``.
    """

    name: str
    description: str
    duration_s: float
    schedule: Callable[[float, VehicleParams], Setpoints]
    hand_launch_height_m: float | None = None
    controller: ControllerFactory | None = None
    initial_state: Callable[[VehicleParams], np.ndarray] | None = None


def _steps(t: float, values: list[float], period_s: float) -> float:
    return values[min(int(t // period_s), len(values) - 1)]


def _hover(t: float, p: VehicleParams) -> Setpoints:
    return Setpoints(omega_z_rad_s=p.control.omega_z_target_rad_s)


def _drag_test(t: float, p: VehicleParams) -> Setpoints:
    return Setpoints(omega_z_rad_s=_steps(t, [28.0, 29.0, 30.0, 31.0, 32.0, 33.0, 30.0], 6.0))


def _lift_test(t: float, p: VehicleParams) -> Setpoints:
    return Setpoints(omega_z_rad_s=_steps(t, [30.0, 31.0, 29.0, 32.0, 30.5, 33.0, 29.5, 31.0], 5.0))


#: omega_z targets (rad/s) of ``ground_lift_test``, 5 s each. Sized on THOR-Spartan with the
#: printed Eq. (25) and c_ge = 1.3 (docs/diagnosis.md): 23-24 rad/s keeps it on its skids
#: (lift ~0.6 of the weight there) and lands it from a hover (~0.9 at the cap of 2 just
#: above R/2), 31-32 rad/s lifts it off (~1.07) into a hover at ~0.45-0.7 m, 28-29.5 rad/s
#: holds a lower hover.
GROUND_LIFT_STEPS = [24.0, 31.0, 28.0, 23.0, 31.5, 29.0, 23.0, 32.0, 29.5]
#: Step period (s). Not a multiple of 4 s: the diagnosis holds out alternate 2 s blocks, and
#: with 4 s steps every lift-off and landing (the only flight below R/2) began in a train block.
GROUND_LIFT_STEP_S = 5.0


def _ground_lift_test(t: float, p: VehicleParams) -> Setpoints:
    return Setpoints(omega_z_rad_s=_steps(t, GROUND_LIFT_STEPS, GROUND_LIFT_STEP_S))


def _flap_collective(t: float, p: VehicleParams) -> Setpoints:
    if t < 25.0:
        return Setpoints(omega_z_rad_s=_steps(t, [30.0, 31.0, 32.0, 31.0, 30.0], 5.0))
    flap = _steps(t - 25.0, [0.0, 0.15, -0.15, 0.3, -0.3, 0.1, -0.1, 0.0], 6.25)
    return Setpoints(omega_z_rad_s=p.control.omega_z_target_rad_s, flap_collective_rad=flap)


def _open_loop(t: float, p: VehicleParams) -> Setpoints:
    return Setpoints(throttle=0.45)


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("hover", "spin up on the skids and hover at the omega_z target", 20.0, _hover),
        Scenario("drag_test", "omega_z steps 28 -> 33 rad/s (Fig. 10)", 42.0, _drag_test),
        Scenario("lift_test", "omega_z steps near the ground (Fig. 11)", 40.0, _lift_test, hand_launch_height_m=0.5),
        Scenario("ground_lift_test", "spin up on the skids, omega_z steps that lift off, land and lift off again",
                 GROUND_LIFT_STEP_S * len(GROUND_LIFT_STEPS), _ground_lift_test),
        Scenario("flap_collective", "flaps as collective after omega_z steps (Fig. 13)", 75.0, _flap_collective),
        Scenario("open_loop", "constant throttle 0.45 from the ground, no controller", 15.0, _open_loop),
    )
}


#: Entry-point group of the scenario registry: each entry point names a mapping
#: ``{name: Scenario}`` (or a callable returning one), e.g. in a setup.py
#: ``entry_points={"thor.scenarios": ["thor_control = thor_control.scenarios:CONTROL_SCENARIOS"]}``.
SCENARIO_ENTRY_POINT_GROUP = "thor.scenarios"

_REGISTERED: dict[str, Scenario] = {}
#: Entry points that did not load at the last :func:`all_scenarios` call: "name (value): why".
PLUGIN_ERRORS: list[str] = []


def register_scenarios(scenarios: "dict[str, Scenario]") -> None:
    """Add scenarios to the registry at run time (a package above this one, a test).

    Raises
    ------
    ValueError
        A key that is not its scenario's name, or a value that is not a :class:`Scenario`.
    """
    for name, sc in scenarios.items():
        if not isinstance(sc, Scenario) or sc.name != name:
            raise ValueError(f"register_scenarios: {name!r} must map to a Scenario of that name, got {sc!r}")
    _REGISTERED.update(scenarios)


def _entry_point_scenarios() -> dict[str, Scenario]:
    from importlib.metadata import entry_points

    found: dict[str, Scenario] = {}
    PLUGIN_ERRORS.clear()
    for ep in sorted(entry_points(group=SCENARIO_ENTRY_POINT_GROUP), key=lambda e: e.name):
        try:
            obj = ep.load()
            table = obj() if callable(obj) else obj
            items = dict(table)
            if not all(isinstance(v, Scenario) for v in items.values()):
                raise TypeError("not a mapping of name -> Scenario")
        except Exception as exc:  # noqa: BLE001 - a broken plug-in is reported, the others still load
            PLUGIN_ERRORS.append(f"{ep.name} ({ep.value}): {type(exc).__name__}: {exc}")
            continue
        found.update(items)
    return found


def all_scenarios() -> dict[str, Scenario]:
    """These scenarios, then the registered ones (entry points, :func:`register_scenarios`).

    A name registered twice keeps the later one (entry points in name order, then run-time
    registrations); an entry point that does not load is left out and named in
    :data:`PLUGIN_ERRORS`.
    """
    merged = dict(SCENARIOS)
    merged.update(_entry_point_scenarios())
    merged.update(_REGISTERED)
    return merged


def find_scenario(name: str) -> Scenario:
    """The scenario ``name`` of :func:`all_scenarios`.

    Raises
    ------
    ValueError
        Naming the scenario, the known ones and any plug-in that did not load.
    """
    known = all_scenarios()
    if name in known:
        return known[name]
    why = f" (not loaded: {'; '.join(PLUGIN_ERRORS)})" if PLUGIN_ERRORS else ""
    raise ValueError(f"unknown scenario {name!r}; known: {', '.join(known)}{why}")


def trim_throttle(p: VehicleParams, omega_z_rad_s: float, height_m: float, opts: ModelOptions = ModelOptions()) -> float:
    """Throttle (both motors) at which omega_z is steady at ``height_m`` (no vertical motion)."""
    x = initial_state(p, position=(0.0, 0.0, height_m), omega_z_rad_s=omega_z_rad_s)
    th = p.actuators.hover_wing_angle_rad

    def wdot(u: float) -> float:
        return float(derivative_numpy(x, np.array([u, u, 0.0, 0.0, th, th]), p, opts)[0][12])

    if wdot(1.0) < 0:
        return 1.0
    if wdot(0.0) > 0:
        return 0.0
    return float(brentq(wdot, 0.0, 1.0, xtol=1e-6))


@dataclass
class RunSummary:
    scenario: str
    vehicle: str
    seed: int
    duration_s: float
    messages: dict[str, int]
    wall_time_s: float
    final_state: list[float]
    max_height_m: float
    mean_omega_z_last_5s: float
    command_report: dict = field(default_factory=dict)
    error: str | None = None
    out: str = ""


def run_scenario(p: VehicleParams, scenario: str | Scenario, seed: int, out: str | Path,
                 duration_s: float | None = None, options: ModelOptions = ModelOptions(),
                 sim_config: SimConfig = SimConfig(), extra_physics: tuple = (), control_rate_hz: float = 250.0,
                 sensor_noise: bool = True, ground_truth_rate_hz: float = 250.0,
                 controller: Controller | None = None, sensor_biases: bool | None = None,
                 launch_velocity_m_s: Any = (0.0, 0.0, 0.0)) -> RunSummary:
    """Run ``scenario`` and record it to ``out``; returns a summary (``error`` set if it stopped early).

    ``launch_velocity_m_s``: a hand-launched scenario's velocity at release (world, m/s; a
    throw that is not straight up); other scenarios start as their state says.

    ``controller`` overrides the scenario's own. The controller sees only the latest sensor
    samples (:class:`SensorSnapshot`), never the true state; the actuators topic records
    its command as sent, before the simulator's command guard.

    The recording is closed in every case, so whatever was recorded before an error stays
    readable.
    """
    if isinstance(scenario, str):
        sc = find_scenario(scenario)
    else:
        sc = scenario
    duration = sc.duration_s if duration_s is None else float(duration_s)
    if not duration > 0:
        raise ValueError(f"duration must be > 0 s, got {duration}")
    rng = np.random.default_rng(seed)
    dt = sim_config.dt_s
    steps_per_tick = max(1, int(round(1.0 / (control_rate_hz * dt))))
    x0 = initial_state(p) if sc.initial_state is None else np.asarray(sc.initial_state(p), dtype=float)
    preload = 0.0
    if sc.hand_launch_height_m is not None:
        w0 = sc.schedule(0.0, p).omega_z_rad_s or p.control.omega_z_target_rad_s
        x0 = initial_state(p, position=(0.0, 0.0, sc.hand_launch_height_m), omega_z_rad_s=w0,
                           velocity=tuple(float(v) for v in launch_velocity_m_s))
        preload = trim_throttle(p, w0, sc.hand_launch_height_m, options)
    if controller is None:
        controller = (sc.controller(p, options, x0) if sc.controller is not None
                      else OmegaLockController(p, sc.schedule, preload))
    sim = Simulator(p, options, sim_config, extra_physics, x0=x0)
    sensors = SensorSuite(p, rng, noise=sensor_noise, biases=sensor_biases)
    clocks = {
        "imu": SampleClock(p.sensors.imu_rate_hz, dt),
        "mag": SampleClock(p.sensors.mag_rate_hz, dt),
        "mocap": SampleClock(p.sensors.mocap_rate_hz, dt),
        "gt": SampleClock(ground_truth_rate_hz, dt),
    }
    n_ticks = int(math.ceil(duration / (steps_per_tick * dt)))
    wall0 = time.perf_counter()
    error = None
    max_h = float(x0[2])
    omega_hist: list[tuple[float, float]] = []
    snapshot = SensorSnapshot()
    writer = RecordingWriter(out)
    try:
        mode = controller.mode
        writer.write(names.TOPIC_MODE, ModeSample(0, mode))
        for _tick in range(n_ticks):
            cmd = np.asarray(controller.update(sim.t, snapshot, steps_per_tick * dt), dtype=float)
            if controller.mode != mode:
                mode = controller.mode
                writer.write(names.TOPIC_MODE, ModeSample(sim.stamp_ns, mode))
            writer.write(names.TOPIC_ACTUATORS, ActuatorSample(sim.stamp_ns, tuple(float(c) for c in cmd)))
            i0 = sim.step_index
            x_before = sim.x
            xs, sfs = sim.step(cmd, steps_per_tick)
            # sensors sample on the physics grid at the start of each step, where the
            # specific force of that step's first stage is exact
            for k in range(steps_per_tick):
                idx = i0 + k
                stamp = int(round(idx * dt * 1e9))
                x = x_before if k == 0 else xs[k - 1]
                if clocks["imu"].due(idx):
                    snapshot.imu = sensors.imu(stamp, x, sfs[k])
                    writer.write(names.TOPIC_IMU, snapshot.imu)
                if clocks["mag"].due(idx):
                    snapshot.mag = sensors.mag(stamp, x)
                    writer.write(names.TOPIC_MAG, snapshot.mag)
                if clocks["mocap"].due(idx):
                    snapshot.pose = sensors.mocap(stamp, x)
                    writer.write(names.TOPIC_MOCAP_POSE, snapshot.pose)
                if clocks["gt"].due(idx):
                    writer.write(names.TOPIC_GROUND_TRUTH, sensors.ground_truth(stamp, x))
            max_h = max(max_h, float(np.max(xs[:, 2])))
            omega_hist.append((sim.t, float(sim.x[12])))
    except Exception as exc:  # noqa: BLE001 - reported in the summary; the recording is kept
        error = f"{type(exc).__name__}: {exc}"
    finally:
        writer.close()
    tail = [w for (tt, w) in omega_hist if tt >= sim.t - 5.0]
    return RunSummary(
        scenario=sc.name, vehicle=p.name, seed=seed, duration_s=sim.t,
        messages=_counts(writer), wall_time_s=time.perf_counter() - wall0,
        final_state=[float(v) for v in sim.x], max_height_m=max_h,
        mean_omega_z_last_5s=float(np.mean(tail)) if tail else float("nan"),
        command_report=sim.guard.report(), error=error, out=str(out),
    )


def _counts(writer: RecordingWriter) -> dict[str, int]:
    counts = getattr(writer, "topic_counts", None)
    if callable(counts):
        return dict(counts())
    if isinstance(counts, dict):
        return dict(counts)
    return {"total": int(writer.message_count)}
