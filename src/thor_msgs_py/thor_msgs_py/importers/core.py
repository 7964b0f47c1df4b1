"""The import pipeline: source + mapping -> channels -> timing and trimming -> recording.

Stages, each a function of its inputs:

1. :func:`open_source` sniffs the file and opens it with the format's reader;
2. :func:`resolve_channels` reads the mapped fields, converts units and frames
   (:class:`Channel` per physical channel, nothing synthesised);
3. :func:`analyse` finds each stream's gaps and jitter, the free-flight spans and the
   trimmed spans with their reasons (:class:`Timeline`);
4. :func:`build_samples` selects (``keep``) or resamples (``uniform:HZ``) the samples
   inside the kept spans, per output topic;
5. :func:`import_log` writes them and the provenance metadata, and returns an
   :class:`ImportResult` whose ``summary()`` is what ``thor-import`` prints.
"""
from __future__ import annotations

import datetime as _dt
import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from thor_msgs_py import names
from thor_msgs_py.importers import frames, timing
from thor_msgs_py.importers.base import Source
from thor_msgs_py.importers.mapping import Choice, FieldSpec, ImportFailure, Mapping
from thor_msgs_py.recording import RecordingWriter, write_import_metadata
from thor_msgs_py.samples import (
    BatterySample,
    ImuSample,
    JointStateSample,
    ModeSample,
    PointSample,
    PoseSample,
    Sample,
)

NS = 1_000_000_000
# Channels whose gaps cut the kept spans; battery and mode are slow or event streams.
_CUTTING = ("position", "attitude", "onboard_attitude", "gyro", "accel", "command")
_VECTOR_AXES = ("x", "y", "z")
_QUAT_AXES = ("w", "x", "y", "z")


# ---------------------------------------------------------------------------------------
# 1. Opening the source.

def _sniff(path: Path) -> str:
    from thor_msgs_py.importers.tabular import sniff_mat
    from thor_msgs_py.importers.ulog import sniff_ulog

    with open(path, "rb") as f:
        head = f.read(512)
    if sniff_ulog(head):
        return "ulog"
    if head.startswith(b"\x89MCAP0\r\n"):
        return "ros2bag"
    if sniff_mat(path):
        return "mat"
    if head and b"\x00" not in head:
        try:
            head.decode("utf-8")
            return "csv"
        except UnicodeDecodeError:
            pass
    return "unknown"


_FORMAT_WORDS = {"ulog": "a PX4 ULog file", "ros2bag": "a ROS 2 bag (MCAP)", "mat": "a MATLAB .mat file",
                 "csv": "a text (CSV) file", "unknown": "of no format thor-import reads"}


def open_source(path: str, mapping: Mapping) -> Source:
    """Open ``path`` with the reader of ``mapping.format``, after checking what it is.

    Raises
    ------
    ImportFailure
        If the path is missing, a folder where a file is needed, or another format.
    """
    p = Path(path)
    if not p.exists():
        raise ImportFailure(f"{path}: no such file or folder")
    if p.is_dir():
        if mapping.format != "ros2bag":
            raise ImportFailure(f"{path}: is a directory; the mapping ({mapping.source}) is for "
                                f"{_FORMAT_WORDS[mapping.format]}")
        found = "ros2bag"
    else:
        try:
            found = _sniff(p)
        except OSError as exc:
            raise ImportFailure(f"{path}: cannot read ({exc.strerror or exc})") from None
        if found == "unknown":
            raise ImportFailure(f"{path}: unknown format: not a ULog, MCAP, MATLAB .mat or CSV file")
        if found != mapping.format:
            raise ImportFailure(f"{path}: is {_FORMAT_WORDS[found]}, but the mapping "
                                f"({mapping.source}) is for {_FORMAT_WORDS[mapping.format]}")
    streams = {s.stream for ch in mapping.channels.values() for choice in ch.values()
               for s in choice if s.stream}
    if mapping.mode is not None:
        streams |= {s.stream for s in mapping.mode.field if s.stream}
    if found == "ulog":
        from thor_msgs_py.importers.ulog import ULogSource

        return ULogSource(path, sorted({s.split(":")[0] for s in streams}))
    if found == "ros2bag":
        from thor_msgs_py.importers.rosbag import RosBagSource

        return RosBagSource(path, streams, mapping.time_stamp)
    from thor_msgs_py.importers.tabular import open_csv, open_mat

    return open_mat(path, mapping) if found == "mat" else open_csv(path, mapping)


