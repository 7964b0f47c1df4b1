"""THOR recordings: rosbag2-compatible MCAP, written and read without ROS.

A recording is a rosbag2 folder (``metadata.yaml`` + ``<name>_0.mcap``) or a bare
``.mcap`` file (../shared/INTERFACES.md). The MCAP uses profile ``ros2``, message encoding
``cdr`` and schema encoding ``ros2msg``, zstd-compressed chunks with message and chunk
indexes, so that rosbags, the ``mcap`` Python reader, Foxglove and PlotJuggler open it.

Writing: :class:`RecordingWriter`. Each chunk goes to the OS as soon as it is complete,
followed by an interim summary and footer (rewritten after the next chunk), and a folder's
``metadata.yaml`` is written at the start and kept up to date: a writer that dies without
:meth:`RecordingWriter.close` (SIGKILL) leaves a recording that foreign readers (rosbags,
the indexed ``mcap`` reader) open as it is, holding every chunk it finished. Such a file
lacks the closing record, so this module's readers report it as truncated and
:func:`recover` rewrites it closed.

Reading: :func:`read_recording` returns per-topic numpy arrays (:class:`Recording`);
:func:`iter_raw` yields raw CDR messages in log-time order, for a player. Both accept a
folder or a bare file, read a truncated MCAP up to its last complete chunk (with a
:class:`RecordingWarning`), and raise :class:`RecordingError` naming the file for anything
they cannot read. The reader is this module's own: it scans the file linearly, so it
needs no summary section and works the same on complete and truncated files.

Nothing here imports rclpy.
"""
from __future__ import annotations

import bisect
import functools
import json
import math
import mmap
import os
import re
import struct
import time
import warnings
import zlib
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Final, Union, cast

import numpy as np
import yaml  # type: ignore[import-untyped]
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.records import Channel as McapChannel
from mcap.records import ChunkIndex as McapChunkIndex
from mcap.opcode import Opcode as McapOpcode
from mcap.records import DataEnd as McapDataEnd
from mcap.records import MessageIndex as McapMessageIndex
from mcap.records import Schema as McapSchema
from mcap.records import Statistics as McapStatistics
from mcap.records import SummaryOffset as McapSummaryOffset
from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter

from thor_msgs_py.topics_ext import EXT_TOPIC_TYPES as _EXT_TOPIC_TYPES
from thor_msgs_py import cdr
from thor_msgs_py.cdr import RecordingError
from thor_msgs_py.names import (
    ACTUATOR_NAMES,
    REQUIRED_TOPICS,
    TOPIC_ACTUATORS,
    TOPIC_GROUND_TRUTH,
    TOPIC_IMU,
    TOPIC_MAG,
    TOPIC_MOCAP_POSE,
    TOPIC_MODE,
    TOPIC_TYPES,
)
from thor_msgs_py.samples import Sample

__all__ = [
    "DEFAULT_CHUNK_SIZE", "METADATA_FILE", "ActuatorSeries", "GroundTruthSeries", "ImuSeries",
    "MagSeries", "ModeSeries", "PoseSeries", "Recording", "RecordingError", "RecordingWarning",
    "RecordingWriter", "RecoveryReport", "iter_raw", "read_recording", "recover",
    "IMPORT_METADATA_NAME", "read_import_metadata", "write_import_metadata",
]

PathLike = Union[str, "os.PathLike[str]"]

DEFAULT_CHUNK_SIZE: Final = 1024 * 1024
"""Uncompressed bytes per MCAP chunk (the mcap library's default). A writer that dies
loses at most the chunk it was building."""
METADATA_FILE: Final = "metadata.yaml"
ROSBAG2_VERSION: Final = 9  # metadata.yaml version of rosbag2 in Jazzy
ROS_DISTRO: Final = "jazzy"
#: MCAP header ``library`` of this writer. Files with this library end in a Metadata record
#: named :data:`CLOSED_RECORD` when closed; one without it was not closed by its writer.
_LIBRARY: Final = "thor_msgs_py.recording/2"
CLOSED_RECORD: Final = "thor_recording_closed"


class RecordingWarning(UserWarning):
    """Something in a recording was skipped or is missing; reading went on."""


# =======================================================================================
# Writing


class _WriteThrough:
    """A file sink without a user-space buffer.

    The MCAP writer hands over whole records (a chunk at a time), so writing them straight
    to the OS costs a few system calls per chunk and means a killed process leaves every
    finished chunk in the file. (Given a raw file, mcap would wrap it in a BufferedWriter.)
    """

    def __init__(self, path: Path) -> None:
        self._raw = open(path, "xb", buffering=0)  # "x": never overwrite a recording
        self._pos = 0

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        while view:
            written = self._raw.write(view)
            view = view[written:]
        self._pos += len(data)
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        """Nothing is buffered here."""

    def close(self) -> None:
        self._raw.close()


class _CheckpointSink:
    """The writer's file: records are held until :meth:`commit` writes them at the end of
    what is committed, followed by a ``tail`` (an interim summary and footer) that the next
    commit overwrites.

    One ``pwrite`` per commit: at every moment but during that system call the file is a
    complete MCAP (the tail makes it one). :meth:`tell` is the position the MCAP writer
    sees: committed bytes plus those held.
    """

    def __init__(self, path: Path) -> None:
        self._raw = open(path, "xb", buffering=0)  # "x": never overwrite a recording
        self._fd = self._raw.fileno()
        self.committed = 0  # bytes of records on disk (the tail after them is not counted)
        self._held: list[bytes] = []
        self._held_bytes = 0
        self._end = 0  # the file's length

    @property
    def holding(self) -> bool:
        """Whether records wait for :meth:`commit`."""
        return self._held_bytes > 0

    def held(self) -> bytes:
        """The records waiting for :meth:`commit`, as one block."""
        if len(self._held) > 1:
            self._held = [b"".join(self._held)]
        return self._held[0] if self._held else b""

    def write(self, data: bytes) -> int:
        if data:
            self._held.append(bytes(data))
            self._held_bytes += len(data)
        return len(data)

    def tell(self) -> int:
        return self.committed + self._held_bytes

    def flush(self) -> None:
        """Records are written by :meth:`commit`."""

    def commit(self, tail: bytes = b"") -> None:
        """Write the held records at the committed end, then ``tail``; cut what is beyond."""
        data = self.held() + tail
        view, at = memoryview(data), self.committed
        while view:
            written = os.pwrite(self._fd, view, at)
            view, at = view[written:], at + written
        self.committed += self._held_bytes
        self._held, self._held_bytes = [], 0
        end = self.committed + len(tail)
        if end < self._end:
            os.ftruncate(self._fd, end)
        self._end = end

    def close(self) -> None:
        try:
            self.commit()
        finally:
            self._raw.close()


