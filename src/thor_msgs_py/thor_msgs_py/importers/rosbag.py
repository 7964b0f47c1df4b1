"""ROS 2 bags of other stacks: a rosbag2 folder (MCAP or sqlite3 storage) or a bare MCAP.

Foreign schemas are decoded from the bag itself: MCAP files through the mcap reader and
mcap-ros2-support's dynamic decoder (the ros2msg schema text in the file), sqlite3 bags
through rosbags' AnyReader (the definitions the bag stores). A stream is a topic; fields
are message paths: ``pose.position.x``, ``position[2]``, ``q[0]``, and for a JointState
``position[name=esc_left]`` (the element of ``position`` at the index of ``esc_left`` in
``name``, looked up in every message).

Stamps (mapping ``time.stamp``): ``source`` (default) takes ``header.stamp`` if the message
has a header, else a PX4 ``timestamp_sample`` / ``timestamp`` field (µs, the PX4 clock),
else the bag's receive (log) time; ``log`` takes the receive time for every topic (one
clock for all, at the cost of transport delay).
"""
from __future__ import annotations

import dataclasses
import re
from pathlib import Path
from typing import Any

import numpy as np
import yaml  # type: ignore[import-untyped]

from thor_msgs_py.importers.base import Source
from thor_msgs_py.importers.mapping import FieldSpec, ImportFailure

_STEP = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[(?:\d+|name=[^\]]+)\])*)")


def _children(msg: Any) -> list[str] | None:
    if hasattr(msg, "__slots__") and not isinstance(msg, (str, bytes)):
        return [s for s in msg.__slots__ if not s.startswith("_")]
    if dataclasses.is_dataclass(msg):
        return [f.name for f in dataclasses.fields(msg)]
    return None


def get_path(msg: Any, path: str) -> Any:
    """The value at ``path`` (``a.b[2].c``) in a decoded message; KeyError if absent."""
    cur = msg
    for part in path.split("."):
        m = _STEP.fullmatch(part)
        if m is None:
            raise KeyError(path)
        names = _children(cur)
        if names is None or m.group(1) not in names:
            raise KeyError(path)
        parent, cur = cur, getattr(cur, m.group(1))
        for i in re.findall(r"\[([^\]]+)\]", m.group(2)):
            try:
                if i.startswith("name="):  # a JointState element by its name
                    i = str(list(getattr(parent, "name")).index(i[5:]))
                cur = cur[int(i)]
            except (IndexError, TypeError, ValueError, AttributeError):
                raise KeyError(path) from None
    return cur


def flat_paths(msg: Any, prefix: str = "", depth: int = 0) -> list[str]:
    """Every leaf path of a decoded message (arrays shown as ``name[n]``)."""
    names = _children(msg)
    if names is None or depth > 6:
        return [prefix[:-1]]
    out: list[str] = []
    for name in names:
        value = getattr(msg, name)
        if _children(value) is not None:
            out += flat_paths(value, f"{prefix}{name}.", depth + 1)
        elif isinstance(value, (list, tuple, np.ndarray)) and not isinstance(value, (str, bytes)):
            out.append(f"{prefix}{name}[{len(value)}]")
        else:
            out.append(f"{prefix}{name}")
    return out


def _stamp_ns(msg: Any, log_ns: int) -> int:
    try:
        st = get_path(msg, "header.stamp")
        return int(st.sec) * 1_000_000_000 + int(st.nanosec)
    except KeyError:
        pass
    for name in ("timestamp_sample", "timestamp"):
        try:
            return int(get_path(msg, name)) * 1000  # px4_msgs: µs
        except (KeyError, TypeError, ValueError):
            continue
    return log_ns


