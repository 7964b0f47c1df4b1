"""Simulator core: steps the model, guards the commands, calls extra-physics plug-ins.

Pure Python + NumPy (no rclpy). The simulator node and the headless scenario runner both
wrap :class:`Simulator`.

Extra-physics plug-ins follow ``../shared/INTERFACES.md``: a callable named
``package.module:callable``, called at every physics step as
``force_body, torque_body = model(t, state, command)``; the returned body wrench is added
to the built-in one and held over that step. A plug-in that raises anything (also
``SystemExit``, ``KeyboardInterrupt`` or another ``BaseException``) or returns NaN/inf stops
the run with :class:`ExtraPhysicsError` naming it; a state that becomes non-finite while
plug-ins act is reported with each plug-in's largest wrench; a plug-in that costs more than
:data:`SLOW_PLUGIN_S` a call is reported once with its measured cost
(:meth:`Simulator.plugin_report`).
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from thor_msgs_py.names import ACTUATOR_NAMES

from .imports import import_callable
from .model import IP, IQ, IV, IW, NU, NX, ModelOptions, derivative_numpy, initial_state
from .params import VehicleParams

ExtraPhysics = Callable[[float, Any, Mapping[str, float]], tuple[Sequence[float], Sequence[float]]]
INTEGRATOR_NAMES = ("rk4-mid", "rk4", "rk4-hold")


class ExtraPhysicsError(RuntimeError):
    """An extra-physics plug-in failed; the message names it."""


#: A plug-in whose mean wall time per call exceeds this (the physics step, 1 ms) makes the
#: simulation slower than real time by itself: reported once, with its cost.
SLOW_PLUGIN_S = 1e-3
#: Calls after which a plug-in's cost is first judged, then every this many calls again.
_COST_CHECK_CALLS = (10, 1000)

_log = logging.getLogger(__name__)


@dataclass
class PluginStats:
    """What one plug-in has done in a run: calls, wall time, largest wrench."""

    name: str
    calls: int = 0
    wall_s: float = 0.0
    max_force_n: float = 0.0
    max_force_t_s: float = 0.0
    max_torque_nm: float = 0.0
    max_torque_t_s: float = 0.0
    slow_reported: bool = False

    @property
    def mean_call_s(self) -> float:
        return self.wall_s / self.calls if self.calls else 0.0

    def as_dict(self) -> dict[str, float | int | str]:
        return {"name": self.name, "calls": self.calls, "mean_call_ms": self.mean_call_s * 1e3,
                "wall_s": self.wall_s, "max_force_n": self.max_force_n, "max_torque_nm": self.max_torque_nm}


class SimulationError(RuntimeError):
    """The state became non-finite or the configuration is unusable."""


@dataclass(frozen=True)
class SimConfig:
    """Integration settings.

    ``integrator`` (all RK4 on the rigid body, gravity and contact; they differ in how often
    the propulsion/aerodynamic wrench, the expensive part, is evaluated per step):

    * ``"rk4-mid"`` (default): at the start and the midpoint of each step, linear in time
      between them (2 evaluations; 2x faster than ``rk4``; ~1e-4 m and rad/s from a
      fine-step reference over 3 s of perturbed hover, see test_simulator);
    * ``"rk4"``: at every stage (4 evaluations; ~1e-7 from the reference);
    * ``"rk4-hold"``: once, held over the step (1 evaluation; ~1e-2; for coarse sweeps).

    ``backend``: ``"compiled"`` (generated C) or ``"numpy"`` (the reference implementation
    of the same model code, always full RK4, ~100x slower).
    """

    dt_s: float = 1e-3
    integrator: str = "rk4-mid"
    backend: str = "compiled"

    def __post_init__(self) -> None:
        if not (0 < self.dt_s <= 0.01):
            raise ValueError(f"dt_s must be in (0, 0.01] s, got {self.dt_s}")
        if self.integrator not in INTEGRATOR_NAMES:
            raise ValueError(f"integrator must be one of {INTEGRATOR_NAMES}, got {self.integrator!r}")
        if self.backend not in ("compiled", "numpy"):
            raise ValueError(f"backend must be 'compiled' or 'numpy', got {self.backend!r}")


class StateView:
    """Read-only view of the state for plug-ins (INTERFACES.md attributes)."""

    __slots__ = ("position", "velocity", "quaternion", "angular_velocity", "height", "wing_angles")

    def __init__(self, x: np.ndarray) -> None:
        frozen = np.array(x, dtype=float)
        frozen.flags.writeable = False  # slices of a read-only array are read-only too
        for name, sl in (("position", IP), ("velocity", IV), ("quaternion", IQ), ("angular_velocity", IW),
                         ("wing_angles", slice(13, 15))):
            object.__setattr__(self, name, frozen[sl])
        object.__setattr__(self, "height", float(frozen[2]))

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("the simulator state is read-only for plug-ins")


@dataclass
class CommandGuard:
    """Clamp out-of-range commands and hold the last valid value for NaN/inf ones.

    Counts both per actuator; nothing non-finite ever reaches the state.
    """

    lower: np.ndarray
    upper: np.ndarray
    last: np.ndarray
    clamped: np.ndarray = field(default_factory=lambda: np.zeros(NU, dtype=int))
    rejected: np.ndarray = field(default_factory=lambda: np.zeros(NU, dtype=int))

    def __post_init__(self) -> None:
        self._lo = self.lower.tolist()
        self._hi = self.upper.tolist()

    @classmethod
    def for_vehicle(cls, p: VehicleParams) -> "CommandGuard":
        a = p.actuators
        lo = np.array([0.0, 0.0, -a.flap_limit_rad, -a.flap_limit_rad, a.wing_angle_min_rad, a.wing_angle_min_rad])
        hi = np.array([1.0, 1.0, a.flap_limit_rad, a.flap_limit_rad, a.wing_angle_max_rad, a.wing_angle_max_rad])
        start = np.array([0.0, 0.0, 0.0, 0.0, a.hover_wing_angle_rad, a.hover_wing_angle_rad])
        return cls(lo, hi, start)

    def apply(self, command: Any) -> np.ndarray:
        """The command the actuators actually apply, from an array (6,) or a name mapping."""
        if isinstance(command, Mapping):
            unknown = set(command) - set(ACTUATOR_NAMES)
            if unknown:
                raise ValueError(f"unknown actuator name(s) {sorted(unknown)}; expected {ACTUATOR_NAMES}")
            raw = np.array([float(command.get(n, self.last[i])) for i, n in enumerate(ACTUATOR_NAMES)])
        else:
            raw = np.asarray(command, dtype=float).reshape(-1)
            if raw.shape != (NU,):
                raise ValueError(f"command must have {NU} values ({', '.join(ACTUATOR_NAMES)}), got {raw.shape}")
        # the common case in one cheap pass (NaN fails every comparison)
        if all(lo <= v <= hi for v, lo, hi in zip(raw.tolist(), self._lo, self._hi)):
            self.last = raw.copy()
            return raw.copy()
        bad = ~np.isfinite(raw)
        self.rejected += bad
        value = np.where(bad, self.last, raw)
        clipped = np.clip(value, self.lower, self.upper)
        self.clamped += clipped != value
        self.last = clipped
        return clipped.copy()

    def report(self) -> dict[str, dict[str, int]]:
        return {
            "clamped": {n: int(c) for n, c in zip(ACTUATOR_NAMES, self.clamped) if c},
            "rejected_nonfinite": {n: int(c) for n, c in zip(ACTUATOR_NAMES, self.rejected) if c},
        }


def load_extra_physics(spec: str) -> ExtraPhysics:
    """Import ``package.module:callable``; a clear error names what is wrong."""
    fn: ExtraPhysics = import_callable(spec, "extra physics", ExtraPhysicsError)
    return fn


class Simulator:
    """Fixed-step simulation of one vehicle.

    Parameters
    ----------
    params : VehicleParams
    options : ModelOptions
        Which effects the built-in model has.
    config : SimConfig
    extra_physics : sequence of (name, callable) or import-path strings
    x0 : (15,) initial state; default: at rest on the skids.
    wind_world_m_s : constant wind (ENU), m/s.
    """

    def __init__(self, params: VehicleParams, options: ModelOptions = ModelOptions(),
                 config: SimConfig = SimConfig(), extra_physics: Sequence[Any] = (),
                 x0: np.ndarray | None = None, wind_world_m_s: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        self.params = params
        self.options = options
        self.config = config
        self.plugins: list[tuple[str, ExtraPhysics]] = []
        for item in extra_physics:
            if isinstance(item, str):
                self.plugins.append((item, load_extra_physics(item)))
            else:
                name, fn = item
                self.plugins.append((str(name), fn))
        self.plugin_stats = [PluginStats(name) for name, _fn in self.plugins]
        #: Where a warning goes (one line); the simulator node points it at its logger.
        self.on_warning: Callable[[str], None] = _log.warning
        self.warnings: list[str] = []
        self.wind = np.array(wind_world_m_s, dtype=float)
        self.x = initial_state(params) if x0 is None else np.array(x0, dtype=float)
        if self.x.shape != (NX,) or not np.all(np.isfinite(self.x)):
            raise SimulationError(f"initial state must be {NX} finite values")
        self.step_index = 0
        self.guard = CommandGuard.for_vehicle(params)
        self.applied = self.guard.last.copy()
        self.last_specific_force = np.array([0.0, 0.0, params.environment.gravity_m_s2])
        self._model = None
        if config.backend == "compiled":
            from .compiled import compiled_model

            self._model = compiled_model(params, options)

    @property
    def t(self) -> float:
        """Simulation time, s."""
        return self.step_index * self.config.dt_s

    @property
    def stamp_ns(self) -> int:
        return int(round(self.step_index * self.config.dt_s * 1e9))

    def extra_wrench(self, t: float, x: np.ndarray, command: np.ndarray) -> np.ndarray:
        """Sum of the plug-ins' body wrenches; raises :class:`ExtraPhysicsError` naming a failing one."""
        total = np.zeros(6)
        if not self.plugins:
            return total
        view = StateView(x)
        cmd = {n: float(v) for n, v in zip(ACTUATOR_NAMES, command)}
        for (name, fn), stats in zip(self.plugins, self.plugin_stats):
            t0 = time.perf_counter()
            try:
                f, tq = fn(t, view, dict(cmd))
                w = np.concatenate([np.asarray(f, dtype=float).reshape(3), np.asarray(tq, dtype=float).reshape(3)])
            except BaseException as exc:  # noqa: BLE001 - SystemExit too: the run stops with the plug-in's name
                raise ExtraPhysicsError(f"extra physics {name!r} failed at t = {t:.3f} s: "
                                        f"{type(exc).__name__}: {exc}") from exc
            finally:
                stats.wall_s += time.perf_counter() - t0
                stats.calls += 1
            if not np.all(np.isfinite(w)):
                raise ExtraPhysicsError(f"extra physics {name!r} returned a non-finite wrench at t = {t:.3f} s: {w.tolist()}")
            wl = w.tolist()
            fa, ta = math.hypot(wl[0], wl[1], wl[2]), math.hypot(wl[3], wl[4], wl[5])
            if fa > stats.max_force_n:
                stats.max_force_n, stats.max_force_t_s = fa, t
            if ta > stats.max_torque_nm:
                stats.max_torque_nm, stats.max_torque_t_s = ta, t
            if stats.calls in _COST_CHECK_CALLS or stats.calls % _COST_CHECK_CALLS[1] == 0:
                self._judge_cost(stats)
            total += w
        return total

    def _judge_cost(self, stats: PluginStats) -> None:
        if stats.slow_reported or stats.mean_call_s <= SLOW_PLUGIN_S:
            return
        stats.slow_reported = True
        dt = self.config.dt_s
        msg = (f"extra physics {stats.name!r} takes {stats.mean_call_s * 1e3:.1f} ms a call (mean of "
               f"{stats.calls} calls); it is called every {dt * 1e3:g} ms physics step, so the simulation "
               f"runs at most {dt / stats.mean_call_s:.3g}x real time")
        self.warnings.append(msg)
        self.on_warning(msg)

    def plugin_report(self) -> list[dict[str, float | int | str]]:
        """Per plug-in: calls, mean wall time per call (ms), total wall time, largest force
        (N) and torque (N m) it returned."""
        return [s.as_dict() for s in self.plugin_stats]

    def step(self, command: Any, n_steps: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Advance ``n_steps`` physics steps with ``command`` held.

        Returns the states after each step (n, 15) and the body specific force at the start
        of each step (n, 3).
        """
        u = self.guard.apply(command)
        self.applied = u
        dt = self.config.dt_s
        xs = np.empty((n_steps, NX))
        sfs = np.empty((n_steps, 3))
        if self._model is not None and not self.plugins:
            xs, sfs, rc = self._model.rollout(self.x, u, dt, n=n_steps, wind=self.wind, integrator=self.config.integrator)
            if rc:
                self._fail(rc - 1)
        else:
            for i in range(n_steps):
                e = self.extra_wrench((self.step_index + i) * dt, self.x if i == 0 else xs[i - 1], u)
                x_start = self.x if i == 0 else xs[i - 1]
                if self._model is not None:
                    xi, si, rc = self._model.rollout(x_start, u, dt, n=1, extra=e, wind=self.wind,
                                                     integrator=self.config.integrator)
                    if rc:
                        self._fail(i)
                    xs[i], sfs[i] = xi[0], si[0]
                else:
                    xs[i], sfs[i] = self._numpy_step(x_start, u, e)
                    if not np.all(np.isfinite(xs[i])):
                        self._fail(i)
        self.x = xs[-1].copy()
        self.step_index += n_steps
        self.last_specific_force = sfs[-1].copy()
        return xs, sfs

    def _numpy_step(self, x: np.ndarray, u: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dt = self.config.dt_s
        p, o, w = self.params, self.options, self.wind

        def f(xx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return derivative_numpy(xx, u, p, o, e, w)

        k1, sf = f(x)
        k2, _ = f(x + 0.5 * dt * k1)
        k3, _ = f(x + 0.5 * dt * k2)
        k4, _ = f(x + dt * k3)
        xn = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        xn[IQ] /= np.linalg.norm(xn[IQ])
        return xn, sf

    def _fail(self, i: int) -> None:
        acting = ""
        if self.plugins:
            acting = "; extra physics acting: " + ", ".join(
                f"{st.name!r} (largest force {st.max_force_n:.3g} N at t = {st.max_force_t_s:.3f} s, "
                f"largest torque {st.max_torque_nm:.3g} N m)" for st in self.plugin_stats)
        raise SimulationError(
            f"state became non-finite at t = {(self.step_index + i) * self.config.dt_s:.4f} s "
            f"(last finite state {np.array2string(self.x, precision=3, max_line_width=10**6)}){acting}"
        )


def heading_from_quaternion(q: np.ndarray) -> float:
    """ENU yaw (rad, about +z, 0 = body x along east) of the body x axis projected on the ground."""
    w, x, y, z = q
    return math.atan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))
