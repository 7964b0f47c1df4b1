"""Mapping files of ``thor-import``: what a source's fields mean, read by a strict loader.

A mapping is YAML (docs/import.md, "Mapping file reference", documents every key). The
loader rejects an unknown or a missing key, naming the key and the file, and reads
numbers written as ``5e-7`` (which PyYAML returns as strings) as numbers.

Nothing here reads a log: :class:`Mapping` is plain data for :mod:`.core`.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml  # type: ignore[import-untyped]

from thor_msgs_py.names import FLIGHT_MODES


class ImportFailure(ValueError):
    """A bad input to the importer; the message is one line naming the input and the fault."""


FORMATS = ("ulog", "ros2bag", "mat", "csv")

# unit -> (dimension, factor to SI)
UNITS: dict[str, tuple[str, float]] = {
    "m": ("length", 1.0), "cm": ("length", 1e-2), "mm": ("length", 1e-3),
    "s": ("time", 1.0), "ms": ("time", 1e-3), "us": ("time", 1e-6), "ns": ("time", 1e-9),
    "rad": ("angle", 1.0), "deg": ("angle", math.pi / 180.0),
    "rad/s": ("rate", 1.0), "deg/s": ("rate", math.pi / 180.0),
    "m/s2": ("acceleration", 1.0), "g": ("acceleration", 9.80665),
    "V": ("voltage", 1.0), "mV": ("voltage", 1e-3),
    "A": ("current", 1.0), "mA": ("current", 1e-3),
    "1": ("dimensionless", 1.0), "percent": ("dimensionless", 0.01),
}

_SI_UNIT = {"length": "m", "time": "s", "angle": "rad", "rate": "rad/s", "acceleration": "m/s2",
            "voltage": "V", "current": "A", "dimensionless": "1"}
"""The unit a field has when the mapping gives none: the SI unit of the channel's dimension."""

# channel -> dimensions its fields may have
_DIMENSIONS = {
    "position": ("length",), "attitude": ("dimensionless",), "onboard_attitude": ("dimensionless",),
    "gyro": ("rate",), "accel": ("acceleration",), "command": ("dimensionless", "angle"),
    "voltage": ("voltage",), "current": ("current",), "percentage": ("dimensionless",),
    "mode": ("dimensionless",), "time": ("time",),
}

_AXIS_NAMES = {  # shortcuts for frames: our axes expressed in the source's axes
    "ENU": {"x": "+x", "y": "+y", "z": "+z"},
    "FLU": {"x": "+x", "y": "+y", "z": "+z"},
    "NED": {"x": "+y", "y": "+x", "z": "-z"},  # east = +y_NED, north = +x_NED, up = -z_NED
    "NWU": {"x": "-y", "y": "+x", "z": "+z"},  # east = -west, north = +x
    "FRD": {"x": "+x", "y": "-y", "z": "-z"},  # a PX4 body frame seen as FLU
}
_FLOAT = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


@dataclass(frozen=True)
class FieldSpec:
    """One source field and how it becomes an SI value: ``sign * (raw * unit * scale + offset)``.

    ``reject_above`` / ``reject_below`` compare ``raw * unit * scale + offset``, before
    ``sign``, so that a sign chosen for the frame does not change what is rejected.

    Attributes
    ----------
    stream : str or None
        ULog topic (``name`` or ``name:instance``) or ROS topic; None for a table.
    field : str
        ULog field (``q[0]``), ROS message path (``pose.position.x``), .mat variable or
        CSV column.
    index : tuple of int
        Element of a per-sample array (.mat ``(N, k)`` -> ``(k,)``); empty for a scalar.
    unit : str
        Key of :data:`UNITS`.
    scale, offset, sign : float
        Linear map after the unit conversion; ``sign`` is +1 or -1.
    reject_above, reject_below : float or None
        Values (before ``sign``) above / below are taken as invalid (NaN).
    """

    stream: str | None
    field: str
    index: tuple[int, ...] = ()
    unit: str = "1"
    scale: float = 1.0
    offset: float = 0.0
    sign: float = 1.0
    reject_above: float | None = None
    reject_below: float | None = None

    def convert(self, raw: np.ndarray) -> np.ndarray:
        """Raw source values -> SI values, NaN where rejected."""
        out = np.asarray(raw, dtype=np.float64) * UNITS[self.unit][1] * self.scale + self.offset
        with np.errstate(invalid="ignore"):
            if self.reject_above is not None:
                out = np.where(out > self.reject_above, np.nan, out)
            if self.reject_below is not None:
                out = np.where(out < self.reject_below, np.nan, out)
        return self.sign * out

    def describe(self) -> str:
        where = f"{self.stream}." if self.stream else ""
        idx = "".join(f"[{i}]" for i in self.index)
        return f"{where}{self.field}{idx}"


