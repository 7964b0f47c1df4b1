"""What every source reader gives the importer: streams of stamped raw values."""
from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from thor_msgs_py.importers.mapping import FieldSpec, ImportFailure


class Source(ABC):
    """A log opened for import.

    A source is a set of named streams (a ULog topic and instance, a ROS topic, the one
    table of a .mat or CSV file), each with its own sample times and fields.
    """

    format: str = ""

    def __init__(self, path: str) -> None:
        self.path = path
        self.problems: list[str] = []  # what the reader noticed (corruption, dropouts)

    @abstractmethod
    def streams(self) -> list[str]:
        """Names of the streams the source has."""

    @abstractmethod
    def fields(self, stream: str) -> list[str]:
        """Field names of ``stream`` (for messages)."""

    @abstractmethod
    def _raw(self, spec: FieldSpec) -> tuple[np.ndarray, np.ndarray] | None:
        """(stamps ns int64, values) of ``spec``'s field, or None if the field is absent."""

    def stream_of(self, spec: FieldSpec) -> str:
        return spec.stream or "table"

    def has_stream(self, spec: FieldSpec) -> bool:
        return self.stream_of(spec) in self.streams()

    def read(self, spec: FieldSpec) -> tuple[np.ndarray, np.ndarray]:
        """(stamps ns, raw values (N,)) of ``spec``.

        Raises
        ------
        ImportFailure
            Naming the field and listing what the stream has, if the field is absent.
        """
        got = self._raw(spec)
        if got is None:
            stream = self.stream_of(spec)
            have = self.fields(stream)
            shown = ", ".join(have[:60]) + (f", ... ({len(have)} in all)" if len(have) > 60 else "")
            where = f"stream {stream!r}" if spec.stream else "the file"
            raise ImportFailure(f"{self.path}: the mapping names {spec.describe()!r}, which "
                                f"{where} lacks; it has: {shown}")
        t, v = got
        if v.ndim != 1:
            raise ImportFailure(f"{self.path}: {spec.describe()} has {v.shape[1:]} values per "
                                "sample; give 'index' to pick one")
        return t, v

    def missing_stream(self, spec: FieldSpec) -> ImportFailure:
        have = self.streams()
        shown = ", ".join(have[:80]) + (f", ... ({len(have)} in all)" if len(have) > 80 else "")
        return ImportFailure(f"{self.path}: the mapping names stream {self.stream_of(spec)!r}, "
                             f"which the source lacks; it has: {shown or 'no streams'}")

    def read_text(self, spec: FieldSpec) -> tuple[np.ndarray, list[str]] | None:
        """(stamps ns, values as text) for a mode field; default: numbers as text."""
        got = self._raw(spec)
        if got is None:
            return None
        t, v = got
        return t, [_word(x) for x in np.asarray(v).ravel()]


def _word(x: object) -> str:
    if isinstance(x, (float, np.floating)) and float(x).is_integer():
        return str(int(x))
    if isinstance(x, (bytes, np.bytes_)):
        return x.decode("utf-8", "replace")
    return str(x)


def index_array(values: np.ndarray, index: tuple[int, ...], what: str, path: str) -> np.ndarray:
    """``values[:, *index]`` with a one-line error for an index out of range."""
    if len(index) > values.ndim - 1:
        raise ImportFailure(f"{path}: {what} has shape {values.shape}: index {list(index)} has "
                            f"more entries than its {values.ndim - 1} per-sample dimensions")
    for axis, i in enumerate(index, start=1):
        if i >= values.shape[axis]:
            raise ImportFailure(f"{path}: {what} has shape {values.shape}: index {list(index)} "
                                f"is out of range")
    key: tuple[Any, ...] = (slice(None), *index)
    return values[key]
