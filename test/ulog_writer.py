"""A minimal PX4 ULog writer for test fixtures, written from the ULog file format spec.

File: a 16-byte header (magic ``ULog`` 01 12 35, version byte, start time µs as uint64),
then messages, each ``uint16 msg_size`` (payload bytes) + ``uint8 msg_type`` + payload.
The definitions section starts with the flag bits message 'B' (8 compat + 8 incompat
flag bytes, 3 uint64 appended-data offsets), then format 'F' ("name:type field;...") and
info 'I' (uint8 key length, "type name" key, value bytes) messages; the data section
has add-logged 'A' (uint8 multi_id, uint16 msg_id, name), data 'D' (uint16 msg_id, the
fields packed little endian in format order; padding fields at the end of a format are not
written) and logging 'L' messages.
"""
from __future__ import annotations

import struct
from pathlib import Path

_TYPES = {"int8_t": "b", "uint8_t": "B", "int16_t": "h", "uint16_t": "H", "int32_t": "i",
          "uint32_t": "I", "int64_t": "q", "uint64_t": "Q", "float": "f", "double": "d",
          "bool": "?", "char": "c"}


def _msg(kind: str, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), ord(kind)) + payload


class ULogWriter:
    """Collect formats, subscriptions and samples; :meth:`write` lays them out as a .ulg."""

    def __init__(self, start_us: int = 0) -> None:
        self.start_us = start_us
        self.formats: dict[str, list[tuple[str, str]]] = {}
        self.infos: list[bytes] = []
        self.subs: list[tuple[int, int, str]] = []  # (msg_id, multi_id, name)
        self.data: list[tuple[int, int, bytes]] = []  # (timestamp, order, message)
        self.logs: list[tuple[int, bytes]] = []

    def add_format(self, name: str, fields: list[tuple[str, str]]) -> None:
        """``fields``: (type, name), e.g. ("uint64_t", "timestamp"), ("float[4]", "q")."""
        self.formats[name] = fields

    def add_info(self, key_type: str, key: str, value: bytes) -> None:
        k = f"{key_type} {key}".encode()
        self.infos.append(_msg("I", struct.pack("<B", len(k)) + k + value))

    def subscribe(self, name: str, multi_id: int = 0) -> int:
        msg_id = len(self.subs)
        self.subs.append((msg_id, multi_id, name))
        return msg_id

    def _pack(self, name: str, values: dict[str, object], top: bool) -> bytes:
        packed = b""
        fields = list(self.formats[name])
        while top and fields and fields[-1][1].startswith("_padding"):
            fields.pop()  # trailing padding is declared in the format but not logged
        for ftype, fname in fields:
            base, _, count = ftype.partition("[")
            n = int(count[:-1]) if count else 0
            if base in self.formats:  # a nested type: its fields, element by element
                items = values.get(fname) or [{}] * max(n, 1)
                packed += b"".join(self._pack(base, item, False) for item in items)  # type: ignore[union-attr]
                continue
            code = _TYPES[base]
            value = values.get(fname, [0] * n if n else 0)
            packed += struct.pack(f"<{n}{code}", *value) if n else struct.pack(f"<{code}", value)  # type: ignore[misc]
        return packed

    def sample(self, msg_id: int, values: dict[str, object]) -> None:
        name = next(n for i, _m, n in self.subs if i == msg_id)
        packed = self._pack(name, values, True)
        ts = int(values["timestamp"])  # type: ignore[arg-type]
        self.data.append((ts, len(self.data), _msg("D", struct.pack("<H", msg_id) + packed)))

    def log_message(self, timestamp_us: int, text: str, level: int = ord("6")) -> None:
        self.logs.append((timestamp_us, _msg("L", struct.pack("<BQ", level, timestamp_us) + text.encode())))

    def write(self, path: Path) -> Path:
        out = bytearray(b"ULog\x01\x12\x35" + bytes([1]) + struct.pack("<Q", self.start_us))
        out += _msg("B", bytes(8) + bytes(8) + struct.pack("<3Q", 0, 0, 0))
        out += b"".join(self.infos)
        for name, fields in self.formats.items():
            out += _msg("F", f"{name}:{''.join(f'{t} {n};' for t, n in fields)}".encode())
        for msg_id, multi_id, name in self.subs:
            out += _msg("A", struct.pack("<BH", multi_id, msg_id) + name.encode())
        events = [(t, i, m) for t, i, m in self.data] + [(t, -1, m) for t, m in self.logs]
        for _t, _i, m in sorted(events, key=lambda e: (e[0], e[1])):
            out += m
        path.write_bytes(bytes(out))
        return path
