"""Where a null flight's finding comes from: the blind benchmark's null twin of one seed flown
again with parts of its imperfections taken away, each diagnosed with the full model; prints
per variant the verdict, how far the craft drifted, and one candidate's likelihood ratio and
estimate (whatever its level).

    python -m thor_dynamics.diagnosis.null_ablation --seed 9302 [--scenario lift_test] [--candidate constant_wind]
        [--variants all,none,com,asym,rotor,k_wl,k_wd,align,all-ideal-sensors,com-ideal-sensors]
        [--launch-velocities 0,0.07]
    python -m thor_dynamics.diagnosis.null_ablation --seed 9410 --scenario cruise_orbit --candidate cruise_lift_curve
        --variants all,none,section,cd0,cl_delta,cm_delta,all-ideal-sensors

Variants: ``all`` is the benchmark's null (every imperfection of the seed, ``blind_benchmark.
imperfections``, and on THOR-Mini's cruise orbit ``section_imperfections``); ``none`` a
perfect craft; ``com``, ``asym``, ``rotor``, ``k_wl``, ``k_wd``, ``align`` one imperfection
alone (CoM shift, thrust asymmetry, rotor-speed mismatch, the two hover-aero factors, the
mocap misalignment); ``section`` the wing section's three factors together, ``cd0``,
``cl_delta``, ``cm_delta`` one of them (cruise only); a suffix ``-ideal-sensors`` flies that
variant with noise- and bias-free sensors, ``-no-sensor-noise`` with the sensors' turn-on
biases only, ``-no-sensor-biases`` with their noise only (the same draw). The flights use the seed's own generator, so ``all`` is
the benchmark's null flight bit for bit. A finding that appears only when the craft drifts,
only with noise, or only with one imperfection says which of those it is made of.
``--launch-velocities`` flies every variant of the (hand-launched) lift test once per release
speed along world x, e.g. the perfect airframe made to drift without any imperfection.
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ..params import VehicleParams, load_vehicle
from ..scenarios import run_scenario
from . import blind_benchmark as bb
from . import truth_effects as te
from .tool import diagnose

SINGLE = ("com", "asym", "rotor", "k_wl", "k_wd", "align")
SECTION = ("section", "cd0", "cl_delta", "cm_delta")
VARIANTS = ("all", "none") + SINGLE + SECTION
SCENARIOS = ("hover_box", "lift_test", "cruise_orbit")
#: Variant suffix -> (sensor noise, sensor biases).
SENSOR_SUFFIXES = {"-ideal-sensors": (False, False), "-no-sensor-noise": (False, True),
                   "-no-sensor-biases": (True, False)}


def variant_inputs(p0: VehicleParams, seed: int, variant: str
                   ) -> tuple[VehicleParams, list[Any], dict, tuple[bool, bool]]:
    """(truth vehicle, plug-ins, recording edit, (sensor noise, sensor biases)) of one variant
    of ``seed``'s null."""
    sensors, base = (True, True), variant
    for suffix, flags in SENSOR_SUFFIXES.items():
        if variant.endswith(suffix):
            sensors, base = flags, variant[:-len(suffix)]
    if base not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r} (known: {', '.join(VARIANTS)}, each with or without "
                         f"one of {', '.join(SENSOR_SUFFIXES)})")
    truth_p, plugs, imp = bb.imperfections(p0, np.random.default_rng(seed))
    edit = {"mocap_misalignment": tuple(imp["mocap_misalignment_rad"])}
    transforms = p0.actuators.has_collective_servo
    if base in SECTION and not transforms:
        raise ValueError(f"variant {variant!r}: only a transforming vehicle (the cruise orbit) has section imperfections")
    sec_p = bb.section_imperfections(p0, np.random.default_rng([seed, 0x5EC]))[0] if transforms else p0
    if base == "all":
        if transforms:
            truth_p = replace(truth_p, section=sec_p.section)
        return truth_p, plugs, edit, sensors
    if base in SECTION:
        s0, s1 = p0.section, sec_p.section
        keep = ("cd0", "cl_delta", "cm_delta") if base == "section" else (base,)
        return replace(p0, section=replace(s0, **{k: getattr(s1, k) for k in keep})), [], {}, sensors
    h = p0.hover_aero
    keep_p = {"k_wl": replace(p0, hover_aero=replace(h, k_wl=truth_p.hover_aero.k_wl)),
              "k_wd": replace(p0, hover_aero=replace(h, k_wd=truth_p.hover_aero.k_wd))}
    plug = {"com": plugs[0], "asym": plugs[1], "rotor": plugs[2]}
    return (keep_p.get(base, p0), [plug[base]] if base in plug else [],
            edit if base == "align" else {}, sensors)