class _InterimSummary:
    """The summary section of what a :class:`_CheckpointSink` has committed, as the MCAP
    writer would write it at the end: schemas, channels, statistics and chunk indexes of
    the committed chunks (read back from the committed records), summary offsets."""

    def __init__(self) -> None:
        self.schema_records = bytearray()
        self.channel_records = bytearray()
        self.chunk_index_records = bytearray()
        self.channel_topics: dict[int, str] = {}
        self.channel_counts: dict[int, int] = {}
        self.message_count = 0
        self.chunk_count = 0
        self.start_ns = 0
        self.end_ns = 0
        self._schemas = 0

    def add_schema(self, schema_id: int, name: str, encoding: str, data: bytes) -> None:
        self.schema_records += _record(McapSchema(id=schema_id, name=name, encoding=encoding, data=data))
        self._schemas += 1

    def add_channel(self, channel_id: int, schema_id: int, topic: str, encoding: str,
                    metadata: dict[str, str]) -> None:
        self.channel_records += _record(McapChannel(id=channel_id, topic=topic, message_encoding=encoding,
                                                    metadata=metadata, schema_id=schema_id))
        self.channel_topics[channel_id] = topic

    def add_committed(self, records: bytes, offset: int) -> None:
        """Index the chunks among ``records``, which start at file offset ``offset``."""
        pos, size = (len(_MAGIC) if offset == 0 and records[:len(_MAGIC)] == _MAGIC else 0), len(records)
        chunk: dict[str, Any] | None = None
        chunks: list[dict[str, Any]] = []
        while pos + _RECORD.size <= size:
            op, length = _RECORD.unpack_from(records, pos)
            body = pos + _RECORD.size
            if op == _OP_CHUNK:
                start_ns, end_ns, usize, _crc = _CHUNK_HEAD.unpack_from(records, body)
                compression, after = _read_str(records, body + _CHUNK_HEAD.size)
                (compressed,) = _U64.unpack_from(records, after)
                chunk = {"message_start_time": start_ns, "message_end_time": end_ns,
                         "chunk_start_offset": offset + pos, "chunk_length": _RECORD.size + length,
                         "message_index_offsets": {}, "message_index_length": 0,
                         "compression": compression, "compressed_size": compressed,
                         "uncompressed_size": usize}
                chunks.append(chunk)
            elif op == _OP_MESSAGE_INDEX and chunk is not None:
                (channel_id,) = _U16.unpack_from(records, body)
                (entries_bytes,) = _U32.unpack_from(records, body + 2)
                chunk["message_index_offsets"][channel_id] = offset + pos
                chunk["message_index_length"] += _RECORD.size + length
                n = entries_bytes // 16
                self.channel_counts[channel_id] = self.channel_counts.get(channel_id, 0) + n
                self.message_count += n
            else:
                chunk = None
            pos = body + length
        for c in chunks:
            self.chunk_index_records += _record(McapChunkIndex(**c))
            if self.chunk_count == 0:
                self.start_ns, self.end_ns = c["message_start_time"], c["message_end_time"]
            else:
                self.start_ns = min(self.start_ns, c["message_start_time"])
                self.end_ns = max(self.end_ns, c["message_end_time"])
            self.chunk_count += 1

    def tail(self, data_end_at: int) -> bytes:
        """DataEnd, summary, summary offsets, footer and magic for a data section ending at
        ``data_end_at``."""
        data_end = _record(McapDataEnd(data_section_crc=0))
        summary_start = data_end_at + len(data_end)
        stats = _record(McapStatistics(
            message_count=self.message_count, schema_count=self._schemas,
            channel_count=len(self.channel_topics), attachment_count=0, metadata_count=0,
            chunk_count=self.chunk_count, message_start_time=self.start_ns,
            message_end_time=self.end_ns, channel_message_counts=dict(self.channel_counts)))
        groups = ((_OP_SCHEMA, bytes(self.schema_records)), (_OP_CHANNEL, bytes(self.channel_records)),
                  (_OP_STATISTICS, stats), (_OP_CHUNK_INDEX, bytes(self.chunk_index_records)))
        offsets, at = [], summary_start
        for opcode, block in groups:
            offsets.append(_record(McapSummaryOffset(group_opcode=opcode, group_start=at,
                                                     group_length=len(block))))
            at += len(block)
        summary = b"".join(block for _op, block in groups) + b"".join(offsets)
        offsets_start = at
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", _OP_FOOTER, 20, summary_start, offsets_start), crc)
        footer = _FOOTER.pack(_OP_FOOTER, 20, summary_start, offsets_start, crc)
        return data_end + summary + footer + _MAGIC


def _record(record: Any) -> bytes:
    """The bytes of one mcap.records record."""
    builder = RecordBuilder()
    record.write(builder)
    return bytes(builder.end())


@dataclass(slots=True)
class _Topic:
    """A registered channel and what the writer knows about it."""

    channel_id: int
    type_name: str
    type_hash: str
    encoder: Callable[[Any], bytes] | None  # for the sample class below, if any
    sample_cls: type | None
    count: int = 0
    first_ns: int = 0
    last_ns: int = 0


@functools.lru_cache(maxsize=1)
def _jazzy_typestore() -> Any:
    # Imported on first use only: building the store takes ~0.2 s and only types this
    # package does not encode itself need it.
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _type_info(type_name: str, msgdef: str | None) -> tuple[str, str]:
    """Return (ros2msg schema text, RIHS01 hash or '') for ``type_name``."""
    if msgdef is None and type_name in cdr.MSGDEFS:
        return cdr.MSGDEFS[type_name], cdr.TYPE_HASHES[type_name]
    from rosbags.typesys.base import TypesysError

    store = _jazzy_typestore()
    try:
        type_hash = store.hash_rihs01(type_name)
    except KeyError:
        type_hash = ""
    if msgdef is not None:
        return msgdef, type_hash
    try:
        return store.generate_msgdef(type_name, ros_version=2)[0], type_hash
    except TypesysError:
        raise ValueError(f"unknown message type {type_name!r}: it is not a ROS 2 Jazzy type, "
                         "pass its definition as msgdef=") from None


def _check_log_time(log_time_ns: int) -> None:
    if log_time_ns < 0:
        raise ValueError(f"log time {log_time_ns} ns is negative; MCAP times are unsigned")


def _check_topic_type(topic: str, type_name: str) -> None:
    expected = TOPIC_TYPES.get(topic)
    if expected is not None and expected != type_name:
        raise ValueError(f"topic {topic} carries {expected} (names.TOPIC_TYPES), not {type_name}")