Choice = tuple[FieldSpec, ...]
"""Alternatives for one value: the first whose stream and field the source has is used."""


@dataclass(frozen=True)
class ModeSpec:
    """The flight mode: a field and the names of its values (unnamed values keep the source's)."""

    field: Choice
    values: dict[str, str]


@dataclass(frozen=True)
class FreeFlight:
    """The free-flight rule: every listed actuator above its threshold AND z above ``z_above_m``.

    Dips of the rule shorter than ``bridge_s`` inside flight are kept (a cyclic command
    that dips for part of a revolution is not "motor off"); spans shorter than
    ``min_span_s`` are left out.
    """

    command_above: dict[str, float]
    z_above_m: float | None
    bridge_s: float
    min_span_s: float


@dataclass(frozen=True)
class Timing:
    """The gap and jitter rule: an interval is a gap above max(gap_factor x median, gap_min_s);
    a shorter one above jitter_factor x median is jitter (kept, counted, not a gap)."""

    gap_factor: float = 10.0
    gap_min_s: float = 0.1
    jitter_factor: float = 2.0


@dataclass(frozen=True)
class Mapping:
    """A loaded mapping file (see docs/import.md for each key)."""

    source: str  # the file, or "built-in NAME"
    format: str
    vehicle: str
    description: str
    actuators: tuple[str, ...]
    world_axes: np.ndarray  # (3, 3): column i = our world axis i in source world coordinates
    body_axes: np.ndarray   # (3, 3): column i = our body axis i in source body coordinates
    time_field: FieldSpec | None  # tables: the time column
    time_stamp: str  # ros2bag: "source" or "log"
    channels: dict[str, dict[str, Choice]]
    channel_frames: dict[str, tuple[np.ndarray, np.ndarray]]  # per-channel (world, body) axes
    mode: ModeSpec | None
    free_flight: FreeFlight | None
    timing: Timing
    optional: tuple[str, ...] = ()  # channels that may be absent from a source
    raw: dict[str, Any] = field(repr=False, default_factory=dict)


# ---------------------------------------------------------------------------------------
# The strict loader.

