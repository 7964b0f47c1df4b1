"""PX4 ULog (.ulg) through pyulog.

A stream is a topic instance: ``vehicle_attitude`` (instance 0) or ``actuator_outputs:1``.
Its stamps are ``timestamp_sample`` where the topic has it (the time the sensor sampled),
else ``timestamp`` (the time it was published), both in µs of the PX4 boot clock.
Fields are named as pyulog flattens them: ``q[0]``, ``xyz[2]``, ``output[3]``.
"""
from __future__ import annotations

import contextlib
import io

import numpy as np

from thor_msgs_py.importers.base import Source
from thor_msgs_py.importers.mapping import FieldSpec, ImportFailure

MAGIC = b"ULog\x01\x12\x35"


class ULogSource(Source):
    format = "ulog"

    def __init__(self, path: str, topics: list[str] | None = None) -> None:
        super().__init__(path)
        from pyulog import ULog
        from pyulog.exceptions import ULogException

        printed = io.StringIO()
        try:
            with contextlib.redirect_stdout(printed):  # pyulog prints its warnings
                log = ULog(path, message_name_filter_list=topics)
        except (ULogException, ValueError, KeyError, IndexError, OSError) as exc:
            raise ImportFailure(f"{path}: not a readable ULog file ({type(exc).__name__}: {exc})") from None
        self.problems += [line for line in printed.getvalue().splitlines() if line.strip()]
        if log.file_corruption:
            self.problems.append("pyulog: the file is corrupt in places (skipped)")
        if log.dropouts:
            lost = sum(d.duration for d in log.dropouts)
            self.problems.append(f"logger dropouts: {len(log.dropouts)} ({lost} ms lost)")
        self.data: dict[str, dict[str, np.ndarray]] = {}
        for d in log.data_list:
            name = d.name if d.multi_id == 0 else f"{d.name}:{d.multi_id}"
            self.data[name] = d.data
        self.info = {k: v for k, v in log.msg_info_dict.items() if isinstance(v, (str, int, float))}

    def streams(self) -> list[str]:
        return sorted(self.data)

    def fields(self, stream: str) -> list[str]:
        return [k for k in self.data.get(stream, {}) if not k.startswith("_padding")]

    def _raw(self, spec: FieldSpec) -> tuple[np.ndarray, np.ndarray] | None:
        d = self.data.get(self.stream_of(spec))
        if d is None or spec.field not in d:
            return None
        stamp = d["timestamp_sample"] if "timestamp_sample" in d else d["timestamp"]
        t = stamp.astype(np.int64) * 1000
        order = np.argsort(t, kind="stable")
        return t[order], d[spec.field].astype(np.float64)[order]


def sniff_ulog(head: bytes) -> bool:
    return head.startswith(MAGIC)