class RecordingWriter:
    """Write a recording: a rosbag2 folder (default) or a bare ``.mcap`` file.

    Parameters
    ----------
    path : str or os.PathLike
        The folder to create (``path/<name>_0.mcap`` + ``path/metadata.yaml``), or, with
        ``bare=True`` or a name ending in ``.mcap``, the MCAP file to create. An existing
        file, or a non-empty existing folder, is never overwritten (FileExistsError).
    bare : bool
        Write just the MCAP file at ``path``.
    chunk_size : int
        Uncompressed bytes per chunk. Smaller chunks lose less if the process dies, and
        compress less well.

    Notes
    -----
    Use as a context manager, or call :meth:`close`: closing writes the MCAP summary and
    ``metadata.yaml``. Not thread-safe. Log times are ns on the same clock as the stamps
    (sim time in simulation); the MCAP ``publish_time`` is the log time and ``sequence``
    counts the messages of each topic.

    Examples
    --------
    >>> with RecordingWriter(tmp / "hover") as rec:                      # doctest: +SKIP
    ...     rec.write(names.TOPIC_IMU, ImuSample(0, (0, 0, 0), (0, 0, 9.81)))
    """

    def __init__(self, path: PathLike, *, bare: bool = False,
                 chunk_size: int = DEFAULT_CHUNK_SIZE, chunk_max_age_s: float | None = None,
                 metadata_period_s: float = 1.0) -> None:
        if chunk_size <= 0:
            raise ValueError(f"chunk_size must be positive, got {chunk_size}")
        if chunk_max_age_s is not None and not chunk_max_age_s > 0:
            raise ValueError(f"chunk_max_age_s must be positive or None, got {chunk_max_age_s}")
        self._path = Path(path)
        self._bare = bare or self._path.suffix == ".mcap"
        if self._bare:
            self._folder: Path | None = None
            self._mcap_path = self._path
            self._path.parent.mkdir(parents=True, exist_ok=True)
        else:
            self._folder = self._path
            if self._folder.exists() and (not self._folder.is_dir() or any(self._folder.iterdir())):
                raise FileExistsError(f"{self._folder}: exists and is not an empty folder; "
                                      "a recording is never overwritten")
            self._folder.mkdir(parents=True, exist_ok=True)
            self._mcap_path = self._folder / f"{self._folder.name}_0.mcap"
        self._sink = _CheckpointSink(self._mcap_path)
        self._mcap: McapWriter | None = McapWriter(
            cast(IO[bytes], self._sink), chunk_size=chunk_size, compression=CompressionType.ZSTD,
            index_types=IndexType.ALL)
        self._mcap.start(profile="ros2", library=_LIBRARY)
        self._topics: dict[str, _Topic] = {}
        self._schema_ids: dict[str, int] = {}
        self._count = 0
        self._custom_data: dict[str, str] = {}  # metadata.yaml custom_data (write_import_metadata)
        self._interim = _InterimSummary()
        self._chunk_max_age_s = chunk_max_age_s
        self._chunk_opened: float | None = None  # monotonic time of the open chunk's first message
        self._metadata_period_s = metadata_period_s
        self._metadata_at = -math.inf
        self._checkpoint(metadata=True)  # a valid, empty recording from the start

    # -- properties -------------------------------------------------------------------
    @property
    def path(self) -> Path:
        """The recording: the folder, or the bare MCAP file."""
        return self._path

    @property
    def mcap_path(self) -> Path:
        """The MCAP file being written."""
        return self._mcap_path

    @property
    def message_count(self) -> int:
        """Messages written so far, all topics."""
        return self._count

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has run."""
        return self._mcap is None

    # -- writing ----------------------------------------------------------------------
    def write(self, topic: str, sample: Sample, log_time_ns: int | None = None) -> None:
        """Encode ``sample`` and write it on ``topic``.

        Parameters
        ----------
        topic : str
            Topic name, normally a ``names.TOPIC_*`` constant. A topic of
            ``names.TOPIC_TYPES`` must get the sample class of its type; another topic
            takes the type of the first sample written on it.
        sample : Sample
            Any sample of :mod:`thor_msgs_py.samples`.
        log_time_ns : int, optional
            MCAP log time, ns; defaults to ``sample.stamp_ns``.

        Raises
        ------
        ValueError
            If the writer is closed, the sample does not match the topic's type, or a
            value does not fit its wire type.
        TypeError
            If ``sample`` is not a sample.
        """
        entry = self._topics.get(topic)
        if entry is None or entry.sample_cls is not type(sample):
            entry = self._topic_for_sample(topic, sample, log_time_ns)
        assert entry.encoder is not None
        self._add(entry, sample.stamp_ns if log_time_ns is None else log_time_ns,
                  entry.encoder(sample))

    def write_raw(self, topic: str, type_name: str, log_time_ns: int, payload: bytes, *,
                  msgdef: str | None = None) -> None:
        """Write an already-encoded CDR message.

        Parameters
        ----------
        topic : str
            Topic name.
        type_name : str
            ROS type, e.g. ``"sensor_msgs/msg/BatteryState"``.
        log_time_ns : int
            MCAP log time, ns.
        payload : bytes
            CDR payload including the 4-byte encapsulation header.
        msgdef : str, optional
            ros2msg schema text, for a type that is neither encoded by
            :mod:`thor_msgs_py.cdr` nor a ROS 2 Jazzy type (looked up with rosbags).

        Raises
        ------
        ValueError
            If the writer is closed, the type is unknown and no ``msgdef`` is given, or
            the topic already carries another type.
        """
        entry = self._topics.get(topic)
        if entry is None:
            _check_log_time(log_time_ns)
            entry = self._register(topic, type_name, None, msgdef)
        elif entry.type_name != type_name:
            raise ValueError(f"topic {topic} carries {entry.type_name} in {self._mcap_path}, "
                             f"not {type_name}")
        self._add(entry, log_time_ns, payload)

    def flush(self) -> None:
        """Finish the chunk being built and hand it to the OS (costs compression ratio)."""
        self._require_open().flush()
        self._checkpoint()

    def flush_if_older(self, max_age_s: float | None = None) -> bool:
        """:meth:`flush` if the chunk being built holds a message older than ``max_age_s``
        (default: the writer's ``chunk_max_age_s``) of wall time; whether it did."""
        age = self._chunk_max_age_s if max_age_s is None else max_age_s
        if age is None or self._chunk_opened is None or self._mcap is None:
            return False
        if time.monotonic() - self._chunk_opened < age:
            return False
        self.flush()
        return True

    def close(self) -> None:
        """Finish the MCAP (closing record, summary, footer) and, for a folder, write
        ``metadata.yaml``.

        Idempotent.
        """
        if self._mcap is None:
            return
        writer, self._mcap = self._mcap, None
        try:
            writer.add_metadata(CLOSED_RECORD, {"library": _LIBRARY, "messages": str(self._count)})
            writer.finish()
        finally:
            self._sink.close()
        if self._folder is not None:
            _write_metadata(self._folder, [_FileSummary(
                name=self._mcap_path.name,
                topics={t: [e.type_name, e.type_hash, e.count] for t, e in self._topics.items()},
                message_count=self._count,
                start_ns=min((e.first_ns for e in self._topics.values() if e.count), default=0),
                end_ns=max((e.last_ns for e in self._topics.values() if e.count), default=0),
            )], custom_data=self._custom_data)

    def _checkpoint(self, metadata: bool = False) -> None:
        """Commit the records the MCAP writer has handed over (a finished chunk) with an
        interim summary after them; ``metadata.yaml`` too when ``metadata`` or when the
        last one is ``metadata_period_s`` old."""
        sink = self._sink
        if sink.holding:
            self._interim.add_committed(sink.held(), sink.committed)
            self._chunk_opened = None
        sink.commit(self._interim.tail(sink.tell()))
        now = time.monotonic()
        if self._folder is not None and (metadata or now - self._metadata_at >= self._metadata_period_s):
            self._metadata_at = now
            self._write_interim_metadata()

    def _write_interim_metadata(self) -> None:
        """``metadata.yaml`` of what is committed (topics known so far, committed counts)."""
        assert self._folder is not None
        interim = self._interim
        counts: dict[str, int] = {}
        for cid, topic in interim.channel_topics.items():
            counts[topic] = counts.get(topic, 0) + interim.channel_counts.get(cid, 0)
        _write_metadata(self._folder, [_FileSummary(
            name=self._mcap_path.name,
            topics={t: [e.type_name, e.type_hash, counts.get(t, 0)] for t, e in self._topics.items()},
            message_count=interim.message_count,
            start_ns=interim.start_ns if interim.message_count else 0,
            end_ns=interim.end_ns if interim.message_count else 0,
        )], custom_data=self._custom_data)

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc_info: object) -> None:
        # Also on an exception: what was recorded so far is kept, complete.
        self.close()

    # -- internals --------------------------------------------------------------------
    def _require_open(self) -> McapWriter:
        if self._mcap is None:
            raise ValueError(f"{self._mcap_path}: the recording writer is closed")
        return self._mcap

    def _topic_for_sample(self, topic: str, sample: Sample, log_time_ns: int | None) -> _Topic:
        cls = type(sample)
        try:
            type_name = cdr.SAMPLE_TYPE_NAMES[cls]
        except KeyError:
            raise TypeError(f"cannot record a {cls.__name__} on {topic}: not a sample "
                            "(use write_raw for encoded messages)") from None
        # Checked before a channel is registered for a message that is then refused.
        _check_log_time(sample.stamp_ns if log_time_ns is None else log_time_ns)
        entry = self._topics.get(topic)
        if entry is None:
            return self._register(topic, type_name, cls, None)
        if entry.type_name != type_name:
            raise ValueError(f"topic {topic} carries {entry.type_name} in {self._mcap_path}; "
                             f"a {cls.__name__} is a {type_name}")
        entry.sample_cls, entry.encoder = cls, cdr._ENCODERS[cls]
        return entry

    def _register(self, topic: str, type_name: str, sample_cls: type | None,
                  msgdef: str | None) -> _Topic:
        writer = self._require_open()
        _check_topic_type(topic, type_name)
        text, type_hash = _type_info(type_name, msgdef)
        schema_id = self._schema_ids.get(type_name)
        if schema_id is None:
            data = text.encode("utf-8")
            schema_id = writer.register_schema(type_name, "ros2msg", data)
            self._schema_ids[type_name] = schema_id
            self._interim.add_schema(schema_id, type_name, "ros2msg", data)
        metadata = {"offered_qos_profiles": ""}
        if type_hash:
            metadata["topic_type_hash"] = type_hash
        channel_id = writer.register_channel(topic, "cdr", schema_id, metadata)
        self._interim.add_channel(channel_id, schema_id, topic, "cdr", metadata)
        entry = _Topic(channel_id, type_name, type_hash,
                       cdr._ENCODERS[sample_cls] if sample_cls is not None else None, sample_cls)
        self._topics[topic] = entry
        if self._folder is not None:
            # rosbags reads the topics of metadata.yaml: a new one goes in before its messages.
            self._metadata_at = time.monotonic()
            self._write_interim_metadata()
        return entry

    def _add(self, entry: _Topic, log_time_ns: int, payload: bytes) -> None:
        writer = self._require_open()
        if log_time_ns < 0:
            _check_log_time(log_time_ns)
        if self._chunk_opened is None:
            self._chunk_opened = time.monotonic()
        add_message(writer, entry.channel_id, log_time_ns, payload, log_time_ns, entry.count)
        if self._sink.holding:  # the writer finished a chunk
            self._checkpoint()
        elif self._chunk_max_age_s is not None and time.monotonic() - self._chunk_opened > self._chunk_max_age_s:
            self.flush()
        if entry.count == 0:
            entry.first_ns = entry.last_ns = log_time_ns
        elif log_time_ns < entry.first_ns:
            entry.first_ns = log_time_ns
        elif log_time_ns > entry.last_ns:
            entry.last_ns = log_time_ns
        entry.count += 1
        self._count += 1