class RosBagSource(Source):
    format = "ros2bag"

    def __init__(self, path: str, topics: set[str], stamp: str) -> None:
        super().__init__(path)
        self.stamp = stamp
        self.messages: dict[str, list[tuple[int, Any]]] = {}
        self.types: dict[str, str] = {}
        p = Path(path)
        if p.is_dir():
            self._read_folder(p, topics)
        else:
            self._read_mcap([p], topics)

    # -- reading -------------------------------------------------------------------------
    def _read_folder(self, folder: Path, topics: set[str]) -> None:
        meta = folder / "metadata.yaml"
        if not meta.is_file():
            files = sorted(folder.glob("*.mcap"))
            if not files:
                raise ImportFailure(f"{folder}: a folder without metadata.yaml or .mcap files is "
                                    "not a rosbag2 bag")
            self.problems.append("no metadata.yaml: reading the .mcap files of the folder")
            self._read_mcap(files, topics)
            return
        try:
            info = yaml.safe_load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
            storage = info.get("storage_identifier", "")
            names = list(info.get("relative_file_paths") or [])
        except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError) as exc:
            raise ImportFailure(f"{meta}: not rosbag2 metadata ({exc})") from None
        if storage == "mcap":
            self._read_mcap([folder / Path(n).name for n in names], topics)
        elif storage == "sqlite3":
            self._read_anyreader(folder, topics)
        else:
            raise ImportFailure(f"{meta}: storage {storage!r} is not supported (mcap, sqlite3)")

    def _read_mcap(self, files: list[Path], topics: set[str]) -> None:
        from mcap.exceptions import McapError
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory

        for f in files:
            try:
                with open(f, "rb") as stream:
                    reader = make_reader(stream, decoder_factories=[DecoderFactory()])
                    for _schema, channel, message, decoded in reader.iter_decoded_messages(
                            topics=sorted(topics) if topics else None):
                        self.types.setdefault(channel.topic, _schema.name if _schema else "")
                        self.messages.setdefault(channel.topic, []).append((message.log_time, decoded))
                    summary = reader.get_summary()
                    if summary is not None:
                        for ch in summary.channels.values():
                            sch = summary.schemas.get(ch.schema_id)
                            self.types.setdefault(ch.topic, sch.name if sch else "")
            except FileNotFoundError:
                raise ImportFailure(f"{f}: listed in the bag's metadata.yaml but missing") from None
            except (McapError, OSError, ValueError, KeyError, IndexError, TypeError) as exc:
                raise ImportFailure(f"{f}: cannot read the MCAP file ({type(exc).__name__}: {exc})") from None

    def _read_anyreader(self, folder: Path, topics: set[str]) -> None:
        from rosbags.highlevel import AnyReader

        try:
            with AnyReader([folder]) as reader:
                for c in reader.connections:
                    self.types.setdefault(c.topic, c.msgtype)
                conns = [c for c in reader.connections if not topics or c.topic in topics]
                for conn, log_ns, raw in reader.messages(connections=conns):
                    self.messages.setdefault(conn.topic, []).append(
                        (log_ns, reader.deserialize(raw, conn.msgtype)))
        except Exception as exc:  # rosbags raises many types; all mean "cannot read"
            raise ImportFailure(f"{folder}: cannot read the rosbag2 bag ({type(exc).__name__}: {exc})") from None

    # -- Source ----------------------------------------------------------------------------
    def streams(self) -> list[str]:
        return sorted(self.types)

    def fields(self, stream: str) -> list[str]:
        msgs = self.messages.get(stream)
        if not msgs:
            return [f"(no messages on {stream})"]
        return flat_paths(msgs[0][1])

    def _stamps(self, stream: str) -> np.ndarray:
        msgs = self.messages[stream]
        if self.stamp == "log":
            return np.array([log for log, _ in msgs], dtype=np.int64)
        return np.array([_stamp_ns(m, log) for log, m in msgs], dtype=np.int64)

    def _raw(self, spec: FieldSpec) -> tuple[np.ndarray, np.ndarray] | None:
        msgs = self.messages.get(self.stream_of(spec))
        if not msgs:
            return None
        path = spec.field + "".join(f"[{i}]" for i in spec.index)
        try:
            values = [get_path(m, path) for _, m in msgs]
        except KeyError:
            return None
        try:
            v = np.array(values, dtype=np.float64)
        except (TypeError, ValueError):
            v = np.array([str(x) for x in values])
        t = self._stamps(self.stream_of(spec))
        order = np.argsort(t, kind="stable")
        return t[order], v[order]