class _Loader:
    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, where: str, what: str) -> ImportFailure:
        return ImportFailure(f"{self.source}: {where}: {what}")

    def keys(self, node: Any, where: str, required: tuple[str, ...],
             optional: tuple[str, ...] = ()) -> dict[str, Any]:
        if not isinstance(node, dict):
            raise self.fail(where, f"expected a mapping of keys, got {_kind(node)}")
        allowed = required + optional
        for key in node:
            if key not in allowed:
                raise self.fail(where, f"unknown key {key!r} (allowed: {', '.join(allowed)})")
        for key in required:
            if key not in node:
                raise self.fail(where, f"missing key {key!r}")
        return node

    def number(self, value: Any, where: str) -> float:
        if isinstance(value, bool):
            raise self.fail(where, f"expected a number, got {value!r}")
        if isinstance(value, (int, float)):
            return float(value)
        if isinstance(value, str) and _FLOAT.match(value.strip()):
            return float(value)  # PyYAML reads 5e-7 (no dot) as a string
        raise self.fail(where, f"expected a number, got {value!r}")

    def positive(self, value: Any, where: str) -> float:
        x = self.number(value, where)
        if not x > 0:
            raise self.fail(where, f"expected a positive number, got {value!r}")
        return x

    def text(self, value: Any, where: str) -> str:
        if not isinstance(value, str) or not value:
            raise self.fail(where, f"expected a non-empty string, got {_kind(value)}")
        return value

    def field(self, node: Any, where: str, fmt: str, dims: tuple[str, ...]) -> Choice:
        if isinstance(node, list):
            if not node:
                raise self.fail(where, "an empty list of alternatives")
            return tuple(self._one_field(n, f"{where}[{i}]", fmt, dims) for i, n in enumerate(node))
        return (self._one_field(node, where, fmt, dims),)

    def _one_field(self, node: Any, where: str, fmt: str, dims: tuple[str, ...]) -> FieldSpec:
        if isinstance(node, str):
            node = {"field": node}
        table = fmt in ("mat", "csv")
        d = self.keys(node, where, ("field",) if table else ("stream", "field"),
                      ("index", "unit", "scale", "offset", "sign", "reject_above", "reject_below"))
        unit = d.get("unit", _SI_UNIT[dims[0]])
        if unit not in UNITS:
            raise self.fail(f"{where}.unit", f"unknown unit {unit!r} (known: {', '.join(UNITS)})")
        if UNITS[unit][0] not in dims:
            raise self.fail(f"{where}.unit", f"{unit!r} is a {UNITS[unit][0]}; this value needs "
                                             f"a {' or '.join(dims)} unit")
        index = d.get("index", ())
        if isinstance(index, int) and not isinstance(index, bool):
            index = (index,)
        if not isinstance(index, (list, tuple)) or not all(
                isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in index):
            raise self.fail(f"{where}.index", f"expected a non-negative integer or a list of them, "
                                              f"got {index!r}")
        sign = self.number(d.get("sign", 1), f"{where}.sign")
        if sign not in (1.0, -1.0):
            raise self.fail(f"{where}.sign", f"expected +1 or -1, got {d['sign']!r}")
        opt = {k: self.number(d[k], f"{where}.{k}") for k in ("reject_above", "reject_below") if k in d}
        return FieldSpec(
            stream=None if table else self.text(d["stream"], f"{where}.stream"),
            field=self.text(str(d["field"]) if isinstance(d["field"], int) else d["field"],
                            f"{where}.field"),
            index=tuple(index), unit=unit,
            scale=self.number(d.get("scale", 1), f"{where}.scale"),
            offset=self.number(d.get("offset", 0), f"{where}.offset"),
            sign=sign, reject_above=opt.get("reject_above"), reject_below=opt.get("reject_below"))

    def axes(self, node: Any, where: str) -> np.ndarray:
        if isinstance(node, str):
            if node not in _AXIS_NAMES:
                raise self.fail(where, f"unknown frame {node!r} (known: {', '.join(_AXIS_NAMES)}, "
                                       "or {x: '+y', y: '+x', z: '-z'})")
            node = _AXIS_NAMES[node]
        d = self.keys(node, where, ("x", "y", "z"))
        cols = []
        for axis in "xyz":
            expr = d[axis]
            if not (isinstance(expr, str) and re.fullmatch(r"[+-][xyz]", expr)):
                raise self.fail(f"{where}.{axis}", f"expected one of +x -x +y -y +z -z, got {expr!r}")
            col = np.zeros(3)
            col["xyz".index(expr[1])] = 1.0 if expr[0] == "+" else -1.0
            cols.append(col)
        m = np.column_stack(cols)
        if abs(np.linalg.det(m) - 1.0) > 1e-9:
            raise self.fail(where, f"{dict(d)} is not a rotation (a mirror or a repeated axis)")
        return m


def _kind(node: Any) -> str:
    return f"{type(node).__name__} {node!r}" if not isinstance(node, (dict, list)) else type(node).__name__


_CHANNEL_AXES = {"position": ("x", "y", "z"), "attitude": ("w", "x", "y", "z"),
                 "onboard_attitude": ("w", "x", "y", "z"), "gyro": ("x", "y", "z"),
                 "accel": ("x", "y", "z"), "battery": ("voltage", "current", "percentage")}
_REQUIRED_AXES = {"position": ("x", "y", "z"), "attitude": ("w", "x", "y", "z"),
                  "onboard_attitude": ("w", "x", "y", "z"), "gyro": (), "accel": (),
                  "battery": ("voltage",)}