_MESSAGE_RECORD_HEAD = struct.Struct("<BQHIQQ")  # MCAP Message record: opcode, length, channel, sequence, 2 times
_MCAP_MESSAGE = 0x05


def add_message(writer: McapWriter, channel_id: int, log_time: int, data: bytes, publish_time: int,
                sequence: int) -> None:
    """``writer.add_message(channel_id, log_time, data, publish_time, sequence)`` in fewer steps.

    The mcap library (1.6.0) builds a ``Message`` record object and writes its fields one
    ``struct.pack`` and ``BytesIO.write`` at a time, then seeks back for the length: ~7 times a
    lockstep tick in the recorder. Here, for a chunked writer, the same statistics, chunk
    index entry and record bytes (one header pack and the payload) are written directly
    (tested byte for byte against ``add_message``); a writer without those internals (another
    mcap version, no chunking) goes through ``add_message`` itself.
    """
    chunk = getattr(writer, "_Writer__chunk_builder", None)
    stats = getattr(writer, "_Writer__statistics", None)
    buf = getattr(getattr(chunk, "record_writer", None), "_buffer", None)
    if chunk is None or stats is None or buf is None or not _FAST_MCAP:
        writer.add_message(channel_id, log_time, data, publish_time, sequence)
        return
    # McapWriter.add_message: the file's statistics
    if stats.message_count == 0:
        stats.message_start_time = log_time
    else:
        stats.message_start_time = min(log_time, stats.message_start_time)
    stats.message_end_time = max(log_time, stats.message_end_time)
    stats.channel_message_counts[channel_id] += 1
    stats.message_count += 1
    # ChunkBuilder.add_message: the chunk's times and message index, then Message.write
    if chunk.num_messages == 0:
        chunk.message_start_time = log_time
    else:
        chunk.message_start_time = min(chunk.message_start_time, log_time)
    chunk.message_end_time = max(chunk.message_end_time, log_time)
    index = chunk.message_indices.get(channel_id)
    if not index:
        index = chunk.message_indices[channel_id] = McapMessageIndex(channel_id=channel_id, records=[])
    index.records.append((log_time, buf.tell()))
    chunk.num_messages += 1
    buf.write(_MESSAGE_RECORD_HEAD.pack(_MCAP_MESSAGE, 22 + len(data), channel_id, sequence, log_time, publish_time))
    buf.write(data)
    writer._Writer__maybe_finalize_chunk()  # type: ignore[attr-defined]  # (mcap's McapWriter is class Writer)


def _fast_mcap_supported() -> bool:
    """Whether this mcap library is the one :func:`add_message` mirrors (its internals checked)."""
    import mcap

    return (getattr(mcap, "__version__", "") == "1.6.0" and hasattr(McapWriter, "_Writer__maybe_finalize_chunk")
            and int(McapOpcode.MESSAGE) == _MCAP_MESSAGE)


_FAST_MCAP = _fast_mcap_supported()


@dataclass
class _FileSummary:
    """What metadata.yaml says about one MCAP file."""

    name: str
    topics: dict[str, list[Any]]  # topic -> [type, type hash, count], in channel order
    message_count: int
    start_ns: int
    end_ns: int


def _write_metadata(folder: Path, files: list[_FileSummary],
                    custom_data: Mapping[str, str] | None = None) -> None:
    """Write ``folder/metadata.yaml`` as rosbag2 (version 9) does, atomically.

    ``custom_data`` is rosbag2's string -> string map (None or empty: ``custom_data: null``).
    """
    topics: dict[str, list[Any]] = {}
    for f in files:
        for topic, (type_name, type_hash, count) in f.topics.items():
            if topic in topics:
                topics[topic][2] += count
            else:
                topics[topic] = [type_name, type_hash, count]
    with_messages = [f for f in files if f.message_count]
    start = min((f.start_ns for f in with_messages), default=0)
    end = max((f.end_ns for f in with_messages), default=0)
    info = {
        "version": ROSBAG2_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": end - start},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(f.message_count for f in files),
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": topic,
                    "type": type_name,
                    "serialization_format": "cdr",
                    # Version 9 lists QoS profiles; none are known for a recording written
                    # outside ROS, and players then use their defaults.
                    "offered_qos_profiles": [],
                    "type_description_hash": type_hash,
                },
                "message_count": count,
            }
            for topic, (type_name, type_hash, count) in topics.items()
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f.name for f in files],
        "files": [
            {
                "path": f.name,
                "starting_time": {"nanoseconds_since_epoch": f.start_ns if f.message_count else 0},
                "duration": {"nanoseconds": f.end_ns - f.start_ns if f.message_count else 0},
                "message_count": f.message_count,
            }
            for f in files
        ],
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": ROS_DISTRO,
    }
    # libyaml's dumper where there is one: the same text, 5x faster (written during a flight)
    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
    text = yaml.dump({"rosbag2_bagfile_information": info}, Dumper=dumper, sort_keys=False,
                     default_flow_style=False)
    tmp = folder / (METADATA_FILE + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, folder / METADATA_FILE)


# =======================================================================================
# Provenance of an imported recording (docs/import.md, "metadata").

IMPORT_METADATA_NAME: Final = "thor_import"
"""Name of the MCAP metadata record, and the ``custom_data`` key in metadata.yaml."""
_JSON_KEYS: Final = "_json_keys"


def write_import_metadata(writer: RecordingWriter, metadata: Mapping[str, Any]) -> None:
    """Record the provenance of an imported recording in ``writer``'s recording.

    Written twice, as the import contract asks: as an MCAP metadata record named
    :data:`IMPORT_METADATA_NAME` (a string map: strings as they are, every other value as
    JSON, and the key ``_json_keys`` listing which those are), and, for a folder, in ``metadata.yaml`` under ``custom_data`` as one JSON string
    of the whole mapping (written when the writer closes). Call it once, before ``close``.

    Parameters
    ----------
    writer : RecordingWriter
        An open writer.
    metadata : mapping of str to JSON-serialisable values
        E.g. ``source_file``, ``mapping``, ``gaps``, ``channels``.

    Raises
    ------
    ValueError
        If the writer is closed, metadata was already written, or a value is not JSON.
    """
    mcap = writer._require_open()
    if IMPORT_METADATA_NAME in writer._custom_data:
        raise ValueError(f"{writer.mcap_path}: import metadata is written once")
    try:
        record = {str(k): v if isinstance(v, str) else json.dumps(v, allow_nan=False)
                  for k, v in metadata.items()}
        record[_JSON_KEYS] = json.dumps(sorted(str(k) for k, v in metadata.items()
                                               if not isinstance(v, str)))
        whole = json.dumps(dict(metadata), allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"import metadata is not JSON-serialisable: {exc}") from None
    mcap.add_metadata(IMPORT_METADATA_NAME, record)
    writer._custom_data[IMPORT_METADATA_NAME] = whole


def read_import_metadata(path: PathLike) -> dict[str, Any] | None:
    """The provenance of an imported recording, or None for one that was not imported.

    Parameters
    ----------
    path : str or os.PathLike
        A rosbag2 folder (read from ``metadata.yaml`` ``custom_data``, else from its MCAP
        files) or a bare MCAP file (its metadata record).

    Returns
    -------
    dict or None
        The mapping given to :func:`write_import_metadata`, structured values decoded.

    Raises
    ------
    RecordingError
        If there is no recording at ``path`` or its metadata cannot be read.
    """
    root = Path(path)
    problems: list[str] = []
    files = _resolve(root, problems)
    meta = root / METADATA_FILE
    if root.is_dir() and meta.is_file():
        try:
            info = yaml.safe_load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
            text = (info.get("custom_data") or {}).get(IMPORT_METADATA_NAME)
            if text is not None:
                value = json.loads(text)
                if not isinstance(value, dict):
                    raise ValueError("not a JSON object")
                return value
        except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError, ValueError) as exc:
            raise RecordingError(f"{meta}: custom_data {IMPORT_METADATA_NAME} cannot be read "
                                 f"({type(exc).__name__}: {exc})") from None
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    for f in files:
        try:
            with open(f, "rb") as stream:
                for record in make_reader(stream).iter_metadata():
                    if record.name == IMPORT_METADATA_NAME:
                        data = dict(record.metadata)
                        structured = set(json.loads(data.pop(_JSON_KEYS, "[]")))
                        return {k: json.loads(v) if k in structured else v for k, v in data.items()}
        except (OSError, McapError, struct.error, ValueError) as exc:
            raise RecordingError(f"{f}: metadata records cannot be read ({exc})") from None
    return None


