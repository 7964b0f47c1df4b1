"""``thor-report RECORDING``: plots and a short text summary of a flight recording.

Uses only the topics every recording has (plus ``/thor/mode`` when present); never the
ground truth. The summary gives the flight phases and their times, the altitude lost in
the transition, the lowest altitude over the whole flight (and from the transition's start
on), the horizontal extent of the hover, the spin rate held, and the messages recorded per
topic. It starts with what is wrong with the data (:func:`data_quality`): a recording cut
short, sensor samples holding NaN or inf; the figures carry the same notes.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from thor_msgs_py.recording import Recording


def _non_finite_rows(t: np.ndarray, *columns: np.ndarray) -> tuple[int, float | None]:
    """Rows of ``columns`` holding a NaN or inf, and the time of the first one."""
    bad = np.zeros(len(t), dtype=bool)
    for c in columns:
        bad |= ~np.all(np.isfinite(c), axis=1)
    n = int(np.count_nonzero(bad))
    return n, (float(t[np.argmax(bad)]) if n else None)


def data_quality(rec: Recording) -> list[str]:
    """What is wrong with the data of ``rec``, one sentence each (empty: nothing found).

    A truncated recording (a file cut off, or never closed by its writer: the recorder
    was killed), every problem the reader reported, and per sensor topic the samples that
    hold NaN or inf (the statistics below skip them).
    """
    notes: list[str] = []
    if rec.truncated:
        notes.append("The recording is truncated: it ends where its writer stopped, not where the "
                     "flight did; what follows covers only what was recorded.")
    notes += [f"Reader: {p}" for p in rec.problems]
    for name, t, cols in (("IMU", rec.imu.t, (rec.imu.gyro, rec.imu.specific_force)),
                          ("magnetometer", rec.mag.t, (rec.mag.field,)),
                          ("mocap pose", rec.pose.t, (rec.pose.position, rec.pose.quaternion))):
        n, first = _non_finite_rows(t, *cols)
        if n:
            notes.append(f"{n} of {len(t)} {name} samples hold NaN or inf (first at t = {first:.3f} s); "
                         "they are left out of the figures' statistics.")
    return notes


def phases(rec: Recording) -> list[dict[str, Any]]:
    """Flight phases from ``/thor/mode``: name, start, end, duration (s)."""
    if rec.mode is None or len(rec.mode.t) == 0:
        end = float(rec.imu.t[-1]) if len(rec.imu.t) else 0.0
        return [{"mode": "unknown", "start_s": 0.0, "end_s": end, "duration_s": end}]
    t_end = max(float(rec.imu.t[-1]) if len(rec.imu.t) else 0.0, float(rec.mode.t[-1]))
    out = []
    for i, (t, m) in enumerate(zip(rec.mode.t, rec.mode.mode)):
        t1 = float(rec.mode.t[i + 1]) if i + 1 < len(rec.mode.t) else t_end
        out.append({"mode": m, "start_s": float(t), "end_s": t1, "duration_s": t1 - float(t)})
    return out


def summarize(rec: Recording) -> dict[str, Any]:
    ph = phases(rec)
    pos = rec.pose.position
    t = rec.pose.t
    s: dict[str, Any] = {"recording": str(rec.path), "phases": ph,
                         "data_quality": data_quality(rec), "truncated": bool(rec.truncated),
                         "messages": {k: v[1] for k, v in sorted(rec.topics.items())},
                         "duration_s": float(t[-1] - t[0]) if len(t) else 0.0}
    hover = [p for p in ph if p["mode"] == "HOVER"]
    if hover and len(t):
        h = hover[0]
        sel = ((t >= h["start_s"] + min(5.0, 0.5 * h["duration_s"])) & (t < h["end_s"])
               & np.all(np.isfinite(pos), axis=1))
        if np.any(sel):
            s["hover"] = {
                "extent_x_m": float(np.ptp(pos[sel, 0])), "extent_y_m": float(np.ptp(pos[sel, 1])),
                "height_mean_m": float(np.mean(pos[sel, 2])),
            }
        gsel = ((rec.imu.t >= h["start_s"] + min(5.0, 0.5 * h["duration_s"])) & (rec.imu.t < h["end_s"])
                & np.isfinite(rec.imu.gyro[:, 2]))
        if np.any(gsel) and "hover" in s:
            s["hover"]["omega_z_mean_rad_s"] = float(np.mean(rec.imu.gyro[gsel, 2]))
    ft = [p for p in ph if p["mode"] in ("FT_A", "FT_B")]
    if ft and len(t):
        t0, t1 = ft[0]["start_s"], ft[-1]["end_s"]
        before = pos[t <= t0, 2]
        during = pos[(t >= t0) & (t <= t1), 2]
        if len(before) and len(during):
            s["transition"] = {"start_s": t0, "end_s": t1, "altitude_lost_m": float(before[-1] - during.min())}
    if len(t):
        s["altitude"] = lowest_altitude(t, pos[:, 2], ph)
    cruise = [p for p in ph if p["mode"] == "CRUISE"]
    if cruise and len(t) > 2:
        c = cruise[0]
        sel = (t >= c["start_s"]) & (t <= c["end_s"])
        if np.count_nonzero(sel) > 2:
            v = np.gradient(pos[sel], t[sel], axis=0)
            s["cruise"] = {"duration_s": c["duration_s"], "ground_speed_mean_m_s": float(np.mean(np.linalg.norm(v, axis=1))),
                           "height_mean_m": float(np.mean(pos[sel, 2]))}
    return s


def lowest_altitude(t: np.ndarray, z: np.ndarray, ph: list[dict[str, Any]]) -> dict[str, Any]:
    """The lowest altitude (mocap, m) over the whole flight, when and in which phase, and, once a
    transition started (FT_A), the lowest from then on and how far below its start altitude."""
    i = int(np.argmin(z))
    mode = next((p["mode"] for p in reversed(ph) if p["start_s"] <= t[i]), ph[0]["mode"] if ph else "unknown")
    out: dict[str, Any] = {"lowest_m": float(z[i]), "lowest_at_s": float(t[i]), "lowest_in_mode": mode}
    ft = [p for p in ph if p["mode"] == "FT_A"]
    if ft:
        after = t >= ft[0]["start_s"]
        if np.any(after) and np.any(t <= ft[0]["start_s"]):
            z0 = float(z[t <= ft[0]["start_s"]][-1])
            out["lowest_after_transition_start_m"] = float(np.min(z[after]))
            out["below_transition_start_m"] = z0 - out["lowest_after_transition_start_m"]
    return out


def to_markdown(s: dict[str, Any]) -> str:
    lines = [f"# Flight report: {s['recording']}", ""]
    if s.get("data_quality"):
        lines += ["## Data quality", ""] + [f"* {n}" for n in s["data_quality"]] + [""]
    lines += [f"Duration {s['duration_s']:.1f} s.", "",
              "| phase | start (s) | end (s) | duration (s) |", "|---|---|---|---|"]
    lines += [f"| {p['mode']} | {p['start_s']:.2f} | {p['end_s']:.2f} | {p['duration_s']:.2f} |" for p in s["phases"]]
    if "hover" in s:
        h = s["hover"]
        lines += ["", f"Hover (settled part): x-y extent {h['extent_x_m']:.3f} m x {h['extent_y_m']:.3f} m, "
                      f"mean height {h['height_mean_m']:.3f} m"
                  + (f", mean omega_z {h['omega_z_mean_rad_s']:.2f} rad/s." if "omega_z_mean_rad_s" in h else ".")]
    if "transition" in s:
        lines += ["", f"Transition {s['transition']['start_s']:.2f}-{s['transition']['end_s']:.2f} s, "
                      f"altitude lost {s['transition']['altitude_lost_m']:.3f} m."]
    if "altitude" in s:
        a = s["altitude"]
        lines += ["", f"Lowest altitude over the whole flight {a['lowest_m']:.3f} m at {a['lowest_at_s']:.2f} s "
                      f"({a['lowest_in_mode']})"
                  + (f"; from the start of the transition on {a['lowest_after_transition_start_m']:.3f} m, "
                     f"{a['below_transition_start_m']:.3f} m below its start altitude."
                     if "lowest_after_transition_start_m" in a else ".")]
    if "cruise" in s:
        c = s["cruise"]
        lines += ["", f"Cruise {c['duration_s']:.1f} s, mean ground speed {c['ground_speed_mean_m_s']:.2f} m/s, "
                      f"mean height {c['height_mean_m']:.2f} m."]
    lines += ["", "| topic | messages |", "|---|---|"] + [f"| `{k}` | {v} |" for k, v in s["messages"].items()]
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    from thor_msgs_py.recording import RecordingError, read_recording

    from .plotting import plot_recording

    ap = argparse.ArgumentParser(prog="thor-report", description=__doc__)
    ap.add_argument("recording")
    ap.add_argument("--out", default=None, help="folder (default: RECORDING_report)")
    args = ap.parse_args(argv)
    try:
        rec = read_recording(args.recording)
    except RecordingError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if rec.missing_required:
        print(f"error: {args.recording}: missing topics {', '.join(rec.missing_required)}; "
              f"present: {', '.join(sorted(rec.topics)) or 'none'}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path(str(Path(args.recording)).rstrip("/") + "_report")
    out.mkdir(parents=True, exist_ok=True)
    s = summarize(rec)
    plot_recording(rec, out, title=Path(args.recording).name, notes=s["data_quality"])
    for note in s["data_quality"]:
        print(f"thor-report: {args.recording}: {note}", file=sys.stderr)
    (out / "summary.json").write_text(json.dumps(s, indent=1))
    md = to_markdown(s)
    (out / "summary.md").write_text(md)
    print(md)
    print(f"plots and summary in {out}/")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
