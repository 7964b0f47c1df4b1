"""Import every SAM development log and print the survey table of docs/import.md.

    python -m thor_msgs_py.importers.survey ../shared/data/monocopter-ocp [--markdown]

Each .mat file under the folder is imported (a dry run: nothing is written) with the
built-in mapping of its log generation, told apart by its fields as the README's file
format table does (G1: no ``motor_actual_cmd``; G2: it, position (N,3); G3: position (N,6)
without ``yawrate``; G4: ``yawrate``), and of its wing, by the words ``long`` /
``ultralight`` in the file name (SAM-short otherwise; only G4 maps differ by wing, in the
spin sign).

``--spin`` prints, for every file, the direction in which the tracked point's
once-per-revolution wobble turns (the point is off the spin axis, so it turns with the
body): the mean rate of the 3-15 Hz band of the horizontal position about z up, against
the median ``yawrate`` without spikes. This is the measurement behind the spin sign of
the G4 mappings.
"""
from __future__ import annotations

import argparse
import re
import sys
from dataclasses import dataclass
from pathlib import Path

from thor_msgs_py.importers.core import ImportResult, import_log
from thor_msgs_py.importers.mapping import ImportFailure, load_mapping


def sam_generation(path: Path) -> str:
    """G1..G4 of a SAM .mat log, from its field names (README "File format")."""
    import scipy.io

    fields = {name for name, _shape, _cls in scipy.io.whosmat(str(path))}
    shapes = {name: shape for name, shape, _cls in scipy.io.whosmat(str(path))}
    if "yawrate" in fields:
        return "G4"
    if "motor_actual_cmd" not in fields:
        return "G1"
    xyz = shapes.get("Monocopter_XYZ", (0, 0))
    return "G3" if len(xyz) == 2 and xyz[1] == 6 else "G2"


def sam_mapping_name(path: Path) -> str:
    """The built-in mapping for a SAM log: its generation, and for G4 its wing."""
    gen = sam_generation(path)
    if gen != "G4":
        return f"sam_{gen.lower()}"
    name = path.name.lower()
    wing = "ultralight" if "ultralight" in name else "long" if "long" in name else "short"
    return f"sam_g4_{wing}"


@dataclass
class Row:
    file: str
    generation: str
    mapping: str
    result: ImportResult | None
    error: str = ""


def survey(folder: Path) -> list[Row]:
    rows = []
    for path in sorted(folder.rglob("*.mat")):
        name = sam_mapping_name(path)
        try:
            result = import_log(str(path), load_mapping(name), None)
            rows.append(Row(str(path.relative_to(folder)), sam_generation(path), name, result))
        except ImportFailure as exc:
            rows.append(Row(str(path.relative_to(folder)), sam_generation(path), name, None, str(exc)))
    return rows


def readme_flying(folder: Path) -> dict[str, float]:
    """The README's "flying" figure per file path (for the cross-check column), if any."""
    readme = folder / "README.md"
    if not readme.is_file():
        return {}
    rows = re.findall(r"- `([^`]+\.mat)` \([^)]*\) [^;]*; log [\d.]+ s, flying ([\d.]+) s",
                      readme.read_text(encoding="utf-8"))
    return {path: float(fly) for path, fly in rows}


def table(rows: list[Row], markdown: bool, flying: dict[str, float]) -> str:
    head = ["file", "gen", "vehicle", "log s", "kept free-flight s", "README flying s", "spans",
            "gaps", "jitter intervals", "channels"]
    lines = []
    if markdown:
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        if r.result is None:
            cells = [Path(r.file).name, r.generation, "-", "-", "-", "-", "-", "-", "-", f"error: {r.error}"]
        else:
            m = r.result.metadata
            gaps = sum(d["gaps"] for d in m["jitter"].values())
            jitter = sum(d["jitter_intervals"] for d in m["jitter"].values())
            ch = m["channels"]
            chans = ["position"] if ch["position"] else []
            chans += [f"gyro {''.join(ch['gyro'])}"] if ch["gyro"] else []
            chans += ["command"]
            fly = flying.get(r.file)
            cells = [Path(r.file).name, r.generation, m["vehicle"], f"{m['log_s']:.1f}",
                     f"{m['kept_s']:.1f}", "-" if fly is None else f"{fly:.1f}",
                     str(len(m["kept"])), str(gaps), str(jitter),
                     ", ".join(chans)]
        lines.append("| " + " | ".join(cells) + " |" if markdown else "  ".join(cells))
    return "\n".join(lines)


def wobble(path: Path) -> tuple[float, float, float, float]:
    """(signed wobble rate about z up rad/s, median yawrate rad/s or NaN, amplitude m,
    fraction of time the 1 Hz low-passed position (the trajectory) turns counter-clockwise)."""
    import numpy as np
    import scipy.io
    from scipy.signal import butter, sosfiltfilt

    d = scipy.io.loadmat(str(path))
    t = d["Data_time"].ravel()
    tu = np.arange(t[0], t[-1], 0.004)  # resampled at the nominal 250 Hz loop rate
    x = np.interp(tu, t, d["Monocopter_XYZ"][:, 0])
    y = np.interp(tu, t, d["Monocopter_XYZ"][:, 1])
    sos = butter(4, [3.0, 15.0], btype="band", fs=250.0, output="sos")
    xh, yh = sosfiltfilt(sos, x), sosfiltfilt(sos, y)
    rate = float(np.polyfit(tu, np.unwrap(np.arctan2(yh, xh)), 1)[0])
    yaw = d["yawrate"].ravel() if "yawrate" in d else np.array([np.nan])
    low = butter(2, 1.0, fs=250.0, output="sos")
    xl, yl = sosfiltfilt(low, x), sosfiltfilt(low, y)
    ccw = float(np.mean(xl * np.gradient(yl, tu) - yl * np.gradient(xl, tu) > 0))
    return rate, float(np.median(yaw[~(yaw > 300)])), float(np.median(np.hypot(xh, yh))), ccw


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m thor_msgs_py.importers.survey",
                                description="Import every SAM .mat log of a folder (dry run) and "
                                            "print one line per file.")
    p.add_argument("folder", type=Path)
    p.add_argument("--markdown", action="store_true", help="a markdown table (docs/import.md)")
    p.add_argument("--spin", action="store_true",
                   help="print the turning direction of the position wobble instead")
    args = p.parse_args(argv)
    if not args.folder.is_dir():
        print(f"survey: error: {args.folder}: not a folder", file=sys.stderr)
        return 2
    if args.spin:
        print("| file | gen | wobble rate about z up (rad/s) | median yawrate (rad/s) | wobble amplitude (cm) "
              "| trajectory turns counter-clockwise (fraction of time) |")
        print("|---|---|---|---|---|---|")
        for path in sorted(args.folder.rglob("*.mat")):
            gen = sam_generation(path)
            if gen in ("G3", "G4"):
                rate, yaw, amp, ccw = wobble(path)
                print(f"| {path.name} | {gen} | {rate:+.1f} ({'counter-clockwise' if rate > 0 else 'clockwise'}) "
                      f"| {yaw:.1f} | {100 * amp:.1f} | {ccw:.2f} |")
        return 0
    rows = survey(args.folder)
    if not rows:
        print(f"survey: error: {args.folder}: no .mat file in it", file=sys.stderr)
        return 2
    print(table(rows, args.markdown, readme_flying(args.folder)))
    return 1 if any(r.result is None for r in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
