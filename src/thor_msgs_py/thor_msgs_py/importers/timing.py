"""Timing of imported streams: gaps and jitter, spans of free flight, trimming, resampling.

Spans are lists of ``(t0, t1)`` in seconds of the source clock, sorted and disjoint.
The rules (docs/import.md, "Gaps, jitter, resampling, trimming"):

- an interval between two samples of one stream is a GAP when it exceeds
  ``max(gap_factor x median interval, gap_min_s)``; a shorter interval that exceeds
  ``jitter_factor x median`` is JITTER: kept, counted, never a gap (the short intervals
  with which a logger catches up after a late sample are not counted);
- a sample holds its value until the next one of its stream, never across a gap;
- free flight is where every rule of the mapping holds; dips of the rule shorter than
  ``bridge_s`` are kept, gaps of any stream are cut out, spans shorter than ``min_span_s``
  are dropped; everything else of the log is trimmed, with the reason.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from thor_msgs_py.importers.mapping import Timing

Spans = list[tuple[float, float]]


@dataclass(frozen=True)
class StreamTiming:
    """Sample timing of one source stream (intervals in s)."""

    name: str
    count: int
    t0: float
    t1: float
    median_s: float
    p1_s: float
    p99_s: float
    max_s: float
    gap_threshold_s: float
    gaps: Spans
    jitter: int

    @property
    def rate_hz(self) -> float:
        return 1.0 / self.median_s if self.median_s > 0 else float("nan")

    def as_dict(self) -> dict[str, object]:
        return {"samples": self.count, "t0": self.t0, "t1": self.t1, "rate_hz": _r(self.rate_hz),
                "median_s": _r(self.median_s), "p1_s": _r(self.p1_s), "p99_s": _r(self.p99_s),
                "max_s": _r(self.max_s), "gap_threshold_s": _r(self.gap_threshold_s),
                "gaps": len(self.gaps), "jitter_intervals": self.jitter}


def _r(x: float) -> float | None:
    return None if not np.isfinite(x) else float(f"{x:.6g}")


def stream_timing(name: str, t: np.ndarray, rule: Timing) -> StreamTiming:
    """Gap and jitter analysis of the (increasing) sample times ``t`` in s."""
    if len(t) < 2:
        nan = float("nan")
        return StreamTiming(name, len(t), float(t[0]) if len(t) else nan,
                            float(t[-1]) if len(t) else nan, nan, nan, nan, nan, nan, [], 0)
    dt = np.diff(t)
    med = float(np.median(dt))
    threshold = max(rule.gap_factor * med, rule.gap_min_s)
    is_gap = dt > threshold
    irregular = dt > med * rule.jitter_factor
    gaps = [(float(t[i]), float(t[i + 1])) for i in np.flatnonzero(is_gap)]
    return StreamTiming(name, len(t), float(t[0]), float(t[-1]), med,
                        float(np.percentile(dt, 1)), float(np.percentile(dt, 99)), float(dt.max()),
                        threshold, gaps, int(np.count_nonzero(irregular & ~is_gap)))


# ---------------------------------------------------------------------------------------
# Span algebra.

def merge(spans: Spans, bridge_s: float = 0.0) -> Spans:
    """Sort and merge spans that overlap, touch, or are less than ``bridge_s`` apart."""
    out: Spans = []
    for a, b in sorted(spans):
        if out and a - out[-1][1] <= bridge_s:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


def intersect(x: Spans, y: Spans) -> Spans:
    out: Spans = []
    i = j = 0
    while i < len(x) and j < len(y):
        a, b = max(x[i][0], y[j][0]), min(x[i][1], y[j][1])
        if a < b:
            out.append((a, b))
        if x[i][1] < y[j][1]:
            i += 1
        else:
            j += 1
    return out


def subtract(x: Spans, y: Spans) -> Spans:
    """The parts of ``x`` outside ``y``."""
    out: Spans = []
    y = merge(y)
    for a, b in x:
        cur = a
        for c, d in y:
            if d <= cur or c >= b:
                continue
            if c > cur:
                out.append((cur, c))
            cur = max(cur, d)
        if cur < b:
            out.append((cur, b))
    return out


def total(spans: Spans) -> float:
    return float(sum(b - a for a, b in spans))


def where_true(t: np.ndarray, ok: np.ndarray, gaps: Spans) -> Spans:
    """Spans where a sampled condition holds: sample i covers [t_i, t_i+1), not across a gap."""
    if len(t) == 0:
        return []
    ends = np.append(t[1:], t[-1])
    if gaps:
        starts_of_gaps = {a for a, _ in gaps}
        gap_here = np.array([ti in starts_of_gaps for ti in t])
        ends = np.where(gap_here, t, ends)
    ok = np.asarray(ok, dtype=bool)
    if not ok.any():
        return []
    s, e = t[ok], ends[ok]
    breaks = np.flatnonzero(s[1:] > e[:-1])
    first = np.concatenate(([0], breaks + 1))
    last = np.concatenate((breaks, [len(s) - 1]))
    return [(float(s[i]), float(e[k])) for i, k in zip(first, last) if e[k] > s[i]]


def drop_short(spans: Spans, min_s: float) -> tuple[Spans, Spans]:
    """(spans at least ``min_s`` long, the shorter ones)."""
    return [s for s in spans if s[1] - s[0] >= min_s], [s for s in spans if s[1] - s[0] < min_s]


# ---------------------------------------------------------------------------------------
# Resampling inside kept spans.

def uniform_grid(spans: Spans, rate_hz: float) -> np.ndarray:
    """Times k / rate_hz after each span's start, up to its end, all spans (s)."""
    parts = [a + np.arange(int(np.floor((b - a) * rate_hz + 1e-9)) + 1) / rate_hz for a, b in spans]
    return np.concatenate(parts) if parts else np.zeros(0)


def interpolate(t: np.ndarray, v: np.ndarray, gaps: Spans, t_new: np.ndarray) -> np.ndarray:
    """Linear interpolation of (N, k) values at ``t_new``; NaN outside ``t`` or inside a gap."""
    out = np.full((len(t_new), v.shape[1]), np.nan)
    if len(t) == 0:
        return out
    inside = (t_new >= t[0]) & (t_new <= t[-1])
    for a, b in gaps:
        inside &= ~((t_new > a) & (t_new < b))
    for k in range(v.shape[1]):
        out[inside, k] = np.interp(t_new[inside], t, v[:, k])
    return out
