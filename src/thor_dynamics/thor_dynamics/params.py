"""Vehicle parameters: frozen dataclasses and a strict YAML loader.

Each prototype (THOR-Spartan, THOR-Mini) is one YAML file in ``config/``. Every leaf is a
mapping ``{value: ..., source: "..."}``: the source is the paper's table or equation, or
``"assumed: <reason>"``. The loader refuses unknown keys, missing keys, missing sources,
wrong types and physically impossible values, naming the key, the value and the file.

Validation lives in :func:`validate_vehicle`, not in ``__post_init__``, so that the same
dataclasses can carry CasADi symbols (``dataclasses.replace(p, k_wl=sym)``) when the
symbolic model is built for gradient-based fitting.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import warnings
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, get_type_hints

import numpy as np

from .yaml_io import ConfigFileError, read_yaml_file

CONFIG_DIR = Path(__file__).resolve().parent / "config"
VEHICLES = ("spartan", "mini")


class ParameterError(ValueError):
    """A parameter file is malformed or holds an impossible value."""


class ParameterWarning(UserWarning):
    """A parameter file is valid but one of its values has a consequence worth saying."""


@dataclass(frozen=True)
class RigidBodyParams:
    """Mass properties (Eqs. 2-4)."""

    mass_kg: float
    #: Inertia tensor about the CoM in the body frame, kg m^2, row-major 3x3.
    inertia_kg_m2: tuple[tuple[float, float, float], ...]


@dataclass(frozen=True)
class GeometryParams:
    """Layout of wings, motors and flaps in the body frame (x to starboard)."""

    #: +1: the craft spins about +z_body (counter-clockwise seen from above), -1: mirrored.
    spin_direction: int
    wing_root_radius_m: float
    #: R in Eq. (25): radius of the wing tip from the spin axis.
    wing_tip_radius_m: float
    #: Physical chord of the wing (used by the transition model, Eqs. 33-35).
    wing_chord_m: float
    motor_radius_m: float
    flap_radius_m: float
    propeller_diameter_m: float
    #: Blade elements per wing for Eqs. (18)-(21) (the paper asks for at least 40).
    n_blade_elements: int
    #: CoM height above ground when the craft rests on its landing gear.
    rest_height_m: float


@dataclass(frozen=True)
class MotorParams:
    """Propulsion (Eqs. 12-17). Command u is normalised throttle 0..1."""

    #: K_mf, c_mf of Eq. (12) measured without freestream.
    thrust_gain_static_n: float
    thrust_offset_static_n: float
    #: K_mf, c_mf of Eq. (12) at the reference freestream (Fig. 6 curves).
    thrust_gain_ref_n: float
    thrust_offset_ref_n: float
    freestream_ref_m_s: float
    #: Freestream used when the freestream effect is switched off (the paper's choice of curve).
    freestream_design_m_s: float
    #: K_mtau, c_mtau of Eq. (14).
    torque_gain_nm: float
    torque_offset_nm: float
    #: Propeller speed (rev/s) linear in command (Fig. 6, RPS panel).
    rps_gain: float
    rps_offset: float
    #: I_m of Eq. (17): rotor + propeller inertia about the motor axis.
    rotor_inertia_kg_m2: float
    #: Spin sense of each propeller about its thrust axis (+1/-1), Table 1.
    spin_port: int
    spin_starboard: int


@dataclass(frozen=True)
class HoverAeroParams:
    """Monocopter aerodynamics of Section 2.4 (Eqs. 21, 23-27)."""

    k_wd: float
    k_wl: float
    c_ge: float
    k_dd: float
    k_fl: float
    k_fd: float
    #: C_l_delta, C_d_delta of Eqs. (26)-(27), per rad.
    c_l_delta_flap: float
    c_d_delta_flap: float
    #: Numerical guard on the ground-effect ratio T/T_inf (both forms are singular).
    ground_effect_ratio_max: float


@dataclass(frozen=True)
class SectionParams:
    """Thin symmetric section data over 0 <= alpha <= pi/2 (Eqs. 36-38).

    Pre-stall thin-aerofoil lines blended into flat-plate post-stall values by a sigmoid.
    """

    cl_alpha_per_rad: float
    alpha_stall_rad: float
    #: n of the stall blend sin^(2n)/(sin^(2n) + sin(alpha_stall)^(2n)).
    stall_blend_order: int
    cd0: float
    cd_alpha2: float
    cd90: float
    cm_post_stall: float
    #: First-order flap derivatives c_l_delta, c_d_delta, c_m_delta of Eqs. (36)-(38).
    cl_delta: float
    cd_delta: float
    cm_delta: float


@dataclass(frozen=True)
class ActuatorParams:
    """Servo limits and dynamics."""

    has_collective_servo: bool
    hover_wing_angle_rad: float
    cruise_wing_angle_rad: float
    wing_angle_min_rad: float
    wing_angle_max_rad: float
    wing_rate_limit_rad_s: float
    wing_time_constant_s: float
    flap_limit_rad: float


@dataclass(frozen=True)
class TransitionAeroParams:
    """Section 3.1 model and its hand-over from the hover model."""

    #: Below this wing angle only the hover model acts ...
    handover_start_rad: float
    #: ... above this one only the transition model; smoothstep in between.
    handover_end_rad: float


@dataclass(frozen=True)
class ControlParams:
    """Gains of Tables A.1/A.2."""

    omega_z_target_rad_s: float
    yaw_rate_kp: float
    yaw_rate_ki: float
    collective_kp: float
    cyclic_kp: float


@dataclass(frozen=True)
class EnvironmentParams:
    air_density_kg_m3: float
    gravity_m_s2: float
    #: Earth field in the world frame (ENU), T.
    magnetic_field_world_t: tuple[float, float, float]


@dataclass(frozen=True)
class ContactParams:
    """Penalty ground contact (spring-damper under the landing gear, Coulomb-like friction)."""

    stiffness_n_m: float
    damping_n_s_m: float
    friction_coefficient: float
    spin_friction_radius_m: float
    tilt_stiffness_nm_rad: float


@dataclass(frozen=True)
class SensorParams:
    gyro_noise_rad_s: float
    gyro_bias_sigma_rad_s: float
    accel_noise_m_s2: float
    accel_bias_sigma_m_s2: float
    mag_noise_t: float
    mocap_position_noise_m: float
    mocap_attitude_noise_rad: float
    imu_rate_hz: float
    mag_rate_hz: float
    mocap_rate_hz: float


@dataclass(frozen=True)
class VehicleParams:
    name: str
    rigid_body: RigidBodyParams
    geometry: GeometryParams
    motor: MotorParams
    hover_aero: HoverAeroParams
    section: SectionParams
    actuators: ActuatorParams
    transition_aero: TransitionAeroParams
    control: ControlParams
    environment: EnvironmentParams
    contact: ContactParams
    sensors: SensorParams
    #: File the values came from and the source text of every leaf (``group.key`` -> text).
    source_file: str = ""
    sources: tuple[tuple[str, str], ...] = ()

    @property
    def inertia(self) -> np.ndarray:
        """Inertia tensor as a (3, 3) array, kg m^2."""
        return np.array(self.rigid_body.inertia_kg_m2, dtype=float)

    def digest(self) -> str:
        """Stable hash of all numeric values (tables built from these parameters carry it)."""
        payload = json.dumps(_plain(self, drop=("source_file", "sources")), sort_keys=True)
        return hashlib.sha256(payload.encode()).hexdigest()[:16]


_GROUPS = {f.name: f for f in fields(VehicleParams) if f.name not in ("name", "source_file", "sources")}


def _plain(obj: Any, drop: tuple[str, ...] = ()) -> Any:
    if dataclasses.is_dataclass(obj):
        return {f.name: _plain(getattr(obj, f.name)) for f in fields(obj) if f.name not in drop}
    if isinstance(obj, tuple):
        return [_plain(x) for x in obj]
    return obj


def vehicle_path(name_or_path: str | Path) -> Path:
    """Resolve ``spartan``/``mini`` to the shipped file, or accept a path to a YAML file."""
    p = Path(name_or_path)
    if str(name_or_path) in VEHICLES:
        return CONFIG_DIR / f"{name_or_path}.yaml"
    if p.suffix in (".yaml", ".yml"):
        return p
    raise ParameterError(
        f"unknown vehicle {str(name_or_path)!r}: expected one of {', '.join(VEHICLES)} or a .yaml file"
    )


def load_vehicle(name_or_path: str | Path) -> VehicleParams:
    """Load and validate a vehicle file (strict: see module docstring)."""
    path = vehicle_path(name_or_path)
    try:
        raw = read_yaml_file(path, "vehicle file")
    except ConfigFileError as exc:
        raise ParameterError(str(exc)) from None
    if not isinstance(raw, dict):
        raise ParameterError(f"{path}: top level must be a mapping")
    expected = {"name", *_GROUPS}
    _check_keys(raw, expected, "", path)
    name = raw["name"]
    if not isinstance(name, str):
        raise ParameterError(f"{path}: key 'name' must be a string, got {name!r}")
    sources: list[tuple[str, str]] = []
    groups: dict[str, Any] = {}
    hints = get_type_hints(VehicleParams)
    for gname in _GROUPS:
        groups[gname] = _load_group(hints[gname], raw[gname], gname, path, sources)
    vp = VehicleParams(name=name, source_file=str(path), sources=tuple(sources), **groups)
    validate_vehicle(vp)
    return vp


def _check_keys(d: dict, expected: set[str], where: str, path: Path) -> None:
    unknown = sorted(set(d) - expected)
    missing = sorted(expected - set(d))
    prefix = f"{where}." if where else ""
    if unknown:
        raise ParameterError(f"{path}: unknown key '{prefix}{unknown[0]}' (allowed: {', '.join(sorted(expected))})")
    if missing:
        raise ParameterError(f"{path}: missing key '{prefix}{missing[0]}'")


def _load_group(cls: type, raw: Any, gname: str, path: Path, sources: list[tuple[str, str]]) -> Any:
    if not isinstance(raw, dict):
        raise ParameterError(f"{path}: key '{gname}' must be a mapping of parameters")
    hints = get_type_hints(cls)
    _check_keys(raw, set(hints), gname, path)
    values = {}
    for key, typ in hints.items():
        full = f"{gname}.{key}"
        leaf = raw[key]
        if not isinstance(leaf, dict) or set(leaf) != {"value", "source"}:
            raise ParameterError(f"{path}: key '{full}' must be a mapping with exactly 'value' and 'source', got {leaf!r}")
        src = leaf["source"]
        if not isinstance(src, str) or not src.strip():
            raise ParameterError(f"{path}: key '{full}' has no source text")
        values[key] = _coerce(leaf["value"], typ, full, path)
        sources.append((full, src))
    return cls(**values)


def _coerce(value: Any, typ: Any, key: str, path: Path) -> Any:
    def bad(what: str) -> ParameterError:
        return ParameterError(f"{path}: key '{key}' = {value!r}: {what}")

    if typ is bool:
        if not isinstance(value, bool):
            raise bad("expected true or false")
        return value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad("expected an integer")
        return value
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad("expected a number")
        if not math.isfinite(float(value)):
            raise bad("must be finite")
        return float(value)
    # tuples of floats (vectors, matrices)
    origin = getattr(typ, "__origin__", None)
    if origin is tuple:
        if not isinstance(value, list):
            raise bad("expected a list")
        args = typ.__args__
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], key, path) for v in value)
        if len(value) != len(args):
            raise bad(f"expected {len(args)} elements")
        return tuple(_coerce(v, a, key, path) for v, a in zip(value, args))
    raise bad(f"unsupported type {typ}")


def validate_vehicle(p: VehicleParams) -> None:
    """Refuse physically impossible values, naming the key, the value and the file."""
    f = p.source_file or "<in memory>"

    def fail(key: str, value: Any, why: str) -> None:
        raise ParameterError(f"{f}: key '{key}' = {value!r}: {why}")

    def positive(group: Any, gname: str, *keys: str) -> None:
        for k in keys:
            v = getattr(group, k)
            if not v > 0:
                fail(f"{gname}.{k}", v, "must be > 0")

    def non_negative(group: Any, gname: str, *keys: str) -> None:
        for k in keys:
            v = getattr(group, k)
            if not v >= 0:
                fail(f"{gname}.{k}", v, "must be >= 0")

    positive(p.rigid_body, "rigid_body", "mass_kg")
    inertia = np.array(p.rigid_body.inertia_kg_m2, dtype=float)
    if inertia.shape != (3, 3):
        fail("rigid_body.inertia_kg_m2", p.rigid_body.inertia_kg_m2, "must be 3x3")
    if not np.allclose(inertia, inertia.T, rtol=0, atol=1e-12):
        fail("rigid_body.inertia_kg_m2", p.rigid_body.inertia_kg_m2, "must be symmetric")
    eig = np.linalg.eigvalsh(inertia)
    if eig.min() <= 0:
        fail("rigid_body.inertia_kg_m2", p.rigid_body.inertia_kg_m2, "must be positive definite")
    if eig[0] + eig[1] < eig[2] * (1 - 1e-9):
        fail("rigid_body.inertia_kg_m2", p.rigid_body.inertia_kg_m2, "violates the triangle inequality of principal moments")
    g = p.geometry
    if g.spin_direction not in (-1, 1):
        fail("geometry.spin_direction", g.spin_direction, "must be +1 or -1")
    positive(g, "geometry", "wing_tip_radius_m", "wing_chord_m", "motor_radius_m", "flap_radius_m", "propeller_diameter_m", "rest_height_m")
    non_negative(g, "geometry", "wing_root_radius_m")
    if not g.wing_root_radius_m < g.wing_tip_radius_m:
        fail("geometry.wing_root_radius_m", g.wing_root_radius_m, "must be smaller than wing_tip_radius_m")
    if g.n_blade_elements < 40:
        fail("geometry.n_blade_elements", g.n_blade_elements, "the paper asks for at least 40 blade elements per wing")
    m = p.motor
    for k in ("spin_port", "spin_starboard"):
        if getattr(m, k) not in (-1, 1):
            fail(f"motor.{k}", getattr(m, k), "must be +1 or -1")
    positive(m, "motor", "thrust_gain_static_n", "thrust_gain_ref_n", "freestream_ref_m_s", "rps_gain")
    non_negative(m, "motor", "rotor_inertia_kg_m2", "torque_gain_nm", "freestream_design_m_s")
    h = p.hover_aero
    positive(h, "hover_aero", "k_wd", "k_wl")
    non_negative(h, "hover_aero", "c_ge", "k_dd", "k_fl", "k_fd")
    if not h.ground_effect_ratio_max >= 1:
        fail("hover_aero.ground_effect_ratio_max", h.ground_effect_ratio_max, "must be >= 1")
    s = p.section
    positive(s, "section", "cl_alpha_per_rad", "alpha_stall_rad", "cd90")
    if not (isinstance(s.stall_blend_order, int) and 1 <= s.stall_blend_order <= 20):
        fail("section.stall_blend_order", s.stall_blend_order, "must be an integer in 1..20")
    if not s.alpha_stall_rad < math.pi / 2:
        fail("section.alpha_stall_rad", s.alpha_stall_rad, "must be below pi/2")
    non_negative(s, "section", "cd0", "cd_alpha2")
    a = p.actuators
    if not 0 < a.flap_limit_rad <= math.pi / 2:
        fail("actuators.flap_limit_rad", a.flap_limit_rad, "|flap limit| must be in (0, pi/2]")
    if not a.wing_angle_min_rad <= a.hover_wing_angle_rad <= a.wing_angle_max_rad:
        fail("actuators.hover_wing_angle_rad", a.hover_wing_angle_rad, "must lie within [wing_angle_min_rad, wing_angle_max_rad]")
    if a.has_collective_servo and not a.wing_angle_min_rad <= a.cruise_wing_angle_rad <= a.wing_angle_max_rad:
        fail("actuators.cruise_wing_angle_rad", a.cruise_wing_angle_rad, "must lie within the wing angle limits")
    positive(a, "actuators", "wing_rate_limit_rad_s", "wing_time_constant_s")
    t = p.transition_aero
    if not t.handover_start_rad < t.handover_end_rad:
        fail("transition_aero.handover_start_rad", t.handover_start_rad, "must be smaller than handover_end_rad")
    if a.hover_wing_angle_rad > t.handover_start_rad:
        warnings.warn(
            f"{f}: actuators.hover_wing_angle_rad = {a.hover_wing_angle_rad:.3f} rad lies above "
            f"transition_aero.handover_start_rad = {t.handover_start_rad:.3f} rad: in hover the model blends in the "
            "transition/cruise wing model (Sec. 3.1) by the smoothstep weight, not the hover model alone",
            ParameterWarning, stacklevel=3)
    e = p.environment
    positive(e, "environment", "air_density_kg_m3", "gravity_m_s2")
    c = p.contact
    positive(c, "contact", "stiffness_n_m", "damping_n_s_m")
    non_negative(c, "contact", "friction_coefficient", "spin_friction_radius_m", "tilt_stiffness_nm_rad")
    sn = p.sensors
    non_negative(sn, "sensors", "gyro_noise_rad_s", "gyro_bias_sigma_rad_s", "accel_noise_m_s2", "accel_bias_sigma_m_s2",
                 "mag_noise_t", "mocap_position_noise_m", "mocap_attitude_noise_rad")
    positive(sn, "sensors", "imu_rate_hz", "mag_rate_hz", "mocap_rate_hz")


def source_of(p: VehicleParams, key: str) -> str:
    """Source text of ``group.key`` (e.g. ``'hover_aero.k_wd'``)."""
    for k, s in p.sources:
        if k == key:
            return s
    raise KeyError(key)
