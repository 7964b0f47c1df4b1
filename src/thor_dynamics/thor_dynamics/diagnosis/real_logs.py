"""Every SAM development log through ``thor-import`` and ``thor-diagnose``, and the verdict table.

    python -m thor_dynamics.diagnosis.real_logs ../shared/data/monocopter-ocp [--out DIR] [--markdown]

Each .mat file under the folder is imported with the built-in mapping of its log generation
and wing (:func:`thor_msgs_py.importers.survey.sam_mapping_name`: told apart by its fields
and its name, nothing per file) and diagnosed against the vehicle description of its wing
(``sam-short``, ``sam-long``, ``sam-ultralight``) with the lumped hover model. The same
command runs any other flight of these vehicles the same way.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import warnings
from pathlib import Path
from typing import Any

from .flight import DiagnosisInputError
from .tool import diagnose


def wing_of(path: Path) -> str:
    name = path.name.lower()
    return "sam-ultralight" if "ultralight" in name else "sam-long" if "long" in name else "sam-short"


def run(folder: Path, out: Path | None = None) -> list[dict[str, Any]]:
    from thor_msgs_py.importers.core import import_log
    from thor_msgs_py.importers.mapping import ImportFailure, load_mapping
    from thor_msgs_py.importers.survey import sam_generation, sam_mapping_name

    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="thor_real_") as tmp:
        for i, path in enumerate(sorted(folder.rglob("*.mat"))):
            rel = str(path.relative_to(folder))
            row: dict[str, Any] = {"file": rel, "generation": sam_generation(path), "vehicle": wing_of(path)}
            rec = Path(tmp) / f"rec{i}"
            try:
                imp = import_log(str(path), load_mapping(sam_mapping_name(path)), str(rec))
                row["kept_s"] = round(sum(b - a for a, b in imp.metadata.get("kept", [])), 1) if hasattr(imp, "metadata") \
                    else None
            except ImportFailure as exc:
                row["verdict"] = f"import failed: {exc}"
                rows.append(row)
                continue
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    res = diagnose(rec, row["vehicle"], rollouts=False,
                                   out=None if out is None else out / path.stem)
            except DiagnosisInputError as exc:
                row["verdict"] = f"not analysed: {exc}"
                rows.append(row)
                continue
            f = res.findings
            seg = next((s for s in f["segments"] if s.get("analysed")), None)
            row["usable_s"] = f["usable_s"]
            row["verdict"] = f["verdict"]
            if seg is not None:
                row["channels"] = seg["channels_assessed"]
                for r in seg["recalibration"]:
                    if r["fitted"]:
                        row[r["name"]] = (round(r["value"], 4), None if r["sigma"] is None else round(r["sigma"], 4))
                row["named"] = [e["candidate"] for e in seg["named"]]
                row["named_values"] = {k: round(v, 4) for e in seg["named"] for k, v in {**e["values"], **e["nonlinear"]}.items()}
                row["suspected"] = [e["candidate"] for e in seg["suspected"]]
                row["unexplained"] = [u["channel"] for u in seg["unexplained"]]
            rows.append(row)
    return rows


def table(rows: list[dict[str, Any]]) -> str:
    head = "| file | gen | vehicle | usable s | lift scale | thrust scale | verdict |"
    lines = [head, "|---|---|---|---|---|---|---|"]
    for r in rows:
        def pm(key: str) -> str:
            v = r.get(key)
            return "-" if v is None else f"{v[0]:.3f} +- {v[1]:.3f}" if v[1] is not None else f"{v[0]:.3f}"
        lines.append(f"| {Path(r['file']).name} | {r['generation']} | {r['vehicle']} | {r.get('usable_s', '-')} | "
                     f"{pm('lumped.lift_scale')} | {pm('lumped.thrust_scale')} | {r['verdict']} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m thor_dynamics.diagnosis.real_logs", description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", help="folder of SAM .mat logs (e.g. ../shared/data/monocopter-ocp)")
    ap.add_argument("--out", default=None, help="write each log's report into DIR/<log name>/")
    ap.add_argument("--json", default=None, help="write the rows as JSON")
    a = ap.parse_args(argv)
    folder = Path(a.folder)
    if not folder.is_dir():
        print(f"real_logs: {a.folder}: not a folder", file=sys.stderr)
        return 2
    rows = run(folder, None if a.out is None else Path(a.out))
    if not rows:
        print(f"real_logs: {a.folder}: no .mat files", file=sys.stderr)
        return 2
    print(table(rows))
    if a.json:
        import json

        Path(a.json).write_text(json.dumps(rows, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
