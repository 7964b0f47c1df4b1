"""How the cruise-wind estimate scales with the wind: THOR-Mini's cruise orbit flown in steady
winds of the given speeds (through the model's own aerodynamics, ``truth_effects.ModelWind``),
each diagnosed with the model that leaves the wind out; prints the verdict and the estimate.

    python -m thor_dynamics.diagnosis.wind_sweep --speeds 0.05,0.2,0.4,0.8 [--seed 20]
    python -m thor_dynamics.diagnosis.wind_sweep --lift-curve=-0.01,-0.02,0.01,0.02 [--seed 20]

The wind blows from the direction (0.8, 0.6, 0) of the world frame; the flights last 20 s.
``--lift-curve`` flies the same orbit with the wing section's lift scaled by (1 + k_L)
(``truth_effects.CruiseSectionMismatch``, no stall shift) instead, and prints the fitted
``cruise_lift_curve.k_L``.
"""
from __future__ import annotations

import argparse
import math
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

from ..model import ModelOptions
from ..params import load_vehicle
from ..scenarios import run_scenario
from . import truth_effects as te
from .tool import diagnose

DIRECTION = (0.8, 0.6)


def _orbit(mini: Any, out: Path, seed: int, duration_s: float, plug: Any, candidate: str,
           keys: tuple[str, ...]) -> dict:
    """Fly the cruise orbit with ``plug``, diagnose it with the full model; the verdict and, if
    ``candidate`` is named in CRUISE, its values and standard errors at ``keys``."""
    s = run_scenario(mini, "cruise_orbit", seed, out, duration_s=duration_s, extra_physics=(("truth", plug),))
    row: dict = {"error": s.error}
    if s.error is None:
        res = diagnose(out, mini, "full", rollouts=False)
        seg = next(x for x in res.findings["segments"] if x["regime"] == "CRUISE")
        e = next((e for e in seg["named"] if e["candidate"] == candidate), None)
        row["verdict"] = res.verdict
        if e is not None:
            row["estimate"] = tuple(e["values"][k] for k in keys)
            row["se"] = tuple(e["se"][k] for k in keys)
    shutil.rmtree(out, ignore_errors=True)
    return row


def sweep(speeds: list[float], seed: int, duration_s: float = 20.0) -> list[dict]:
    mini = load_vehicle("mini")
    keys = ("cruise_wind.w_x [m/s]", "cruise_wind.w_y [m/s]")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for w in speeds:
            truth = (DIRECTION[0] * w, DIRECTION[1] * w)
            plug = te.ModelWind(mini, ModelOptions(), (truth[0], truth[1], 0.0))
            rows.append({"speed": w, "truth": truth,
                         **_orbit(mini, Path(tmp) / f"wind_{w:g}", seed, duration_s, plug, "cruise_wind", keys)})
    return rows


def lift_curve_sweep(ks: list[float], seed: int, duration_s: float = 20.0) -> list[dict]:
    mini = load_vehicle("mini")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in ks:
            plug = te.CruiseSectionMismatch(mini, k, 0.0)
            row = _orbit(mini, Path(tmp) / f"kl_{k:g}", seed, duration_s, plug, "cruise_lift_curve",
                         ("cruise_lift_curve.k_L [-]",))
            if "estimate" in row:
                row["estimate"], row["se"] = row["estimate"][0], row["se"][0]
            rows.append({"k": k, **row})
    return rows


def _numbers(text: str) -> list[float] | None:
    """A comma list of numbers (empty items skipped); None if an item is not a number."""
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m thor_dynamics.diagnosis.wind_sweep", description=__doc__.split("\n")[0])
    ap.add_argument("--speeds", default="0.05,0.2,0.4,0.8", help="comma list of wind speeds, m/s")
    ap.add_argument("--seed", type=int, default=20)
    ap.add_argument("--lift-curve", default=None, metavar="K_LIST",
                    help="comma list of lift-curve scales k_L to fly instead of winds")
    a = ap.parse_args(argv)
    if a.lift_curve is not None:
        ks = _numbers(a.lift_curve)
        if not ks or any(not math.isfinite(k) or abs(k) >= 0.5 for k in ks):
            print(f"--lift-curve: {a.lift_curve!r}: give one or more scales k_L with |k_L| < 0.5", file=sys.stderr)
            return 2
        print("k_L | fitted k_L +- se | verdict")
        for r in lift_curve_sweep(ks, a.seed):
            if r["error"]:
                print(f"{r['k']:g} | flight failed: {r['error']}")
            elif "estimate" in r:
                print(f"{r['k']:g} | {r['estimate']:.4f} +- {r['se']:.4f} | {r['verdict']}")
            else:
                print(f"{r['k']:g} | - | {r['verdict']}")
        return 0
    speeds = _numbers(a.speeds)
    if speeds is None:
        print(f"--speeds: {a.speeds!r} is not a comma list of numbers", file=sys.stderr)
        return 2
    if not speeds or any(not math.isfinite(v) or v < 0 for v in speeds):
        print(f"--speeds: {a.speeds!r}: give one or more speeds >= 0", file=sys.stderr)
        return 2
    print("wind m/s | truth (x, y) | estimate (x, y) +- se | |estimate - truth| / |w| | verdict")
    for r in sweep(speeds, a.seed):
        if r["error"]:
            print(f"{r['speed']:g} | flight failed: {r['error']}")
            continue
        tx, ty = r["truth"]
        if "estimate" in r:
            ex, ey = r["estimate"]
            sx, sy = r["se"]
            rel = math.hypot(ex - tx, ey - ty) / max(math.hypot(tx, ty), 1e-12)
            print(f"{r['speed']:g} | {tx:.3f}, {ty:.3f} | {ex:.3f} +- {sx:.3f}, {ey:.3f} +- {sy:.3f} | {100 * rel:.0f} % "
                  f"| {r['verdict']}")
        else:
            print(f"{r['speed']:g} | {tx:.3f}, {ty:.3f} | - | - | {r['verdict']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