def parse_mapping(data: Any, source: str) -> Mapping:
    """Build a :class:`Mapping` from the YAML ``data`` read from ``source`` (for messages).

    Raises
    ------
    ImportFailure
        Naming ``source`` and the key, for any unknown, missing or ill-typed key.
    """
    ld = _Loader(source)
    top = ld.keys(data, "mapping", ("format", "vehicle", "actuators", "channels"),
                  ("description", "frames", "time", "free_flight", "timing", "optional"))
    fmt = top["format"]
    if fmt not in FORMATS:
        raise ld.fail("format", f"unknown format {fmt!r} (known: {', '.join(FORMATS)})")
    vehicle = ld.text(top["vehicle"], "vehicle")
    actuators = top["actuators"]
    if (not isinstance(actuators, list) or not actuators
            or not all(isinstance(a, str) and a for a in actuators) or len(set(actuators)) != len(actuators)):
        raise ld.fail("actuators", f"expected a list of distinct names, got {actuators!r}")
    frames = ld.keys(top.get("frames", {}), "frames", (), ("world", "body"))
    world = ld.axes(frames.get("world", "ENU"), "frames.world")
    body = ld.axes(frames.get("body", "FLU"), "frames.body")

    time_field, time_stamp = None, "source"
    if fmt in ("mat", "csv"):
        if "time" not in top:
            raise ld.fail("mapping", f"missing key 'time' (a {fmt} log needs its time column)")
        t = ld.keys(top["time"], "time", ("field",), ("index", "unit", "scale", "offset"))
        time_field = ld._one_field(t, "time", fmt, _DIMENSIONS["time"])
    elif "time" in top:
        if fmt == "ulog":
            raise ld.fail("time", "a ULog has its own stamps (timestamp_sample, else timestamp); "
                                  "remove 'time'")
        t = ld.keys(top["time"], "time", ("stamp",))
        if t["stamp"] not in ("source", "log"):
            raise ld.fail("time.stamp", f"expected 'source' or 'log', got {t['stamp']!r}")
        time_stamp = t["stamp"]

    ch = ld.keys(top["channels"], "channels", ("command",),
                 ("position", "attitude", "onboard_attitude", "gyro", "accel", "battery", "mode"))
    channels: dict[str, dict[str, Choice]] = {}
    channel_frames: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for name, axes in _CHANNEL_AXES.items():
        if name not in ch:
            continue
        where = f"channels.{name}"
        d = dict(ld.keys(ch[name], where, _REQUIRED_AXES[name],
                         tuple(a for a in axes if a not in _REQUIRED_AXES[name])
                         + (("frames",) if name != "battery" else ())))
        if "frames" in d:  # this channel's own frames (a mocap in ENU beside a PX4 in NED)
            fr = ld.keys(d.pop("frames"), f"{where}.frames", (), ("world", "body"))
            channel_frames[name] = (ld.axes(fr.get("world", frames.get("world", "ENU")), f"{where}.frames.world"),
                                    ld.axes(fr.get("body", frames.get("body", "FLU")), f"{where}.frames.body"))
        if not d:
            raise ld.fail(where, "no field mapped")
        channels[name] = {
            axis: ld.field(node, f"{where}.{axis}", fmt,
                           _DIMENSIONS[axis if name == "battery" else name])
            for axis, node in d.items()}
    cmd = ch["command"]
    if not isinstance(cmd, dict):
        raise ld.fail("channels.command", f"expected a mapping of actuator names, got {_kind(cmd)}")
    for name in cmd:
        if name not in actuators:
            raise ld.fail("channels.command", f"unknown actuator {name!r} (actuators: {', '.join(actuators)})")
    for name in actuators:
        if name not in cmd:
            raise ld.fail("channels.command", f"missing key {name!r} (every actuator needs a command)")
    channels["command"] = {name: ld.field(cmd[name], f"channels.command.{name}", fmt,
                                          _DIMENSIONS["command"]) for name in actuators}
    mode = None
    if "mode" in ch:
        m = ld.keys(ch["mode"], "channels.mode", ("field",), ("values",))
        values = ld.keys(m.get("values", {}), "channels.mode.values", (),
                         tuple(m.get("values", {}) or ()))
        names_ = {str(k): ld.text(v, f"channels.mode.values.{k}") for k, v in values.items()}
        for k, v in names_.items():
            if v.upper() != v:
                raise ld.fail(f"channels.mode.values.{k}", f"mode names are upper case "
                                                           f"({', '.join(FLIGHT_MODES)} or the source's own word)")
        mode = ModeSpec(ld.field(m["field"], "channels.mode.field", fmt, _DIMENSIONS["mode"]), names_)

    free = None
    if "free_flight" in top:
        f = ld.keys(top["free_flight"], "free_flight", ("command_above", "min_span_s"),
                    ("z_above_m", "bridge_s"))
        above = ld.keys(f["command_above"], "free_flight.command_above", (), tuple(actuators))
        if not above:
            raise ld.fail("free_flight.command_above", "name at least one actuator")
        if "z_above_m" in f and "position" not in channels:
            raise ld.fail("free_flight.z_above_m", "needs channels.position")
        free = FreeFlight(
            command_above={k: ld.number(v, f"free_flight.command_above.{k}") for k, v in above.items()},
            z_above_m=ld.number(f["z_above_m"], "free_flight.z_above_m") if "z_above_m" in f else None,
            bridge_s=ld.number(f.get("bridge_s", 0.0), "free_flight.bridge_s"),
            min_span_s=ld.number(f["min_span_s"], "free_flight.min_span_s"))
    tm = ld.keys(top.get("timing", {}), "timing", (), ("gap_factor", "gap_min_s", "jitter_factor"))
    timing = Timing(**{k: ld.positive(v, f"timing.{k}") for k, v in tm.items()})
    if timing.jitter_factor <= 1.0:
        raise ld.fail("timing.jitter_factor", f"must exceed 1, got {timing.jitter_factor}")
    optional = top.get("optional", [])
    known = tuple(_CHANNEL_AXES) + ("mode",)
    if not isinstance(optional, list) or not all(o in known and o not in ("position",) for o in optional):
        raise ld.fail("optional", f"expected a list of channels among {', '.join(k for k in known if k != 'position')}, "
                                  f"got {optional!r}")
    return Mapping(source=source, format=fmt, vehicle=vehicle, optional=tuple(optional),
                   description=str(top.get("description", "")), actuators=tuple(actuators),
                   world_axes=world, body_axes=body, time_field=time_field, time_stamp=time_stamp,
                   channels=channels, channel_frames=channel_frames, mode=mode, free_flight=free, timing=timing,
                   raw=_jsonable(data))


