"""Vehicle descriptions for any monocopter: one wing or two, one motor or more, with or without
flaps and collective.

The diagnosis needs to know of a vehicle what it is made of (wings, motors, flaps, collective
servos, their actuator names), its mass properties, its sensors' noise and the hover-model
constants of Sec. 2.4 (lumped: wing lift k_wl C_l omega^2, Eq. 23; wing drag torque
k_wd C_d omega^2, Eq. 21; motor thrust K u + c, Eqs. 12-13). :class:`MonocopterDescription`
holds that. Two sources:

* THOR-Spartan and THOR-Mini: built from their parameter files (:func:`from_thor`), so the
  values keep one source of truth (``config/spartan.yaml``, ``config/mini.yaml``);
* other monocopters: a YAML file with ``kind: monocopter`` (schema below), every leaf
  ``{value: ..., source: "..."}`` as in the THOR files, loaded by a strict loader.
  ``config/sam_short.yaml`` (SAM, the one-wing craft of the Monocopter-OCP flight logs) is one.

Schema of a ``kind: monocopter`` file (units in the key names; every leaf value+source)::

    kind: monocopter
    name: SAM-short
    mass_kg, inertia_kg_m2 (3x3), gravity_m_s2, air_density_kg_m3
    spin_direction            +1: spins about +z_body (z up in hover), -1: about -z
    rest_height_m             height of the tracked point at rest on the ground
    hover_spin_rad_s          nominal hover spin rate (magnitude)
    wings: list of {radius_m (centre of lift from the spin axis, signed along body x),
                    pitch_rad, k_wl (N s^2, lift = k_wl omega_z^2, C_l included),
                    k_wd (N m s^2, drag torque = k_wd omega_z^2, C_d included)}
    motors: list of {actuator (name), radius_m (signed along body x), axis_body (unit vector,
                    thrust direction), thrust_gain_n, thrust_offset_n (thrust = gain u + offset,
                    u the normalised command), torque_gain_nm, torque_offset_nm, spin (+1/-1)}
    flaps: list of {actuator, radius_m, k_fl (N s^2 per rad: lift = k_fl delta omega_z^2)}
    collective: list of actuator names (wing-pitch servos), may be empty
    sensors: {position_noise_m, attitude_noise_rad, gyro_noise_rad_s, gyro_bias_sigma_rad_s,
              tracked_point_radius_m (distance of the tracked point from the spin axis)}

A wing at pitch angle above ``handover_start_rad`` of a transition model is not a hover wing;
the generic description has no transition model, and :func:`load_description` says so.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .params import CONFIG_DIR, VEHICLES, ParameterError, ParameterWarning, VehicleParams, load_vehicle
from .yaml_io import ConfigFileError, read_yaml_file

#: Generic descriptions shipped in ``config/`` (name -> file stem).
DESCRIPTIONS = {"sam-short": "sam_short", "sam-long": "sam_long", "sam-ultralight": "sam_ultralight"}


@dataclass(frozen=True)
class Wing:
    """One wing, lumped (Sec. 2.4: lift k_wl C_l omega^2 at the centre of lift, drag torque)."""

    radius_m: float
    pitch_rad: float
    k_wl: float
    k_wd: float


@dataclass(frozen=True)
class Motor:
    actuator: str
    radius_m: float
    axis_body: tuple[float, float, float]
    thrust_gain_n: float
    thrust_offset_n: float
    torque_gain_nm: float
    torque_offset_nm: float
    spin: int


@dataclass(frozen=True)
class Flap:
    actuator: str
    radius_m: float
    k_fl: float


@dataclass(frozen=True)
class Sensors:
    position_noise_m: float
    attitude_noise_rad: float
    gyro_noise_rad_s: float
    gyro_bias_sigma_rad_s: float
    tracked_point_radius_m: float


@dataclass(frozen=True)
class MonocopterDescription:
    """What the diagnosis knows of a vehicle. ``thor`` holds the THOR parameters when the
    vehicle is a THOR (its predictor is then the project's full model)."""

    name: str
    mass_kg: float
    inertia_kg_m2: tuple[tuple[float, ...], ...]
    gravity_m_s2: float
    air_density_kg_m3: float
    spin_direction: int
    rest_height_m: float
    wings: tuple[Wing, ...]
    motors: tuple[Motor, ...]
    flaps: tuple[Flap, ...]
    collective: tuple[str, ...]
    sensors: Sensors
    actuator_names: tuple[str, ...]
    #: Nominal hover spin rate (rad/s, magnitude).
    hover_spin_rad_s: float = 0.0
    source_file: str = ""
    sources: tuple[tuple[str, str], ...] = ()
    thor: VehicleParams | None = field(default=None, compare=False, repr=False)

    @property
    def inertia(self) -> np.ndarray:
        return np.array(self.inertia_kg_m2, dtype=float)

    @property
    def is_thor(self) -> bool:
        return self.thor is not None

    def summary(self) -> str:
        parts = [f"{len(self.wings)} wing{'s' if len(self.wings) != 1 else ''}",
                 f"{len(self.motors)} motor{'s' if len(self.motors) != 1 else ''}"]
        parts.append(f"{len(self.flaps)} flaps" if self.flaps else "no flaps")
        parts.append("collective" if self.collective else "no collective")
        return f"{self.name} ({', '.join(parts)}; actuators {', '.join(self.actuator_names)})"


def from_thor(p: VehicleParams) -> MonocopterDescription:
    """The description of a THOR vehicle, from its parameter file (one source of truth)."""
    g, m, h, a = p.geometry, p.motor, p.hover_aero, p.actuators
    r_lift = 0.5 * (g.wing_root_radius_m + g.wing_tip_radius_m)
    th = a.hover_wing_angle_rad
    wings = tuple(Wing(side * r_lift, th, h.k_wl / 2.0, h.k_wd / 2.0) for side in (-1.0, 1.0))
    motors = []
    for k, (side, name, spin) in enumerate(((-1.0, "motor_port", m.spin_port), (1.0, "motor_starboard", m.spin_starboard))):
        axis = (0.0, side * g.spin_direction * math.cos(th), math.sin(th))
        s = min(max(m.freestream_design_m_s / m.freestream_ref_m_s, 0.0), 1.5)
        motors.append(Motor(name, side * g.motor_radius_m, axis,
                            m.thrust_gain_static_n + (m.thrust_gain_ref_n - m.thrust_gain_static_n) * s,
                            m.thrust_offset_static_n + (m.thrust_offset_ref_n - m.thrust_offset_static_n) * s,
                            m.torque_gain_nm, m.torque_offset_nm, int(spin)))
    flaps = tuple(Flap(name, side * g.flap_radius_m, h.k_fl * h.c_l_delta_flap)
                  for side, name in ((-1.0, "flap_port"), (1.0, "flap_starboard")))
    sn = p.sensors
    return MonocopterDescription(
        name=p.name, mass_kg=p.rigid_body.mass_kg, inertia_kg_m2=p.rigid_body.inertia_kg_m2,
        gravity_m_s2=p.environment.gravity_m_s2, air_density_kg_m3=p.environment.air_density_kg_m3,
        spin_direction=int(g.spin_direction), rest_height_m=g.rest_height_m, wings=wings, motors=tuple(motors),
        flaps=flaps, collective=("wing_port", "wing_starboard") if a.has_collective_servo else (),
        sensors=Sensors(sn.mocap_position_noise_m, sn.mocap_attitude_noise_rad, sn.gyro_noise_rad_s,
                        sn.gyro_bias_sigma_rad_s, 0.0),
        actuator_names=("motor_port", "motor_starboard", "flap_port", "flap_starboard", "wing_port", "wing_starboard"),
        hover_spin_rad_s=p.control.omega_z_target_rad_s, source_file=p.source_file, sources=p.sources, thor=p)


def description_path(name_or_path: str | Path) -> Path | None:
    """The shipped file of a generic description name, a given path, or None (a THOR name)."""
    key = str(name_or_path).lower()
    if key in VEHICLES:
        return None
    if key in DESCRIPTIONS:
        return CONFIG_DIR / f"{DESCRIPTIONS[key]}.yaml"
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml"):
        return p
    raise ParameterError(f"unknown vehicle {str(name_or_path)!r}: expected one of "
                         f"{', '.join(VEHICLES + tuple(DESCRIPTIONS))} or a .yaml file")


def load_description(name_or_path: str | Path | VehicleParams | MonocopterDescription) -> MonocopterDescription:
    """Any vehicle: ``spartan``/``mini`` (or a THOR parameter file), a generic name
    (``sam-short``, ...) or a ``kind: monocopter`` file.

    Raises
    ------
    ParameterError
        One line naming the file and the key that is wrong.
    """
    if isinstance(name_or_path, MonocopterDescription):
        return name_or_path
    if isinstance(name_or_path, VehicleParams):
        return from_thor(name_or_path)
    path = description_path(name_or_path)
    if path is None:
        return from_thor(load_vehicle(str(name_or_path).lower()))
    try:
        raw = read_yaml_file(path, "vehicle file")
    except ConfigFileError as exc:
        raise ParameterError(str(exc)) from None
    if isinstance(raw, dict) and raw.get("kind") == "monocopter":
        return _load_generic(raw, path)
    return from_thor(load_vehicle(path))


# ----------------------------------------------------------------------------- strict loader

class _Reader:
    def __init__(self, path: Path) -> None:
        self.path = path
        self.sources: list[tuple[str, str]] = []

    def fail(self, key: str, why: str) -> ParameterError:
        return ParameterError(f"{self.path}: key '{key}': {why}")

    def keys(self, d: Any, expected: set[str], where: str) -> dict:
        if not isinstance(d, dict):
            raise self.fail(where, "must be a mapping")
        unknown = sorted(set(d) - expected)
        missing = sorted(expected - set(d))
        prefix = f"{where}." if where else ""
        if unknown:
            raise ParameterError(f"{self.path}: unknown key '{prefix}{unknown[0]}' (allowed: {', '.join(sorted(expected))})")
        if missing:
            raise ParameterError(f"{self.path}: missing key '{prefix}{missing[0]}'")
        return d

    def leaf(self, d: dict, key: str, where: str) -> Any:
        full = f"{where}.{key}" if where else key
        v = d[key]
        if not isinstance(v, dict) or set(v) != {"value", "source"}:
            raise self.fail(full, f"must be a mapping with exactly 'value' and 'source', got {v!r}")
        if not isinstance(v["source"], str) or not v["source"].strip():
            raise self.fail(full, "has no source text")
        self.sources.append((full, v["source"]))
        return v["value"]

    def number(self, d: dict, key: str, where: str, positive: bool = False, non_negative: bool = False) -> float:
        v = self.leaf(d, key, where)
        full = f"{where}.{key}" if where else key
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
            raise self.fail(full, f"{v!r}: expected a finite number")
        if positive and not v > 0:
            raise self.fail(full, f"{v!r}: must be > 0")
        if non_negative and not v >= 0:
            raise self.fail(full, f"{v!r}: must be >= 0")
        return float(v)

    def sign(self, d: dict, key: str, where: str) -> int:
        v = self.leaf(d, key, where)
        if v not in (-1, 1) or isinstance(v, bool):
            raise self.fail(f"{where}.{key}" if where else key, f"{v!r}: must be +1 or -1")
        return int(v)

    def text(self, d: dict, key: str, where: str) -> str:
        v = self.leaf(d, key, where)
        if not isinstance(v, str) or not v:
            raise self.fail(f"{where}.{key}", f"{v!r}: expected a name")
        return v

    def vector(self, d: dict, key: str, where: str, n: int) -> tuple[float, ...]:
        v = self.leaf(d, key, where)
        full = f"{where}.{key}"
        if not isinstance(v, list) or len(v) != n or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(float(x)) for x in v):
            raise self.fail(full, f"{v!r}: expected {n} finite numbers")
        return tuple(float(x) for x in v)