# =======================================================================================
# Reading MCAP: a linear scan of the data section.

_MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 1, 2, 3, 4, 5, 6
_OP_MESSAGE_INDEX, _OP_CHUNK_INDEX, _OP_STATISTICS, _OP_METADATA = 7, 8, 0x0B, 0x0C
_OP_DATA_END = 0x0F
_RECORD = struct.Struct("<BQ")  # opcode, body length
_CHUNK_HEAD = struct.Struct("<QQQI")  # message start/end time, uncompressed size, crc
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary start, summary offset start, crc
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")

# A message as the reader passes it around: (log_time, order, channel_id, sequence,
# publish_time, payload). ``order`` makes the tuple sort by log time, then file order.
_Msg = tuple[int, int, int, int, int, bytes]


class _CorruptChunk(Exception):
    pass


def _read_str(buf: Any, pos: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, pos)
    pos += 4
    if pos + n > len(buf):
        raise ValueError("string runs past its record")
    return bytes(buf[pos:pos + n]).decode("utf-8"), pos + n


@dataclass(frozen=True, slots=True)
class _Chunk:
    offset: int  # of the chunk record
    start_ns: int
    end_ns: int
    uncompressed_size: int
    crc: int
    compression: str
    data_start: int
    data_length: int


@dataclass(frozen=True, slots=True)
class _Channel:
    topic: str
    schema_id: int
    type_name: str  # schema name; '' when there is no schema
    message_encoding: str
    schema_encoding: str
    metadata: dict[str, str]

    @property
    def decodable(self) -> bool:
        """Whether the messages are CDR with a ROS 2 schema."""
        return (self.message_encoding == "cdr" and bool(self.type_name)
                and self.schema_encoding in ("ros2msg", "ros2idl", "omgidl"))


