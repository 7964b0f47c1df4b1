"""What the diagnosis names for a CoM offset flown through the model's own forces
(``truth_effects.ForceAtOffset``: every model force acts at d from the CoM), on Spartan's
constant-spin position hold and on its spin-rate steps; prints the verdict and the fitted
offset per flight.

    python -m thor_dynamics.diagnosis.com_sweep --offset-mm 0.4 --seeds 31,41,42,43 [--scenarios hover_box,lift_test]

The offset points along (0.8, 0.6) of the body frame; the flights last 20 s.
"""
from __future__ import annotations

import argparse
import math
import shutil
import sys
import tempfile
from pathlib import Path

from ..model import ModelOptions
from ..params import load_vehicle
from ..scenarios import run_scenario
from . import truth_effects as te
from .tool import diagnose

DIRECTION = (0.8, 0.6)
SCENARIOS = ("hover_box", "lift_test")


def sweep(offset_m: float, seeds: list[int], scenarios: list[str], duration_s: float = 20.0) -> list[dict]:
    sp = load_vehicle("spartan")
    d = (DIRECTION[0] * offset_m, DIRECTION[1] * offset_m)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for sc in scenarios:
            for seed in seeds:
                out = Path(tmp) / f"{sc}_{seed}"
                s = run_scenario(sp, sc, seed, out, duration_s=duration_s,
                                 extra_physics=(("truth", te.ForceAtOffset(sp, ModelOptions(), d)),))
                row: dict = {"scenario": sc, "seed": seed, "truth": d, "error": s.error}
                if s.error is None:
                    res = diagnose(out, sp, "full", rollouts=False)
                    seg = next(x for x in res.findings["segments"] if x.get("analysed"))
                    vals = {r["name"]: r["value"] for r in seg["final_parameters"]}
                    row["verdict"] = res.verdict
                    row["estimate"] = (vals.get("com_offset.d_x [m]"), vals.get("com_offset.d_y [m]"))
                rows.append(row)
                shutil.rmtree(out, ignore_errors=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m thor_dynamics.diagnosis.com_sweep", description=__doc__.split("\n\n")[0])
    ap.add_argument("--offset-mm", type=float, default=0.4, help="CoM offset, mm (default 0.4)")
    ap.add_argument("--seeds", default="31,41,42,43", help="comma list of flight seeds")
    ap.add_argument("--scenarios", default=",".join(SCENARIOS), help=f"comma list of {', '.join(SCENARIOS)}")
    a = ap.parse_args(argv)
    try:
        seeds = [int(v) for v in a.seeds.split(",") if v.strip()]
    except ValueError:
        print(f"--seeds: {a.seeds!r} is not a comma list of integers", file=sys.stderr)
        return 2
    scenarios = [v for v in a.scenarios.split(",") if v.strip()]
    bad = [v for v in scenarios if v not in SCENARIOS]
    if bad or not scenarios:
        print(f"--scenarios: {a.scenarios!r}: give one or more of {', '.join(SCENARIOS)}", file=sys.stderr)
        return 2
    if not seeds or not math.isfinite(a.offset_mm) or not 0 < a.offset_mm <= 5:
        print(f"--offset-mm {a.offset_mm}, --seeds {a.seeds!r}: give an offset in (0, 5] mm and one or more seeds",
              file=sys.stderr)
        return 2
    print("scenario | seed | truth d (mm) | fitted com_offset d (mm) | verdict")
    for r in sweep(a.offset_mm * 1e-3, seeds, scenarios):
        tx, ty = (1e3 * v for v in r["truth"])
        if r["error"]:
            print(f"{r['scenario']} | {r['seed']} | flight failed: {r['error']}")
            continue
        ex, ey = r["estimate"]
        fit = f"{1e3 * ex:.3f}, {1e3 * ey:.3f}" if ex is not None and ey is not None else "-"
        print(f"{r['scenario']} | {r['seed']} | {tx:.3f}, {ty:.3f} | {fit} | {r['verdict']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