def fly(seed: int, scenario: str, variant: str, out: Path, duration_s: float,
        launch_velocity_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> tuple[Path, str | None]:
    p0 = load_vehicle(bb.VEHICLE_OF[scenario])
    truth_p, plugs, edit, (noise, biases) = variant_inputs(p0, seed, variant)
    extra = (("truth", te.Sum(plugs)),) if plugs else ()
    s = run_scenario(truth_p, scenario, seed, out, duration_s=duration_s, extra_physics=extra, sensor_noise=noise,
                     sensor_biases=biases, launch_velocity_m_s=launch_velocity_m_s)
    if s.error or not edit:
        return out, s.error
    out2 = out.parent / (out.name + "_edited")
    te.rewrite_recording(out, out2, **edit)
    shutil.rmtree(out, ignore_errors=True)
    return out2, None


def run(seed: int, scenario: str, variants: list[str], candidate: str, duration_s: float = bb.DURATION_S,
        launch_velocities: tuple[float, ...] = (0.0,)) -> list[dict]:
    """Each variant flown and diagnosed, once per hand-launch speed of ``launch_velocities``
    (m/s, world x: a perfect airframe made to drift as far as an imperfect one does)."""
    p0 = load_vehicle(bb.VEHICLE_OF[scenario])
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for v, vx in ((v, vx) for vx in launch_velocities for v in variants):
            rec, err = fly(seed, scenario, v, Path(tmp) / f"{v}_{vx:g}", duration_s, (vx, 0.0, 0.0))
            v = v if vx == 0.0 else f"{v} @ {vx:g} m/s"
            row: dict = {"variant": v, "error": err}
            if err is None:
                row["drift_m"] = bb.imprint_metrics(rec, p0)["box"]
                res = diagnose(rec, p0, "full", rollouts=False)
                seg = next(s for s in res.segments if s.selector is not None)
                row["verdict"] = res.verdict
                ev = next((e for e in seg.findings["tested"] if e["candidate"] == candidate and "lr" in e), None)
                if ev is not None:
                    row.update(lr=ev["lr"], bar=ev["bar"], values=ev["values"], se=ev["se"])
            rows.append(row)
            shutil.rmtree(rec, ignore_errors=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m thor_dynamics.diagnosis.null_ablation",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, required=True, help="benchmark seed whose null is flown")
    ap.add_argument("--scenario", default="lift_test", help=f"one of {', '.join(SCENARIOS)} (default lift_test)")
    ap.add_argument("--candidate", default="constant_wind", help="library candidate to report (default constant_wind)")
    ap.add_argument("--variants", default="all,none," + ",".join(SINGLE) + ",all-ideal-sensors,com-ideal-sensors")
    ap.add_argument("--launch-velocities", default="0",
                    help="hand-launch speeds, m/s along world x, comma-separated: each variant is flown at each "
                         "(default 0; lift_test only: a perfect airframe made to drift)")
    a = ap.parse_args(argv)
    from .library import LIBRARY

    variants = [v.strip() for v in a.variants.split(",") if v.strip()]
    try:
        if a.scenario not in SCENARIOS:
            raise ValueError(f"--scenario {a.scenario!r}: must be one of {', '.join(SCENARIOS)}")
        if a.candidate not in {c.name for c in LIBRARY}:
            raise ValueError(f"--candidate {a.candidate!r}: not in the library ({', '.join(c.name for c in LIBRARY)})")
        if not variants:
            raise ValueError("--variants: empty")
        try:
            speeds = tuple(float(x) for x in a.launch_velocities.split(",") if x.strip())
        except ValueError:
            raise ValueError(f"--launch-velocities {a.launch_velocities!r}: not comma-separated numbers") from None
        if not speeds or not all(np.isfinite(speeds)) or (a.scenario != "lift_test" and any(speeds)):
            raise ValueError(f"--launch-velocities {a.launch_velocities!r}: finite numbers, non-zero only with "
                             "--scenario lift_test (the hand-launched one)")
        for v in variants:
            variant_inputs(load_vehicle(bb.VEHICLE_OF[a.scenario]), 0, v)
    except ValueError as exc:
        print(f"null_ablation: {exc}", file=sys.stderr)
        return 2
    print(f"seed {a.seed}, {a.scenario}, candidate {a.candidate}")
    for r in run(a.seed, a.scenario, variants, a.candidate, launch_velocities=speeds):
        if r["error"]:
            print(f"  {r['variant']:30s} flight stopped: {r['error']}")
            continue
        ev = ""
        if "lr" in r:
            vals = ", ".join(f"{k.split('.', 1)[1]} {r['values'][k]:+.4g} +- {r['se'][k]:.2g}" for k in r["values"])
            ev = f" | LR {r['lr']:.1f} (bar {r['bar']:.1f}): {vals}"
        print(f"  {r['variant']:30s} drift {r['drift_m']:.3f} m | {r['verdict']}{ev}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