class _McapFile:
    """One MCAP file opened for reading: its channels, its chunks, and any damage."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.profile = ""
        self.library = ""
        self.closed_by_writer = False  # the closing record of this module's writer is there
        self.truncated: str | None = None  # why reading stops early, if it does
        self.schemas: dict[int, tuple[str, str, bytes]] = {}  # id -> name, encoding, data
        self.channels: dict[int, _Channel] = {}
        self.chunks: list[_Chunk] = []
        self.loose: list[_Msg] = []  # messages outside chunks (unchunked files)
        self._order = 0
        try:
            size = path.stat().st_size
            with open(path, "rb") as f:
                if size < len(_MAGIC) or f.read(len(_MAGIC)) != _MAGIC:
                    kind = "an empty file" if size == 0 else "not an MCAP file (bad magic)"
                    raise RecordingError(f"{path}: {kind}")
                self._buf: Any = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        except OSError as exc:
            raise RecordingError(f"{path}: cannot read ({exc.strerror or exc})") from None
        try:
            self._scan()
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        buf, self._buf = getattr(self, "_buf", None), None
        if buf is not None:
            buf.close()

    def __enter__(self) -> _McapFile:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # -- pass 1: records of the data section ------------------------------------------
    def _scan(self) -> None:
        buf, size = self._buf, len(self._buf)
        pos = len(_MAGIC)
        reached_end = False
        if pos + _RECORD.size <= size:
            self._check_header(buf, pos, size)
        while pos + _RECORD.size <= size:
            op, length = _RECORD.unpack_from(buf, pos)
            body, end = pos + _RECORD.size, pos + _RECORD.size + length
            if end > size:
                self.truncated = (f"record at byte {pos} needs {length} bytes but the file "
                                  f"ends at {size}")
                break
            if op == 0:
                self.truncated = f"invalid record (opcode 0) at byte {pos}"
                break
            try:
                if op == _OP_HEADER:
                    self.profile, after = _read_str(buf, body)
                    self.library = _read_str(buf, after)[0]
                elif op == _OP_METADATA:
                    self.closed_by_writer |= _read_str(buf, body)[0] == CLOSED_RECORD
                elif op == _OP_CHUNK:
                    self.chunks.append(self._chunk_at(pos, body, end))
                elif op == _OP_MESSAGE:
                    self.loose.append(self._message(buf, body, end))
                elif op in (_OP_SCHEMA, _OP_CHANNEL):
                    self._register(op, buf, body)
            except (struct.error, ValueError) as exc:
                self.truncated = f"malformed record (opcode {op}) at byte {pos}: {exc}"
                break
            pos = end
            if op in (_OP_DATA_END, _OP_FOOTER):
                reached_end = True
                break
        else:
            self.truncated = (f"the file ends at byte {size} without a footer"
                              if pos == size else f"partial record header at byte {pos}")
        has_summary_channels = False
        if reached_end and self.truncated is None:
            footer = self._footer()
            if footer is None:
                self.truncated = "the summary section or footer is cut off (all data is there)"
            elif footer:
                has_summary_channels = self._read_summary(footer)
        if self.truncated is None and self.library == _LIBRARY and not self.closed_by_writer:
            self.truncated = ("its writer did not close it (killed?): every chunk it finished "
                              "is there, the messages after its last chunk are not")
        if self.chunks and not has_summary_channels:
            # No repeated channels to rely on: collect them from inside the chunks.
            for chunk in self.chunks:
                try:
                    self._chunk_records(chunk, want_messages=False)
                except _CorruptChunk:
                    pass  # reported when its messages are read

    def _check_header(self, buf: Any, pos: int, size: int) -> None:
        """The record after the magic must be a whole header: else this is not MCAP."""
        op, length = _RECORD.unpack_from(buf, pos)
        body, end = pos + _RECORD.size, pos + _RECORD.size + length
        try:
            if op != _OP_HEADER or end > size:
                raise ValueError
            _profile, after = _read_str(buf, body)
            _library, after = _read_str(buf, after)
            if after > end:
                raise ValueError
        except (struct.error, ValueError):
            raise RecordingError(f"{self.path}: not an MCAP file (the MCAP magic is not followed by "
                                 "a header record)") from None

    def _footer(self) -> int | None:
        """Summary start (0 = no summary), or None if the file does not end with a footer."""
        buf, size = self._buf, len(self._buf)
        if size < _FOOTER.size + 2 * len(_MAGIC) or buf[size - len(_MAGIC):] != _MAGIC:
            return None
        op, length, summary_start, _offsets, _crc = _FOOTER.unpack_from(
            buf, size - len(_MAGIC) - _FOOTER.size)
        if op != _OP_FOOTER or length != 20:
            return None
        return summary_start

    def _read_summary(self, pos: int) -> bool:
        """Register the schemas and channels repeated in the summary; True if any channel."""
        buf = self._buf
        end_of_summary = len(buf) - len(_MAGIC) - _FOOTER.size
        found = False
        try:
            while pos + _RECORD.size <= end_of_summary:
                op, length = _RECORD.unpack_from(buf, pos)
                body = pos + _RECORD.size
                if op in (_OP_SCHEMA, _OP_CHANNEL):
                    self._register(op, buf, body)
                    found = found or op == _OP_CHANNEL
                pos = body + length
        except (struct.error, ValueError):
            return False  # fall back to the channels inside the chunks
        return found

    def _register(self, op: int, buf: Any, body: int) -> None:
        (ident,) = _U16.unpack_from(buf, body)
        if op == _OP_SCHEMA:
            name, pos = _read_str(buf, body + 2)
            encoding, pos = _read_str(buf, pos)
            (n,) = _U32.unpack_from(buf, pos)
            self.schemas[ident] = (name, encoding, bytes(buf[pos + 4:pos + 4 + n]))
            return
        (schema_id,) = _U16.unpack_from(buf, body + 2)
        topic, pos = _read_str(buf, body + 4)
        encoding, pos = _read_str(buf, pos)
        (n,) = _U32.unpack_from(buf, pos)
        pos += 4
        metadata = {}
        while n > 0:
            key, after = _read_str(buf, pos)
            metadata[key], after = _read_str(buf, after)
            n, pos = n - (after - pos), after
        schema_name, schema_encoding, _data = self.schemas.get(schema_id, ("", "", b""))
        self.channels[ident] = _Channel(topic, schema_id, schema_name, encoding, schema_encoding,
                                        metadata)

    def _chunk_at(self, offset: int, body: int, end: int) -> _Chunk:
        buf = self._buf
        start_ns, end_ns, size, crc = _CHUNK_HEAD.unpack_from(buf, body)
        compression, pos = _read_str(buf, body + _CHUNK_HEAD.size)
        (length,) = _U64.unpack_from(buf, pos)
        if pos + 8 + length > end:
            raise ValueError("chunk data runs past its record")
        return _Chunk(offset, start_ns, end_ns, size, crc, compression, pos + 8, length)

    def _message(self, buf: Any, body: int, end: int) -> _Msg:
        channel_id, sequence, log_time, publish_time = _MESSAGE_HEAD.unpack_from(buf, body)
        self._order += 1
        return (log_time, self._order, channel_id, sequence, publish_time,
                bytes(buf[body + _MESSAGE_HEAD.size:end]))

    # -- pass 2: messages --------------------------------------------------------------
    def _decompress(self, chunk: _Chunk) -> bytes:
        data = self._buf[chunk.data_start:chunk.data_start + chunk.data_length]
        try:
            if chunk.compression == "zstd":
                raw = zstandard.ZstdDecompressor().decompress(
                    data, max_output_size=chunk.uncompressed_size)
            elif chunk.compression == "lz4":
                import lz4.frame  # optional: only foreign files use it

                raw = lz4.frame.decompress(data)
            elif chunk.compression == "":
                raw = data
            else:
                raise RecordingError(f"{self.path}: chunk at byte {chunk.offset} uses "
                                     f"unsupported compression {chunk.compression!r}")
        except (zstandard.ZstdError, RuntimeError) as exc:
            raise _CorruptChunk(f"chunk at byte {chunk.offset} does not decompress: {exc}") from None
        if len(raw) != chunk.uncompressed_size:
            raise _CorruptChunk(f"chunk at byte {chunk.offset} holds {len(raw)} bytes, "
                                f"its record says {chunk.uncompressed_size}")
        if chunk.crc and zlib.crc32(raw) != chunk.crc:
            raise _CorruptChunk(f"chunk at byte {chunk.offset} fails its CRC check")
        return raw

    def _chunk_records(self, chunk: _Chunk, want_messages: bool) -> list[_Msg]:
        raw = self._decompress(chunk)
        out: list[_Msg] = []
        pos, size = 0, len(raw)
        try:
            while pos < size:
                op, length = _RECORD.unpack_from(raw, pos)
                body, end = pos + _RECORD.size, pos + _RECORD.size + length
                if end > size:
                    raise ValueError(f"record at chunk byte {pos} runs past the chunk")
                if op == _OP_MESSAGE:
                    if want_messages:
                        out.append(self._message(raw, body, end))
                elif op in (_OP_SCHEMA, _OP_CHANNEL):
                    self._register(op, raw, body)
                pos = end
        except (struct.error, ValueError) as exc:
            raise _CorruptChunk(f"chunk at byte {chunk.offset} is malformed: {exc}") from None
        out.sort()
        return out

    def messages(self, channel_ids: set[int] | None,
                 on_problem: Callable[[str], None]) -> Iterator[_Msg]:
        """Yield messages in log-time order (ties in file order).

        A chunk's messages are held until every chunk that starts no later than them has
        been read, so memory stays at about one chunk when chunks follow each other in time.
        """
        if self._buf is None:
            raise ValueError(f"{self.path} is closed")
        sources: list[tuple[int, int, _Chunk | _Msg]] = [
            (c.start_ns, c.offset, c) for c in self.chunks]
        sources += [(m[0], 0, m) for m in self.loose]
        sources.sort(key=lambda s: (s[0], s[1]))
        pending: list[_Msg] = []
        for i, (_start, _offset, source) in enumerate(sources):
            if isinstance(source, _Chunk):
                try:
                    pending.extend(self._chunk_records(source, want_messages=True))
                except _CorruptChunk as exc:
                    on_problem(f"{self.path}: {exc}; its messages are skipped")
                    continue
            else:
                pending.append(source)
            pending.sort()  # nearly sorted already: timsort makes this linear
            next_start = sources[i + 1][0] if i + 1 < len(sources) else None
            # (t,) sorts before every message at t: keep = number of messages before t.
            keep = len(pending) if next_start is None else bisect.bisect_left(pending, (next_start,))
            for msg in pending[:keep]:
                if channel_ids is None or msg[2] in channel_ids:
                    yield msg
            del pending[:keep]
        yield from (m for m in pending if channel_ids is None or m[2] in channel_ids)


# =======================================================================================
# Recording layout: folder or bare file.

def _mcap_index(path: Path) -> tuple[int, str]:
    match = re.search(r"_(\d+)\.mcap$", path.name)
    return (int(match.group(1)) if match else -1, path.name)


def _resolve(path: PathLike, problems: list[str]) -> list[Path]:
    """Return the MCAP files of the recording at ``path``, in order."""
    root = Path(path)
    if not root.exists():
        raise RecordingError(f"{root}: no such file or folder")
    if not root.is_dir():
        return [root]
    meta = root / METADATA_FILE
    if not meta.is_file():
        files = sorted(root.glob("*.mcap"), key=_mcap_index)
        if not files:
            raise RecordingError(f"{root}: folder has no {METADATA_FILE} and no .mcap file; "
                                 "it is not a recording")
        problems.append(f"{root}: no {METADATA_FILE} (was the writer killed? recover() "
                        f"rebuilds it); reading {', '.join(f.name for f in files)}")
        return files
    try:
        info = yaml.safe_load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
        storage = info["storage_identifier"]
        names = list(info["relative_file_paths"])
        compression = info.get("compression_mode") or ""
    except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise RecordingError(f"{meta}: not rosbag2 metadata ({type(exc).__name__}: {exc})") from None
    if storage != "mcap":
        raise RecordingError(f"{meta}: storage {storage!r} is not supported, only mcap")
    if str(compression).lower() not in ("", "none"):
        raise RecordingError(f"{meta}: compression mode {compression!r} is not supported")
    files = [root / Path(name).name for name in names]
    missing = [f.name for f in files if not f.is_file()]
    if missing or not files:
        raise RecordingError(f"{meta}: lists {missing or 'no files'}, which are not in {root}")
    return files


def _check_topic_types(mcap: _McapFile) -> None:
    for channel in mcap.channels.values():
        expected = TOPIC_TYPES.get(channel.topic)
        if expected is not None and channel.type_name != expected:
            found = channel.type_name or f"no schema ({channel.message_encoding})"
            raise RecordingError(f"{mcap.path}: topic {channel.topic} has type {found}, "
                                 f"expected {expected}: not a THOR recording, or a foreign one")


def _warn(problems: list[str], message: str) -> None:
    problems.append(message)
    warnings.warn(message, RecordingWarning, stacklevel=3)


def _open_all(path: PathLike, problems: list[str]) -> list[_McapFile]:
    files = _resolve(path, problems)
    for message in problems:
        warnings.warn(message, RecordingWarning, stacklevel=3)
    opened: list[_McapFile] = []
    try:
        for f in files:
            mcap = _McapFile(f)
            opened.append(mcap)
            if mcap.profile != "ros2":
                _warn(problems, f"{f}: MCAP profile is {mcap.profile!r}, not 'ros2'")
            if mcap.truncated is not None:
                _warn(problems, f"{f}: truncated ({mcap.truncated}); reading up to the last "
                                "complete chunk")
            _check_topic_types(mcap)
    except BaseException:
        for mcap in opened:
            mcap.close()
        raise
    return opened


def iter_raw(path: PathLike, topics: Iterable[str] | None = None
             ) -> Iterator[tuple[str, str, int, bytes]]:
    """Iterate over the raw messages of a recording in log-time order.

    Parameters
    ----------
    path : str or os.PathLike
        A rosbag2 folder or a bare MCAP file.
    topics : iterable of str, optional
        Only these topics (default: all).

    Returns
    -------
    iterator of (topic, type_name, log_time_ns, payload)
        ``type_name`` is the schema name ('' for a channel without one); ``payload`` the
        CDR bytes including the encapsulation header. Files of a split folder are read
        one after the other.

    Raises
    ------
    RecordingError
        At once, if the recording cannot be opened; while iterating, if a chunk uses an
        unsupported compression. A truncated file or a corrupt chunk gives a
        :class:`RecordingWarning` instead, and the readable messages.
    """
    problems: list[str] = []
    wanted = None if topics is None else set(topics)
    opened = _open_all(path, problems)
    return _iter_opened(opened, wanted)


def _iter_opened(opened: list[_McapFile], wanted: set[str] | None
                 ) -> Iterator[tuple[str, str, int, bytes]]:
    try:
        for mcap in opened:
            ids = None if wanted is None else {
                i for i, c in mcap.channels.items() if c.topic in wanted}
            channels = mcap.channels
            for msg in mcap.messages(ids, lambda m: warnings.warn(m, RecordingWarning, stacklevel=2)):
                channel = channels.get(msg[2])
                if channel is None:
                    continue  # a message whose channel record was lost with its chunk
                yield channel.topic, channel.type_name, msg[0], msg[5]
    finally:
        for mcap in opened:
            mcap.close()


# =======================================================================================
# Reading a recording into arrays.

def _seconds(stamp_ns: np.ndarray) -> np.ndarray:
    return stamp_ns * 1e-9


@dataclass(frozen=True)
class ImuSeries:
    """``/thor/imu``, in log order. N samples.

    Attributes
    ----------
    stamp_ns : ndarray of int64, shape (N,)
        Header stamps, ns.
    t : ndarray of float64, shape (N,)
        Header stamps, s.
    gyro : ndarray, shape (N, 3)
        Angular velocity, body frame, rad/s.
    specific_force : ndarray, shape (N, 3)
        Specific force, body frame, m/s².
    orientation : ndarray, shape (N, 4)
        On-board attitude estimate (w, x, y, z), body -> world; NaN rows where none.
    """

    stamp_ns: np.ndarray
    t: np.ndarray
    gyro: np.ndarray
    specific_force: np.ndarray
    orientation: np.ndarray


@dataclass(frozen=True)
class MagSeries:
    """``/thor/mag``: ``stamp_ns`` (N,) ns, ``t`` (N,) s, ``field`` (N, 3) T, body frame."""

    stamp_ns: np.ndarray
    t: np.ndarray
    field: np.ndarray


@dataclass(frozen=True)
class PoseSeries:
    """``/thor/mocap/pose``: ``stamp_ns`` (N,) ns, ``t`` (N,) s, ``position`` (N, 3) m in
    the world frame, ``quaternion`` (N, 4) (w, x, y, z) body -> world."""

    stamp_ns: np.ndarray
    t: np.ndarray
    position: np.ndarray
    quaternion: np.ndarray


@dataclass(frozen=True)
class ActuatorSeries:
    """``/thor/actuators``: ``stamp_ns`` (N,) ns, ``t`` (N,) s, ``positions`` (N, 6) in the
    column order ``names`` (= ``ACTUATOR_NAMES``); NaN columns for actuators the
    recording lacks."""

    stamp_ns: np.ndarray
    t: np.ndarray
    positions: np.ndarray
    names: tuple[str, ...] = ACTUATOR_NAMES


@dataclass(frozen=True)
class ModeSeries:
    """``/thor/mode``: ``t`` (N,) s and ``stamp_ns`` (N,) ns are log times (String has no
    header); ``mode`` the N mode names."""

    stamp_ns: np.ndarray
    t: np.ndarray
    mode: list[str]


@dataclass(frozen=True)
class GroundTruthSeries:
    """``/thor/ground_truth/odom`` (simulator only; never for judging a model).

    Attributes
    ----------
    stamp_ns, t : ndarray, shape (N,)
        Header stamps, ns and s.
    position : ndarray, shape (N, 3)
        World frame, m.
    quaternion : ndarray, shape (N, 4)
        (w, x, y, z), body -> world.
    velocity_world : ndarray, shape (N, 3)
        World frame, m/s.
    angular_velocity_body : ndarray, shape (N, 3)
        Body frame, rad/s.
    """

    stamp_ns: np.ndarray
    t: np.ndarray
    position: np.ndarray
    quaternion: np.ndarray
    velocity_world: np.ndarray
    angular_velocity_body: np.ndarray


@dataclass(frozen=True)
class Recording:
    """A recording read into arrays (see :func:`read_recording`).

    Attributes
    ----------
    path : Path
        What was read.
    topics : dict of str to (str, int)
        Every topic in the recording -> (type name, message count), decoded or not.
    imu, mag, pose, actuators
        The topics every recording has; a series with N = 0 if absent (see
        :attr:`missing_required`).
    mode : ModeSeries or None
        ``/thor/mode``, None if absent.
    ground_truth : GroundTruthSeries or None
        ``/thor/ground_truth/odom``, None if absent (real flights).
    truncated : bool
        Some file of the recording was cut off; the series hold what was readable.
    problems : tuple of str
        Every warning issued while reading.
    """

    path: Path
    topics: dict[str, tuple[str, int]]
    imu: ImuSeries
    mag: MagSeries
    pose: PoseSeries
    actuators: ActuatorSeries
    mode: ModeSeries | None
    ground_truth: GroundTruthSeries | None
    truncated: bool = False
    problems: tuple[str, ...] = field(default_factory=tuple)

    @property
    def missing_required(self) -> tuple[str, ...]:
        """The topics of ``names.REQUIRED_TOPICS`` that have no message."""
        return tuple(t for t in REQUIRED_TOPICS if self.topics.get(t, ("", 0))[1] == 0)


class _Columns:
    """Rows of one topic, collected as Python lists and turned into arrays at the end."""

    def __init__(self, *widths: int) -> None:
        self.stamps: list[int] = []
        self.widths = widths
        self.rows: list[list[tuple[float, ...]]] = [[] for _ in widths]

    def arrays(self) -> tuple[np.ndarray, ...]:
        stamp_ns = np.array(self.stamps, dtype=np.int64)
        cols = tuple(np.array(rows, dtype=np.float64).reshape(-1, w)
                     for rows, w in zip(self.rows, self.widths))
        return (stamp_ns, _seconds(stamp_ns), *cols)


_NAN4 = (float("nan"),) * 4


def read_recording(path: PathLike) -> Recording:
    """Read a recording into per-topic arrays.

    Parameters
    ----------
    path : str or os.PathLike
        A rosbag2 folder (``metadata.yaml`` + MCAP files) or a bare MCAP file. A folder
        without ``metadata.yaml`` (writer killed) is read from its ``.mcap`` files.

    Returns
    -------
    Recording
        Series in log-time order, times from the header stamps.

    Raises
    ------
    RecordingError
        Naming the file, if it does not exist, is not MCAP, has no MCAP (a folder), gives
        a THOR topic a foreign type (e.g. ``/thor/imu`` as std_msgs/String), or holds a
        malformed message. Topics of types without a decoder are skipped with a
        :class:`RecordingWarning`; so is a truncated file's unreadable tail, and an
        actuator missing from ``/thor/actuators`` (its column is NaN).
    """
    problems: list[str] = []
    opened = _open_all(path, problems)
    imu, mag, pose = _Columns(3, 3, 4), _Columns(3), _Columns(3, 4)
    actuators, odom = _Columns(len(ACTUATOR_NAMES)), _Columns(3, 4, 3, 3)
    modes: list[str] = []
    mode_stamps: list[int] = []
    counts: dict[str, list[Any]] = {}
    # JointState name lists seen -> column index per actuator (None: missing).
    identity: list[int | None] = list(range(len(ACTUATOR_NAMES)))
    joint_maps: dict[tuple[str, ...], list[int | None]] = {ACTUATOR_NAMES: identity}
    truncated = any(m.truncated is not None for m in opened)
    nan = float("nan")

    # The handlers use the codec's field decoders: the same code as cdr.decode_*, without
    # building (and validating) a sample object per message.
    def handle_imu(_log: int, payload: bytes) -> None:
        stamp_ns, gyro, specific_force, orientation = cdr._imu_fields(payload)
        imu.stamps.append(stamp_ns)
        imu.rows[0].append(gyro)
        imu.rows[1].append(specific_force)
        imu.rows[2].append(_NAN4 if orientation is None else orientation)

    def handle_mag(_log: int, payload: bytes) -> None:
        stamp_ns, field_t = cdr._mag_fields(payload)
        mag.stamps.append(stamp_ns)
        mag.rows[0].append(field_t)

    def handle_pose(_log: int, payload: bytes) -> None:
        stamp_ns, position, quaternion = cdr._pose_fields(payload)
        pose.stamps.append(stamp_ns)
        pose.rows[0].append(position)
        pose.rows[1].append(quaternion)

    def handle_actuators(_log: int, payload: bytes) -> None:
        js = cdr.decode_joint_state(payload)
        index = joint_maps.get(js.name)
        if index is None:
            where = {n: i for i, n in enumerate(js.name)}
            index = [where.get(a) for a in ACTUATOR_NAMES]
            joint_maps[js.name] = index
            missing = [a for a, i in zip(ACTUATOR_NAMES, index) if i is None]
            if missing:
                _warn(problems, f"{path}: {TOPIC_ACTUATORS} lacks {', '.join(missing)} "
                                f"(names {list(js.name)}); those columns are NaN")
        p = js.position
        if index is identity:
            row = p
        elif p and len(p) != len(js.name):
            raise RecordingError(f"{len(js.name)} names but {len(p)} positions")
        else:
            row = tuple(p[i] if i is not None and p else nan for i in index)
        actuators.stamps.append(js.stamp_ns)
        actuators.rows[0].append(row)

    def handle_mode(log: int, payload: bytes) -> None:
        modes.append(cdr.decode_mode(payload, log).mode)
        mode_stamps.append(log)

    def handle_odom(_log: int, payload: bytes) -> None:
        stamp_ns, position, quaternion, velocity_world, angular_velocity = cdr._odom_fields(payload)
        odom.stamps.append(stamp_ns)
        odom.rows[0].append(position)
        odom.rows[1].append(quaternion)
        odom.rows[2].append(velocity_world)
        odom.rows[3].append(angular_velocity)

    handlers: dict[str, Callable[[int, bytes], None]] = {
        TOPIC_IMU: handle_imu, TOPIC_MAG: handle_mag, TOPIC_MOCAP_POSE: handle_pose,
        TOPIC_ACTUATORS: handle_actuators, TOPIC_MODE: handle_mode,
        TOPIC_GROUND_TRUTH: handle_odom,
    }
    try:
        for mcap in opened:
            routes: dict[int, tuple[str, Callable[[int, bytes], None] | None]] = {}
            for cid, channel in mcap.channels.items():
                counts.setdefault(channel.topic, [channel.type_name, 0])
                handler = handlers.get(channel.topic)
                project_topic = _EXT_TOPIC_TYPES.get(channel.topic) == channel.type_name
                if handler is None and not project_topic and not (channel.decodable and channel.type_name in cdr.MSGDEFS):
                    _warn(problems, f"{mcap.path}: skipping {channel.topic} "
                                    f"({channel.type_name or 'no schema'}): no decoder for it")
                routes[cid] = (channel.topic, handler)
            for msg in mcap.messages(None, lambda m: _warn(problems, m)):
                route = routes.get(msg[2])
                if route is None:
                    continue
                topic, handler = route
                counts[topic][1] += 1
                if handler is not None:
                    try:
                        handler(msg[0], msg[5])
                    except RecordingError as exc:
                        raise RecordingError(f"{mcap.path}: {topic} message at log time "
                                             f"{msg[0]} ns: {exc}") from None
    finally:
        for mcap in opened:
            mcap.close()

    act_ns, act_t, act_positions = actuators.arrays()
    mode_ns = np.array(mode_stamps, dtype=np.int64)
    return Recording(
        path=Path(path),
        topics={t: (c[0], c[1]) for t, c in counts.items()},
        imu=ImuSeries(*imu.arrays()),
        mag=MagSeries(*mag.arrays()),
        pose=PoseSeries(*pose.arrays()),
        actuators=ActuatorSeries(act_ns, act_t, act_positions),
        mode=ModeSeries(mode_ns, _seconds(mode_ns), modes) if TOPIC_MODE in counts else None,
        ground_truth=GroundTruthSeries(*odom.arrays()) if TOPIC_GROUND_TRUTH in counts else None,
        truncated=truncated,
        problems=tuple(problems),
    )


# =======================================================================================
# Recovery of a recording whose writer was killed.

@dataclass(frozen=True)
class RecoveryReport:
    """What :func:`recover` did.

    Attributes
    ----------
    path : Path
        The recording.
    message_count : int
        Messages in the recovered recording.
    repaired : tuple of Path
        MCAP files that were truncated and have been rewritten complete.
    kept : tuple of Path
        The damaged originals, renamed ``*.mcap.damaged`` (empty with ``keep_damaged=False``).
    problems : tuple of str
        What was found (truncation points, corrupt chunks).
    """

    path: Path
    message_count: int
    repaired: tuple[Path, ...]
    kept: tuple[Path, ...]
    problems: tuple[str, ...]


def _summarise(mcap: _McapFile, problems: list[str],
               rewrite_to: Path | None) -> _FileSummary:
    """Count ``mcap``'s readable messages per topic; copy them to ``rewrite_to`` if given."""
    topics: dict[str, list[Any]] = {}
    for channel in mcap.channels.values():
        topics.setdefault(channel.topic, [channel.type_name,
                                          cdr.TYPE_HASHES.get(channel.type_name, ""), 0])
    writer = None
    new_ids: dict[int, int] = {}
    if rewrite_to is not None:
        sink = _WriteThrough(rewrite_to)
        writer = McapWriter(cast(IO[bytes], sink), compression=CompressionType.ZSTD)
        writer.start(profile=mcap.profile or "ros2", library=_LIBRARY)
        schema_ids = {sid: writer.register_schema(name, enc, data)
                      for sid, (name, enc, data) in mcap.schemas.items()}
        for cid, channel in mcap.channels.items():
            new_ids[cid] = writer.register_channel(channel.topic, channel.message_encoding,
                                                   schema_ids.get(channel.schema_id, 0),
                                                   channel.metadata)
    count, start, end = 0, None, 0
    try:
        for log, _order, cid, sequence, publish, payload in mcap.messages(None, problems.append):
            known = mcap.channels.get(cid)
            if known is None:
                continue
            topics[known.topic][2] += 1
            count += 1
            start = log if start is None else min(start, log)
            end = max(end, log)
            if writer is not None:
                writer.add_message(new_ids[cid], log, payload, publish, sequence)
        if writer is not None:
            writer.add_metadata(CLOSED_RECORD, {"library": _LIBRARY, "messages": str(count),
                                                "recovered_from": mcap.path.name})
            writer.finish()
    finally:
        if rewrite_to is not None:
            sink.close()
    return _FileSummary(mcap.path.name, topics, count, start or 0, end)