def _jsonable(node: Any) -> Any:
    """The YAML data as JSON-safe values (number-strings such as '5e-7' kept as written)."""
    if isinstance(node, dict):
        return {str(k): _jsonable(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_jsonable(v) for v in node]
    if isinstance(node, float) and not math.isfinite(node):
        return str(node)
    return node


BUILTIN_PACKAGE = "thor_msgs_py.importers.maps"


def builtin_names() -> list[str]:
    """Names of the mapping files shipped with the package (without ``.yaml``)."""
    return sorted(p.name[:-5] for p in resources.files(BUILTIN_PACKAGE).iterdir()
                  if p.name.endswith(".yaml"))


def load_mapping(path_or_name: str | Path) -> Mapping:
    """Load a mapping file, or a built-in one by name (see :func:`builtin_names`).

    Raises
    ------
    ImportFailure
        If the file is missing, not YAML, or not a valid mapping (naming the key).
    """
    text_path = str(path_or_name)
    path = Path(text_path)
    if path.is_file():
        source = text_path
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ImportFailure(f"{text_path}: cannot read the mapping ({exc})") from None
    elif path.is_dir():
        raise ImportFailure(f"{text_path}: is a directory, expected a mapping file (.yaml)")
    elif text_path in builtin_names():
        source = f"built-in {text_path}"
        text = resources.files(BUILTIN_PACKAGE).joinpath(text_path + ".yaml").read_text(encoding="utf-8")
    else:
        raise ImportFailure(f"{text_path}: no such mapping file, and no built-in mapping of that "
                            f"name (built-in: {', '.join(builtin_names())})")
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark is not None else ""
        raise ImportFailure(f"{source}: not valid YAML{at} ({getattr(exc, 'problem', exc)})") from None
    return parse_mapping(data, source)