# ---------------------------------------------------------------------------------------
# 2. Channels.

@dataclass
class Channel:
    """One physical channel read from one stream, in SI units and our frames.

    ``values`` has one column per axis of ``axes`` (NaN in a column the source lacks);
    ``present`` lists the axes that the source gives.
    """

    name: str
    stream: str
    axes: tuple[str, ...]
    present: tuple[str, ...]
    t_ns: np.ndarray
    values: np.ndarray
    used: dict[str, str] = field(default_factory=dict)  # axis -> source field used
    words: list[str] | None = None  # the mode channel's values

    @property
    def t(self) -> np.ndarray:
        return self.t_ns * 1e-9


def _pick(source: Source, choice: Choice) -> FieldSpec | None:
    """The first alternative whose stream the source has (None if none has)."""
    for spec in choice:
        if source.has_stream(spec):
            return spec
    return None


def _increasing(t: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Drop samples whose stamp repeats or goes back (keeps the first); count them."""
    if len(t) < 2:
        return t, v, 0
    keep = np.ones(len(t), dtype=bool)
    keep[1:] = t[1:] > np.maximum.accumulate(t)[:-1]
    return t[keep], v[keep], int(len(t) - keep.sum())


def _read_group(source: Source, mapping: Mapping, name: str, group: dict[str, Choice],
                axes: tuple[str, ...], problems: list[str], optional: bool) -> Channel | None:
    picked: dict[str, FieldSpec] = {}
    for axis, choice in group.items():
        spec = _pick(source, choice)
        if spec is None:
            if optional:
                problems.append(f"channels.{name}.{axis}: the source has none of "
                                f"{', '.join(s.describe() for s in choice)}")
                return None
            raise source.missing_stream(choice[0])
        picked[axis] = spec
    streams = {source.stream_of(s) for s in picked.values()}
    if len(streams) > 1 and name not in ("command", "battery"):
        raise ImportFailure(f"{mapping.source}: channels.{name}: all axes must come from one stream "
                            f"(got {', '.join(sorted(streams))})")
    base_axis = next(iter(picked))
    t0, raw0 = source.read(picked[base_axis])
    base_stream = source.stream_of(picked[base_axis])
    t_ns = t0
    cols = np.full((len(t0), len(axes)), np.nan)
    for axis, spec in picked.items():
        t, raw = (t0, raw0) if axis == base_axis else source.read(spec)
        v = spec.convert(raw)
        if source.stream_of(spec) != base_stream:  # a second stream: onto the base's stamps
            t_u, v_u, _ = _increasing(t, v)
            v = timing.interpolate(t_u * 1e-9, v_u[:, None], [], t_ns * 1e-9)[:, 0]
        cols[:, axes.index(axis)] = v
    t_ns, cols, dropped = _increasing(t_ns, cols)
    if dropped:
        problems.append(f"{base_stream}: {dropped} samples with a repeated or earlier stamp dropped")
    return Channel(name, base_stream, axes, tuple(a for a in axes if a in picked), t_ns, cols,
                   {a: s.describe() for a, s in picked.items()})


def resolve_channels(source: Source, mapping: Mapping, optional: tuple[str, ...] = ()
                     ) -> tuple[dict[str, Channel], list[str]]:
    """Read, convert and rotate every mapped channel.

    Parameters
    ----------
    optional : tuple of str
        Channels that may be absent from the source (their stream missing); any other
        channel whose stream is missing is an error.

    Returns
    -------
    channels : dict of str to Channel
        ``position`` (ENU, m), ``attitude`` / ``onboard_attitude`` ((w,x,y,z) body ->
        ENU), ``gyro`` (rad/s), ``accel`` (m/s², body), ``command`` (one column per
        actuator), ``battery`` (voltage, current, percentage), ``mode``.
    problems : list of str

    Raises
    ------
    ImportFailure
        For a field the source lacks, a missing non-optional stream, or no command.
    """
    problems: list[str] = []
    out: dict[str, Channel] = {}
    axes_of = {"position": _VECTOR_AXES, "attitude": _QUAT_AXES, "onboard_attitude": _QUAT_AXES,
               "gyro": _VECTOR_AXES, "accel": _VECTOR_AXES,
               "battery": ("voltage", "current", "percentage"), "command": mapping.actuators}
    for name, group in mapping.channels.items():
        ch = _read_group(source, mapping, name, group, axes_of[name], problems,
                         optional=name in optional and name != "command")
        if ch is not None:
            out[name] = ch
    cmd = out["command"]
    if len(cmd.t_ns) == 0 or not np.isfinite(cmd.values).any():
        raise ImportFailure(f"{source.path}: no command in the log ({', '.join(cmd.used.values())} "
                            "empty or all NaN); a log without commands cannot be diagnosed")
    # Frames: the channel's own, else the mapping's.
    def axes_for(name: str) -> tuple[np.ndarray, np.ndarray]:
        return mapping.channel_frames.get(name, (mapping.world_axes, mapping.body_axes))

    if "position" in out:
        out["position"].values = frames.to_our_vectors(axes_for("position")[0], out["position"].values)
    for name in ("attitude", "onboard_attitude"):
        if name in out:
            out[name].values = frames.to_our_attitude(*axes_for(name), out[name].values)
    for name in ("gyro", "accel"):
        if name in out:
            ch = out[name]
            body_axes = axes_for(name)[1]
            src_present = np.array([a in ch.present for a in _VECTOR_AXES])
            ch.values = frames.to_our_vectors(body_axes, ch.values)
            m = body_axes.T
            ch.present = tuple(a for i, a in enumerate(_VECTOR_AXES)
                               if src_present[np.flatnonzero(m[i])].all())
    if mapping.mode is not None:
        spec = _pick(source, mapping.mode.field)
        if spec is None and "mode" not in optional:
            raise source.missing_stream(mapping.mode.field[0])
        if spec is not None:
            got = source.read_text(spec)
            if got is None:
                source.read(spec)  # raises, listing the stream's fields
                raise AssertionError  # pragma: no cover
            t, words = got
            named = [mapping.mode.values.get(w, w) for w in words]
            out["mode"] = Channel("mode", source.stream_of(spec), ("mode",), ("mode",), t,
                                  np.zeros((len(t), 1)), {"mode": spec.describe()}, named)
        else:
            problems.append("channels.mode: the source has none of "
                            + ", ".join(s.describe() for s in mapping.mode.field))
    return out, problems


# ---------------------------------------------------------------------------------------
# 3. Timing, free flight, trimming.

@dataclass
class Timeline:
    """What :func:`analyse` found: per-stream timing, the spans kept and trimmed."""

    streams: dict[str, timing.StreamTiming]
    log_span: tuple[float, float]
    gaps: timing.Spans          # of the streams that cut (merged)
    kept: timing.Spans
    trimmed: list[tuple[float, float, str]]
    rule: str       # the trimming rule, in words
    gap_rule: str   # the gap and jitter rule, in words

    @property
    def kept_s(self) -> float:
        return timing.total(self.kept)

    @property
    def log_s(self) -> float:
        return self.log_span[1] - self.log_span[0]


def _condition_spans(ch: Channel, column: int, above: float, gaps: timing.Spans
                     ) -> tuple[timing.Spans, timing.Spans]:
    """(spans where the column is above ``above``, spans where it is NaN)."""
    v = ch.values[:, column]
    with np.errstate(invalid="ignore"):
        ok = v > above
    return timing.where_true(ch.t, ok, gaps), timing.where_true(ch.t, np.isnan(v), gaps)


def analyse(channels: dict[str, Channel], mapping: Mapping, trim: str) -> Timeline:
    """Gaps and jitter of every stream; free-flight (``trim='free-flight'``) or all (``'none'``)."""
    rule = mapping.timing
    by_stream: dict[str, Channel] = {}
    for ch in channels.values():
        by_stream.setdefault(ch.stream, ch)
    streams = {s: timing.stream_timing(s, ch.t, rule) for s, ch in by_stream.items()}
    cutting = {channels[c].stream for c in _CUTTING if c in channels}
    gaps = timing.merge([g for s in cutting for g in streams[s].gaps])
    t0 = min(float(ch.t[0]) for ch in channels.values() if len(ch.t))
    t1 = max(float(ch.t[-1]) for ch in channels.values() if len(ch.t))
    whole = [(t0, t1)]
    gap_text = (f"interval > max({rule.gap_factor:g} x median, {rule.gap_min_s:g} s) of its stream; "
                f"shorter ones above {rule.jitter_factor:g} x median are jitter (kept)")
    if trim == "none":
        kept = timing.subtract(whole, gaps)
        trimmed = [(a, b, "gap (no samples)") for a, b in timing.intersect(whole, gaps)]
        return Timeline(streams, (t0, t1), gaps, kept, trimmed, "none (whole log, gaps cut out)",
                        gap_text)
    free = mapping.free_flight
    if free is None:
        raise ImportFailure(f"{mapping.source}: has no free_flight rule; import with --trim none")
    cmd = channels["command"]
    gaps_of = {s: streams[s].gaps for s in streams}
    conds: list[tuple[str, timing.Spans]] = []
    nans: timing.Spans = []
    for act, thr in free.command_above.items():
        ok, nan = _condition_spans(cmd, mapping.actuators.index(act), thr, gaps_of[cmd.stream])
        conds.append(("motor off", ok))
        nans += nan
    text = " AND ".join(f"{a} > {v:g}" for a, v in free.command_above.items())
    if free.z_above_m is not None:
        pos = channels.get("position")
        if pos is None:
            raise ImportFailure(f"{mapping.source}: free_flight.z_above_m needs a position, "
                                "and the source has none")
        ok, nan = _condition_spans(pos, 2, free.z_above_m, gaps_of[pos.stream])
        conds.append(("on the ground", ok))
        nans += nan
        text += f" AND z > {free.z_above_m:g} m"
    flight = whole
    for _label, spans in conds:
        flight = timing.intersect(flight, spans)
    flight = timing.merge(flight, free.bridge_s)
    kept, short = timing.drop_short(timing.subtract(flight, gaps), free.min_span_s)
    text += (f"; dips shorter than {free.bridge_s:g} s bridged; gaps cut out; spans shorter than "
             f"{free.min_span_s:g} s dropped")
    trimmed = _reasons(timing.subtract(whole, kept), conds, gaps, timing.merge(nans), short,
                       max(free.bridge_s, 0.25), free.min_span_s)
    return Timeline(streams, (t0, t1), gaps, kept, trimmed, text, gap_text)


def _reasons(spans: timing.Spans, conds: list[tuple[str, timing.Spans]], gaps: timing.Spans,
             nans: timing.Spans, short: timing.Spans, absorb_s: float, min_span_s: float
             ) -> list[tuple[float, float, str]]:
    """Split the trimmed spans where the reason changes; absorb pieces under ``absorb_s``."""
    out: list[tuple[float, float, str]] = []
    for a, b in spans:
        cuts = {a, b}
        for _label, sp in conds:
            cuts |= {x for s in sp for x in s if a < x < b}
        cuts |= {x for s in gaps + short + nans for x in s if a < x < b}
        edges = sorted(cuts)
        pieces: list[list[Any]] = []
        for lo, hi in zip(edges[:-1], edges[1:]):
            mid = 0.5 * (lo + hi)
            inside = lambda sp: any(s0 <= mid <= s1 for s0, s1 in sp)  # noqa: E731
            failed = {label for label, sp in conds if not inside(sp)}
            if inside(gaps):
                why = "gap (no samples)"
            elif inside(nans):
                why = "no data (NaN)"
            elif failed == {"motor off", "on the ground"}:
                why = "motor off, on the ground"
            elif failed == {"motor off"}:
                why = "motor off above the ground (carried by hand?)" if len(conds) > 1 else "motor off"
            elif failed == {"on the ground"}:
                why = "on the ground, motor on"
            else:
                why = f"free flight shorter than {min_span_s:g} s, or cut by a gap"
            if pieces and pieces[-1][2] == why:
                pieces[-1][1] = hi
            else:
                pieces.append([lo, hi, why])
        # Absorb short flickers into the longer neighbour, then merge again.
        changed = True
        while changed and len(pieces) > 1:
            changed = False
            for i, p in enumerate(pieces):
                if p[1] - p[0] < absorb_s and p[2] != "gap (no samples)":
                    nb = [j for j in (i - 1, i + 1) if 0 <= j < len(pieces)]
                    j = max(nb, key=lambda k: pieces[k][1] - pieces[k][0])
                    lo, hi = min(p[0], pieces[j][0]), max(p[1], pieces[j][1])
                    pieces[j] = [lo, hi, pieces[j][2]]
                    del pieces[i]
                    changed = True
                    break
        merged: list[list[Any]] = []
        for p in pieces:
            if merged and merged[-1][2] == p[2]:
                merged[-1][1] = p[1]
            else:
                merged.append(list(p))
        out += [(float(lo), float(hi), str(why)) for lo, hi, why in merged]
    return out


# ---------------------------------------------------------------------------------------
# 4. Samples of the output topics.

def _in_spans(t: np.ndarray, spans: timing.Spans) -> np.ndarray:
    mask = np.zeros(len(t), dtype=bool)
    for a, b in spans:
        mask |= (t >= a) & (t <= b)
    return mask


def _on(ch: Channel, t_new: np.ndarray, gaps: timing.Spans, quaternion: bool = False) -> np.ndarray:
    """``ch``'s values at ``t_new`` (s): linear, or slerp for attitudes; NaN off its coverage."""
    t = ch.t
    good = np.all(np.isfinite(ch.values), axis=1) if quaternion else np.ones(len(t), dtype=bool)
    tt, vv = t[good], ch.values[good]
    if not quaternion:
        return timing.interpolate(tt, vv, gaps, t_new)
    out = np.full((len(t_new), 4), np.nan)
    if len(tt) == 0:
        return out
    inside = (t_new >= tt[0]) & (t_new <= tt[-1])
    for a, b in gaps:
        inside &= ~((t_new > a) & (t_new < b))
    if inside.any():
        out[inside] = frames.slerp(tt, vv, t_new[inside])
    return out


def _times(base: Channel, kept: timing.Spans, grid: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """(stamps ns, s) of one output topic: its base stream's inside the kept spans, or the grid."""
    if grid is not None:
        return np.round(grid * NS).astype(np.int64), grid
    mask = _in_spans(base.t, kept)
    return base.t_ns[mask], base.t[mask]


def _values(ch: Channel, base: Channel, t_ns: np.ndarray, t_s: np.ndarray, grid: bool,
            gaps: dict[str, timing.Spans], quaternion: bool = False) -> np.ndarray:
    if ch is base and not grid:
        return ch.values[np.isin(ch.t_ns, t_ns)]
    return _on(ch, t_s, gaps[ch.stream], quaternion)


def build_samples(channels: dict[str, Channel], mapping: Mapping, line: Timeline,
                  resample: float | None) -> dict[str, list[Sample]]:
    """The samples of each output topic (keep: the source's inside kept spans; else a grid)."""
    gaps = {s: st.gaps for s, st in line.streams.items()}
    grid = timing.uniform_grid(line.kept, resample) if resample else None
    g = grid is not None
    out: dict[str, list[Sample]] = {}

    pos = channels.get("position")
    att = channels.get("attitude")
    if pos is not None:
        t_ns, t_s = _times(pos, line.kept, grid)
        p = _values(pos, pos, t_ns, t_s, g, gaps)
        ok = np.all(np.isfinite(p), axis=1)
        if att is not None:
            q = _values(att, pos, t_ns, t_s, g, gaps, quaternion=True) if att.stream != pos.stream or g \
                else att.values[np.isin(att.t_ns, t_ns)]
            ok &= np.all(np.isfinite(q), axis=1)
            out[names.TOPIC_MOCAP_POSE] = [PoseSample(int(t), tuple(pp), tuple(qq))
                                           for t, pp, qq in zip(t_ns[ok], p[ok], q[ok])]
        else:
            out[names.TOPIC_MOCAP_POSITION] = [PointSample(int(t), tuple(pp))
                                               for t, pp in zip(t_ns[ok], p[ok])]

    imu_parts = [channels[c] for c in ("gyro", "accel", "onboard_attitude") if c in channels]
    if imu_parts:
        base = imu_parts[0]
        t_ns, t_s = _times(base, line.kept, grid)
        nan3 = np.full((len(t_ns), 3), np.nan)
        gyro = _values(channels["gyro"], base, t_ns, t_s, g, gaps) if "gyro" in channels else nan3
        acc = _values(channels["accel"], base, t_ns, t_s, g, gaps) if "accel" in channels else nan3
        q = (_values(channels["onboard_attitude"], base, t_ns, t_s, g, gaps, quaternion=True)
             if "onboard_attitude" in channels else np.full((len(t_ns), 4), np.nan))
        q_ok = np.all(np.isfinite(q), axis=1)
        ok = np.isfinite(gyro).any(axis=1) | np.isfinite(acc).any(axis=1) | q_ok
        out[names.TOPIC_IMU] = [
            ImuSample(int(t), tuple(gg), tuple(aa), tuple(qq) if qo else None)
            for t, gg, aa, qq, qo in zip(t_ns[ok], gyro[ok], acc[ok], q[ok], q_ok[ok])]

    cmd = channels["command"]
    t_ns, t_s = _times(cmd, line.kept, grid)
    c = _values(cmd, cmd, t_ns, t_s, g, gaps)
    ok = np.isfinite(c).any(axis=1)
    out[names.TOPIC_ACTUATORS] = [JointStateSample(int(t), mapping.actuators, tuple(v))
                                  for t, v in zip(t_ns[ok], c[ok])]

    bat = channels.get("battery")
    if bat is not None:
        t_ns, t_s = _times(bat, line.kept, grid)
        v = _values(bat, bat, t_ns, t_s, g, gaps)
        ok = np.isfinite(v).any(axis=1)
        out[names.TOPIC_BATTERY] = [BatterySample(int(t), *vv) for t, vv in zip(t_ns[ok], v[ok])]

    mode = channels.get("mode")
    if mode is not None and mode.words is not None:
        samples: list[Sample] = []
        t = mode.t
        for a, b in line.kept:
            i = int(np.searchsorted(t, a, side="right")) - 1
            last = None
            if i >= 0:
                last = mode.words[i]
                samples.append(ModeSample(int(round(a * NS)), last))
            for j in range(max(i + 1, 0), len(t)):
                if t[j] > b:
                    break
                if mode.words[j] != last:
                    last = mode.words[j]
                    samples.append(ModeSample(int(mode.t_ns[j]), last))
        out[names.TOPIC_MODE] = samples
    return out


# ---------------------------------------------------------------------------------------
# 5. The whole import.

@dataclass
class ImportResult:
    """What an import did (the metadata holds the same)."""

    source: str
    out: str
    metadata: dict[str, Any]
    timeline: Timeline
    counts: dict[str, int]

    def summary(self) -> str:
        return self.metadata["summary"]


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for f in files:
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("thor_msgs_py")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        return "unknown"


def parse_resample(text: str) -> float | None:
    """``keep`` -> None; ``uniform:HZ`` -> HZ."""
    if text == "keep":
        return None
    if text.startswith("uniform:"):
        try:
            hz = float(text.split(":", 1)[1])
        except ValueError:
            hz = float("nan")
        if math.isfinite(hz) and hz > 0:
            return hz
    raise ImportFailure(f"--resample {text}: expected 'keep' or 'uniform:RATE_HZ' (e.g. uniform:200)")


def channels_present(channels: dict[str, Channel], mapping: Mapping) -> dict[str, Any]:
    def axes(name: str) -> list[str]:
        return list(channels[name].present) if name in channels else []

    return {"position": "position" in channels, "attitude": "attitude" in channels,
            "onboard_attitude": "onboard_attitude" in channels, "gyro": axes("gyro"),
            "accel": axes("accel"), "command": list(mapping.actuators), "battery": axes("battery"),
            "mode": "mode" in channels}


def _missing(present: dict[str, Any]) -> list[str]:
    out = [k for k in ("position", "attitude", "onboard_attitude", "mode") if not present[k]]
    out += [f"gyro {a}" for a in "xyz" if a not in present["gyro"]]
    if not present["accel"]:
        out.append("accel")
    elif len(present["accel"]) < 3:
        out += [f"accel {a}" for a in "xyz" if a not in present["accel"]]
    if "voltage" not in present["battery"]:
        out.append("battery")
    return out


def import_log(source_path: str, mapping: Mapping, out: str | None, *, resample: str = "keep",
               trim: str = "free-flight", require: tuple[str, ...] = ()) -> ImportResult:
    """Import ``source_path`` with ``mapping`` into the recording ``out`` (None: dry run).

    Parameters
    ----------
    resample : str
        ``keep`` (the source's stamps) or ``uniform:RATE_HZ``.
    trim : str
        ``free-flight`` (the mapping's rule) or ``none``.
    require : tuple of str
        Channels that must be present even though the mapping lists them as optional.

    Raises
    ------
    ImportFailure
        For every bad input, with a one-line message naming it.
    """
    if trim not in ("free-flight", "none"):
        raise ImportFailure(f"--trim {trim}: expected 'free-flight' or 'none'")
    rate = parse_resample(resample)
    if out is not None and Path(out).exists() and (not Path(out).is_dir() or any(Path(out).iterdir())):
        raise ImportFailure(f"{out}: exists; a recording is never overwritten")
    source = open_source(source_path, mapping)
    optional = tuple(c for c in mapping.optional if c not in require)
    channels, problems = resolve_channels(source, mapping, optional)
    problems = source.problems + problems
    line = analyse(channels, mapping, trim)
    if not line.kept:
        raise ImportFailure(f"{source_path}: nothing to import: no span satisfies the free-flight "
                            f"rule ({line.rule.split(';')[0]}); --trim none imports the whole log")
    samples = build_samples(channels, mapping, line, rate)
    counts = {t: len(s) for t, s in samples.items()}
    present = channels_present(channels, mapping)
    p = Path(source_path)
    meta: dict[str, Any] = {
        "source_file": source_path,
        "source_sha256": _sha256(p),
        "source_format": mapping.format,
        "importer": f"thor-import (thor_msgs_py {_version()})",
        "imported_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "mapping": mapping.raw,
        "mapping_file": mapping.source,
        "vehicle": mapping.vehicle,
        "resampling": ({"policy": "keep", "what": "source stamps kept, no resampling"} if rate is None
                       else {"policy": f"uniform:{rate:g}", "rate_hz": rate,
                             "what": "resampled inside kept spans only, linear for positions, "
                                     "commands, rates and battery, slerp for attitudes, never "
                                     "across a gap; mode held"}),
        "gaps": {"rule": line.gap_rule,
                 "spans": [[a, b] for a, b in line.gaps],
                 "per_stream": {s: [[a, b] for a, b in st.gaps] for s, st in line.streams.items()}},
        "jitter": {s: st.as_dict() for s, st in line.streams.items()},
        "trimmed": [[a, b, why] for a, b, why in line.trimmed],
        "kept": [[a, b] for a, b in line.kept],
        "trim_rule": line.rule,
        "log_s": line.log_s,
        "kept_s": line.kept_s,
        "channels": present,
        "missing": _missing(present),
        "fields_used": {name: ch.used for name, ch in channels.items()},
        "topics": counts,
        "problems": problems,
    }
    meta["summary"] = format_summary(source_path, out, meta, line)
    if out is not None:
        _write(out, samples, meta)
    return ImportResult(source_path, out or "", meta, line, counts)


def _write(out: str, samples: dict[str, list[Sample]], meta: dict[str, Any]) -> None:
    merged = sorted(((s.stamp_ns, k, topic, s) for topic, ss in samples.items()
                     for k, s in enumerate(ss)), key=lambda x: (x[0], x[1]))
    try:
        with RecordingWriter(out) as rec:
            for _t, _k, topic, s in merged:
                rec.write(topic, s)
            write_import_metadata(rec, meta)
    except FileExistsError as exc:
        raise ImportFailure(f"{out}: {exc}") from None
    except ValueError as exc:  # a stamp the wire cannot hold (negative, beyond int32 s)
        raise ImportFailure(f"{out}: cannot write the recording ({exc})") from None


def _fmt_ms(x: float | None) -> str:
    return "-" if x is None else f"{1e3 * x:.1f}"


def format_summary(source: str, out: str | None, meta: dict[str, Any], line: Timeline) -> str:
    """The import summary ``thor-import`` prints (and stores as ``summary``)."""
    lines = [f"thor-import {source} -> {out or '(dry run)'}",
             f"  format {meta['source_format']}, vehicle {meta['vehicle']}, mapping {meta['mapping_file']}",
             "  streams:",
             f"    {'stream':28s} {'samples':>8s} {'rate Hz':>8s} {'median ms':>9s} {'p1 ms':>6s} "
             f"{'p99 ms':>7s} {'max ms':>7s} {'jitter':>7s} {'gaps':>5s}"]
    for s, d in meta["jitter"].items():
        rate = "-" if d["rate_hz"] is None else f"{d['rate_hz']:.1f}"
        lines.append(f"    {s:28s} {d['samples']:8d} {rate:>8s} {_fmt_ms(d['median_s']):>9s} "
                     f"{_fmt_ms(d['p1_s']):>6s} {_fmt_ms(d['p99_s']):>7s} {_fmt_ms(d['max_s']):>7s} "
                     f"{d['jitter_intervals']:7d} {d['gaps']:5d}")
    lines.append(f"  gap rule: {meta['gaps']['rule']}")
    lines.append(f"  log {line.log_s:.1f} s ({line.log_span[0]:.3f}..{line.log_span[1]:.3f} s); "
                 f"kept {line.kept_s:.1f} s in {len(line.kept)} span(s); trimmed "
                 f"{line.log_s - line.kept_s:.1f} s in {len(line.trimmed)} span(s)")
    lines.append(f"  trim rule: {line.rule}")
    by_reason: dict[str, list[float]] = {}
    for a, b, why in line.trimmed:
        by_reason.setdefault(why, []).append(b - a)
    for why, lens in sorted(by_reason.items(), key=lambda kv: -sum(kv[1])):
        lines.append(f"    trimmed {sum(lens):6.1f} s in {len(lens):3d} span(s): {why}")
    ch = meta["channels"]
    have = [k for k in ("position", "attitude", "onboard_attitude", "mode") if ch[k]]
    for k in ("gyro", "accel", "battery"):
        if ch[k]:
            have.append(f"{k} ({', '.join(ch[k])})")
    have.append(f"command ({', '.join(ch['command'])})")
    lines.append(f"  channels: {', '.join(have)}")
    lines.append(f"  missing: {', '.join(meta['missing']) or 'nothing'}")
    lines.append("  topics: " + ", ".join(f"{t} {n}" for t, n in meta["topics"].items()))
    lines.append(f"  resampling: {meta['resampling']['policy']}")
    for p in meta["problems"]:
        lines.append(f"  note: {p}")
    return "\n".join(lines)