def _load_generic(raw: dict, path: Path) -> MonocopterDescription:
    r = _Reader(path)
    top = {"kind", "name", "mass_kg", "inertia_kg_m2", "gravity_m_s2", "air_density_kg_m3", "spin_direction",
           "rest_height_m", "hover_spin_rad_s", "wings", "motors", "flaps", "collective", "sensors"}
    r.keys(raw, top, "")
    name = raw["name"]
    if not isinstance(name, str) or not name:
        raise r.fail("name", f"{name!r}: expected a string")
    mass = r.number(raw, "mass_kg", "", positive=True)
    inertia_v = r.leaf(raw, "inertia_kg_m2", "")
    try:
        inertia = np.array(inertia_v, dtype=float)
    except (TypeError, ValueError):
        raise r.fail("inertia_kg_m2", f"{inertia_v!r}: expected a 3x3 matrix") from None
    if inertia.shape != (3, 3) or not np.all(np.isfinite(inertia)):
        raise r.fail("inertia_kg_m2", "expected a 3x3 matrix of finite numbers")
    if not np.allclose(inertia, inertia.T, atol=1e-12) or np.linalg.eigvalsh(inertia).min() <= 0:
        raise r.fail("inertia_kg_m2", "must be symmetric positive definite")
    gravity = r.number(raw, "gravity_m_s2", "", positive=True)
    rho = r.number(raw, "air_density_kg_m3", "", positive=True)
    spin = r.sign(raw, "spin_direction", "")
    rest = r.number(raw, "rest_height_m", "", non_negative=True)
    spin_rate = r.number(raw, "hover_spin_rad_s", "", positive=True)

    def items(key: str) -> list:
        v = raw[key]
        if not isinstance(v, list):
            raise r.fail(key, f"{v!r}: expected a list")
        return v

    wings = []
    for i, w in enumerate(items("wings")):
        where = f"wings[{i}]"
        r.keys(w, {"radius_m", "pitch_rad", "k_wl", "k_wd"}, where)
        wings.append(Wing(r.number(w, "radius_m", where), r.number(w, "pitch_rad", where),
                          r.number(w, "k_wl", where, positive=True), r.number(w, "k_wd", where, positive=True)))
    if not wings:
        raise r.fail("wings", "a monocopter needs at least one wing")
    motors = []
    for i, m in enumerate(items("motors")):
        where = f"motors[{i}]"
        r.keys(m, {"actuator", "radius_m", "axis_body", "thrust_gain_n", "thrust_offset_n", "torque_gain_nm",
                   "torque_offset_nm", "spin"}, where)
        axis = np.array(r.vector(m, "axis_body", where, 3))
        if not 0.99 < float(np.linalg.norm(axis)) < 1.01:
            raise r.fail(f"{where}.axis_body", f"{axis.tolist()}: must be a unit vector")
        motors.append(Motor(r.text(m, "actuator", where), r.number(m, "radius_m", where), tuple(axis.tolist()),
                            r.number(m, "thrust_gain_n", where, positive=True), r.number(m, "thrust_offset_n", where),
                            r.number(m, "torque_gain_nm", where, non_negative=True),
                            r.number(m, "torque_offset_nm", where), r.sign(m, "spin", where)))
    if not motors:
        raise r.fail("motors", "a powered monocopter needs at least one motor")
    flaps = []
    for i, f in enumerate(items("flaps")):
        where = f"flaps[{i}]"
        r.keys(f, {"actuator", "radius_m", "k_fl"}, where)
        flaps.append(Flap(r.text(f, "actuator", where), r.number(f, "radius_m", where),
                          r.number(f, "k_fl", where, non_negative=True)))
    coll = raw["collective"]
    if not isinstance(coll, list) or not all(isinstance(c, str) and c for c in coll):
        raise r.fail("collective", f"{coll!r}: expected a list of actuator names (may be empty)")
    s = r.keys(raw["sensors"], {"position_noise_m", "attitude_noise_rad", "gyro_noise_rad_s", "gyro_bias_sigma_rad_s",
                                "tracked_point_radius_m"}, "sensors")
    sensors = Sensors(*(r.number(s, k, "sensors", non_negative=True) for k in
                        ("position_noise_m", "attitude_noise_rad", "gyro_noise_rad_s", "gyro_bias_sigma_rad_s",
                         "tracked_point_radius_m")))
    names = [m.actuator for m in motors] + [f.actuator for f in flaps] + list(coll)
    if len(set(names)) != len(names):
        raise r.fail("motors", f"actuator names must be unique, got {names}")
    for w in wings:
        if w.pitch_rad > 0.45:
            warnings.warn(f"{path}: a wing pitch of {w.pitch_rad:.3f} rad lies above the 0.45 rad at which THOR's "
                          "model hands over to its transition model; the generic lumped hover model used for this "
                          "vehicle has no such hand-over (the lift is k_wl omega^2 at any pitch)", ParameterWarning,
                          stacklevel=3)
    return MonocopterDescription(name=name, mass_kg=mass, inertia_kg_m2=tuple(tuple(float(x) for x in row) for row in inertia),
                                 gravity_m_s2=gravity, air_density_kg_m3=rho, spin_direction=spin, rest_height_m=rest,
                                 wings=tuple(wings), motors=tuple(motors), flaps=tuple(flaps), collective=tuple(coll),
                                 sensors=sensors, actuator_names=tuple(names), hover_spin_rad_s=spin_rate, source_file=str(path),
                                 sources=tuple(r.sources))
