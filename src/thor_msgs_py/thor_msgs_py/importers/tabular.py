"""Tabular logs: MATLAB .mat (scipy.io.loadmat) and CSV, one row per sample.

The mapping names the time column (``time.field``, its unit) and each value's column;
a .mat variable of shape (N, k) or (N, a, b) takes ``index``, one of shape (1, N) or (N,)
is a per-sample scalar.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from thor_msgs_py.importers.base import Source, index_array
from thor_msgs_py.importers.mapping import FieldSpec, ImportFailure, Mapping


class TableSource(Source):
    """A table of columns sampled at the times of one time column."""

    def __init__(self, path: str, columns: dict[str, np.ndarray], mapping: Mapping) -> None:
        super().__init__(path)
        self.columns = columns
        assert mapping.time_field is not None
        spec = mapping.time_field
        if spec.field not in columns:
            raise ImportFailure(f"{path}: the time column {spec.field!r} (mapping time.field) is "
                                f"not in the file; it has: {', '.join(self.fields('table'))}")
        t = self._per_sample(spec.field, columns[spec.field], None)
        t = index_array(t, spec.index, spec.field, path) if t.ndim > 1 else t
        if t.ndim == 2 and t.shape[1] == 1:
            t = t[:, 0]  # an (N, 1) column
        if t.ndim != 1:
            raise ImportFailure(f"{path}: the time column {spec.field!r} has shape {t.shape}; "
                                "give time.index")
        t_s = spec.convert(t)
        if len(t_s) == 0:
            raise ImportFailure(f"{path}: the time column {spec.field!r} is empty")
        if not np.all(np.isfinite(t_s)):
            raise ImportFailure(f"{path}: the time column {spec.field!r} has non-finite values")
        order = np.diff(t_s)
        if np.any(order <= 0):
            k = int(np.flatnonzero(order <= 0)[0])
            raise ImportFailure(f"{path}: the time column {spec.field!r} is not strictly "
                                f"increasing (row {k + 1}: {t_s[k]} s then {t_s[k + 1]} s)")
        self.n = len(t_s)
        self.t_ns = np.round(t_s * 1e9).astype(np.int64)

    def _per_sample(self, name: str, v: np.ndarray, n: int | None) -> np.ndarray:
        """The variable with samples along axis 0."""
        v = np.asarray(v)
        if v.ndim == 0:
            return v.reshape(1)
        if v.ndim == 2 and v.shape[0] == 1 and (n is None or v.shape[1] == n):
            return v[0]
        return v

    def streams(self) -> list[str]:
        return ["table"]

    def fields(self, stream: str) -> list[str]:
        return [f"{k} {tuple(np.shape(v))}" if np.ndim(v) > 1 else k for k, v in self.columns.items()]

    def _raw(self, spec: FieldSpec) -> tuple[np.ndarray, np.ndarray] | None:
        if spec.field not in self.columns:
            return None
        v = self._per_sample(spec.field, self.columns[spec.field], self.n)
        if v.shape[0] != self.n:
            raise ImportFailure(f"{self.path}: {spec.field} has {v.shape[0]} samples, the time "
                                f"column {self.n}; not a per-sample column")
        v = index_array(v, spec.index, spec.field, self.path)
        if v.ndim == 2 and v.shape[1] == 1:
            v = v[:, 0]  # an (N, 1) column
        if v.dtype.kind not in "biuf":
            if v.dtype.kind in "US":
                return self.t_ns, v
            raise ImportFailure(f"{self.path}: {spec.field} holds {v.dtype} values, not numbers")
        return self.t_ns, v.astype(np.float64)


def open_mat(path: str, mapping: Mapping) -> TableSource:
    import scipy.io

    try:
        data = scipy.io.loadmat(path)
    except (ValueError, TypeError, OSError, NotImplementedError) as exc:
        hint = " (MATLAB v7.3 files are HDF5: save with -v7)" if "HDF" in str(exc) else ""
        raise ImportFailure(f"{path}: not a readable MATLAB .mat file ({exc}){hint}") from None
    cols = {k: v for k, v in data.items() if not k.startswith("__")}
    return TableSource(path, cols, mapping)


def open_csv(path: str, mapping: Mapping) -> TableSource:
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ImportFailure(f"{path}: not a readable CSV file ({exc})") from None
    if not rows or not any(rows[0]):
        raise ImportFailure(f"{path}: empty CSV file (no header row)")
    header = [h.strip() for h in rows[0]]
    if len(set(header)) != len(header):
        raise ImportFailure(f"{path}: the header repeats a column name ({header})")
    body = [r for r in rows[1:] if any(c.strip() for c in r)]
    for i, r in enumerate(body):
        if len(r) != len(header):
            raise ImportFailure(f"{path}: row {i + 2} has {len(r)} fields, the header {len(header)}")
    cols: dict[str, np.ndarray] = {}
    for j, name in enumerate(header):
        text = [r[j].strip() for r in body]
        try:
            cols[name] = np.array([float(x) if x else math.nan for x in text])
        except ValueError:
            cols[name] = np.array(text)  # words (a mode column)
    return TableSource(path, cols, mapping)


def sniff_mat(path: Path) -> bool:
    with open(path, "rb") as f:
        head = f.read(128)
    return head.startswith(b"MATLAB") or head[:8] == b"\x89HDF\r\n\x1a\n"