def recover(path: PathLike, *, keep_damaged: bool = True) -> RecoveryReport:
    """Make a recording whose writer died complete again.

    Each truncated MCAP file is rewritten, complete and indexed, with every message of its
    readable chunks; for a folder, ``metadata.yaml`` is (re)built from the files. Complete
    files are left as they are, so recovering twice changes nothing.

    Parameters
    ----------
    path : str or os.PathLike
        A rosbag2 folder (its ``.mcap`` files are taken, ``metadata.yaml`` is ignored) or
        a bare MCAP file.
    keep_damaged : bool
        Keep each truncated original beside the repaired file as ``<name>.mcap.damaged``.

    Returns
    -------
    RecoveryReport

    Raises
    ------
    RecordingError
        If there is no recording at ``path``, a file is not MCAP, or a truncated file has
        no readable message (nothing is changed then).
    """
    root = Path(path)
    if not root.exists():
        raise RecordingError(f"{root}: no such file or folder")
    if root.is_dir():
        files = sorted(root.glob("*.mcap"), key=_mcap_index)
        if not files:
            raise RecordingError(f"{root}: folder has no .mcap file to recover")
    else:
        files = [root]
    problems: list[str] = []
    summaries: list[_FileSummary] = []
    rewritten: list[tuple[Path, Path]] = []  # (original, its complete rewrite)
    try:
        for f in files:
            with _McapFile(f) as mcap:
                if mcap.truncated is None:
                    summaries.append(_summarise(mcap, problems, None))
                    continue
                problems.append(f"{f}: truncated ({mcap.truncated})")
                tmp = f.with_name(f.name + ".recovering")
                tmp.unlink(missing_ok=True)
                rewritten.append((f, tmp))
                summary = _summarise(mcap, problems, tmp)
                if summary.message_count == 0:
                    raise RecordingError(f"{f}: recovered nothing: it holds no readable message "
                                         f"({mcap.truncated}); nothing was changed")
                summaries.append(summary)
    except BaseException:
        for _f, tmp in rewritten:
            tmp.unlink(missing_ok=True)
        raise
    repaired: list[Path] = []
    kept: list[Path] = []
    for f, tmp in rewritten:
        if keep_damaged:
            damaged = f.with_name(f.name + ".damaged")
            os.replace(f, damaged)
            kept.append(damaged)
        os.replace(tmp, f)
        repaired.append(f)
    if root.is_dir():
        _write_metadata(root, summaries)
    return RecoveryReport(root, sum(s.message_count for s in summaries), tuple(repaired),
                          tuple(kept), tuple(problems))
