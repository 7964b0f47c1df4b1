"""``thor-blind-benchmark``: hidden effects drawn at random, the diagnosis run blind.

Each case simulates a ``lift_test`` (omega_z steps near the ground, hand-launched) of the
Spartan with the full model plus effects from :mod:`.truth_effects` (written apart from the
candidate library), at magnitudes of 1.5-3x a level near the detection limit, some only
briefly active (a 6 s window), some two at once, and parameter-error decoys (the truth's
k_wd, k_wl, k_dd off by up to 15 %, nothing missing), and cyclic-hover null cases
(``hover_box`` of thor_control: the position hold with the once-per-revolution flap
cyclic, nothing hidden; diagnosed against the full model and also the base model, which
may name only physics the truth has and the base lacks). The diagnosis gets the recording
and the nominal vehicle only, and the full model as the model under test.

Prints: detection rate, false naming on null and decoy cases, the confusion matrix,
median parameter error of the named effects, equation-error gain on held-out blocks,
and the wall time.
"""
from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ..model import ModelOptions
from ..params import VehicleParams, load_vehicle
from ..scenarios import run_scenario
from ..sensors import SensorSuite
from . import truth_effects as te
from .analysis import Settings
from .tool import diagnose

EFFECTS = ("wind", "com_offset", "thrust_asymmetry", "motor_lag", "precession_mismatch", "imu_bias", "time_offset")
#: Candidate names (and families) that count as naming each truth effect.
ACCEPT = {
    "wind": {"constant_wind"},
    "com_offset": {"com_offset", "products_of_inertia"},
    "thrust_asymmetry": {"thrust_asymmetry"},
    "motor_lag": {"motor_lag"},
    "precession_mismatch": {"precession_mismatch"},
    "imu_bias": {"imu_bias"},
    "time_offset": {"time_offset"},
}


#: The wrench channels in which each effect's residual shows (for "located, not named").
CHANNEL_OF = {
    "wind": {"force_x_world", "force_y_world"},
    "com_offset": {"torque_x_body", "torque_y_body"},
    "thrust_asymmetry": {"torque_x_body", "torque_y_body"},
    "precession_mismatch": {"torque_x_body", "torque_y_body"},
    "motor_lag": {"torque_z_body"},
    "time_offset": {"torque_z_body"},
    "imu_bias": set(),
}


def draw_effect(kind: str, p: VehicleParams, rng: np.random.Generator, factor: float) -> dict:
    """One hidden effect: its plug-in (or recording edit) and its true parameters."""
    plug: Any
    if kind == "wind":
        force = 0.012 * factor
        ang = rng.uniform(0, 2 * math.pi)
        c = 0.05
        speed = math.sqrt(force / c)
        plug = te.SteadyWind((speed * math.cos(ang), speed * math.sin(ang)), c)
        f = plug.force_at_rest()
        return {"kind": kind, "plugin": plug, "truth": {"constant_wind.f_x [N]": f[0], "constant_wind.f_y [N]": f[1]}}
    if kind == "com_offset":
        d = 1.5e-3 * factor
        ang = rng.uniform(0, 2 * math.pi)
        off = (d * math.cos(ang), d * math.sin(ang))
        plug = te.CentreOfMassShift(off, p.rigid_body.mass_kg * p.environment.gravity_m_s2, 31.0)
        return {"kind": kind, "plugin": plug, "truth": {"com_offset.d_x [m]": off[0], "com_offset.d_y [m]": off[1]}}
    if kind == "thrust_asymmetry":
        eps = 0.01 * factor * rng.choice([-1.0, 1.0])
        return {"kind": kind, "plugin": te.MotorMismatch(p, eps), "truth": {"thrust_asymmetry.eps [-]": eps}}
    if kind == "motor_lag":
        tau = 0.015 * factor
        return {"kind": kind, "plugin": te.LaggingMotors(p, tau), "truth": {"motor_lag.tau_motor [s]": tau}}
    if kind == "precession_mismatch":
        dw = 2.0 * factor * rng.choice([-1.0, 1.0])
        return {"kind": kind, "plugin": te.RotorSpeedMismatch(p, dw), "truth": {"precession_mismatch.dOmega [rad/s]": dw}}
    if kind == "imu_bias":
        axis = int(rng.integers(0, 3))
        gb = np.zeros(3)
        ab = np.zeros(3)
        if rng.uniform() < 0.5:
            gb[axis] = 0.012 * factor * rng.choice([-1.0, 1.0])
        else:
            ab[axis] = 0.12 * factor * rng.choice([-1.0, 1.0])
        return {"kind": kind, "edit": {"gyro_bias": tuple(gb), "accel_bias": tuple(ab)},
                "truth": {"gyro_bias": gb.tolist(), "accel_bias": ab.tolist()}}
    if kind == "time_offset":
        s = 0.015 * factor * rng.choice([-1.0, 1.0])
        return {"kind": kind, "edit": {"actuator_delay_s": s}, "truth": {"time_offset.delta [s]": -s}}
    raise ValueError(kind)


#: Candidates that name physics the truth (``ModelOptions()``) has and the base model lacks:
#: on a cyclic-hover null case diagnosed against the base model, only these are not false.
BASE_MISSING_TRUTH = {"ground_effect_cheeseman_bennett", "disc_drag", "climb_inflow"}


def make_cases(n_effect: int, n_null: int, n_decoy: int, seed: int, n_cyclic: int = 0) -> list[dict]:
    """The case list; the cyclic-hover null cases (``hover_box``: position hold with the
    electronic-swashplate cyclic, the common real-flight case) are drawn last, so that the
    other cases do not change with ``n_cyclic``."""
    rng = np.random.default_rng(seed)
    cases: list[dict] = []
    for i in range(n_effect):
        r = float(rng.uniform())
        style = "single" if r < 0.45 else ("brief" if r < 0.7 else "pair")
        kinds = [str(k) for k in rng.choice(EFFECTS, size=2 if style == "pair" else 1, replace=False)]
        if style == "brief":
            # a brief window only makes sense for a force; edits and lags stay whole
            kinds = [k for k in kinds if k in ("wind", "com_offset", "thrust_asymmetry", "precession_mismatch")] or kinds
        cases.append({"id": f"effect{i:02d}", "style": style, "kinds": kinds, "seed": int(rng.integers(1, 10**6)),
                      "factor": [float(rng.uniform(1.5, 3.0)) for _ in kinds]})
    for i in range(n_null):
        cases.append({"id": f"null{i:02d}", "style": "null", "kinds": [], "seed": int(rng.integers(1, 10**6)),
                      "factor": []})
    for i in range(n_decoy):
        cases.append({"id": f"decoy{i:02d}", "style": "decoy", "kinds": [], "seed": int(rng.integers(1, 10**6)),
                      "factor": [], "decoy": {"k_wd": float(rng.uniform(0.85, 1.15)), "k_wl": float(rng.uniform(0.9, 1.1)),
                                               "k_dd": float(rng.uniform(0.8, 1.2))}})
    for i in range(n_cyclic):
        cases.append({"id": f"cyclic{i:02d}", "style": "cyclic_null", "kinds": [], "seed": int(rng.integers(1, 10**6)),
                      "factor": []})
    return cases


def run_case(case: dict, p: VehicleParams, workdir: Path, duration_s: float, settings: Settings) -> dict:
    """Simulate one case, diagnose it blind, score it."""
    rng = np.random.default_rng(case["seed"])
    effects = [draw_effect(k, p, rng, f) for k, f in zip(case["kinds"], case["factor"])]
    plugins = []
    edit: dict[str, Any] = {}
    for e in effects:
        if "plugin" in e:
            plug = e["plugin"]
            if case["style"] == "brief":
                t0 = float(rng.uniform(2.0, duration_s - 8.0))
                plug = te.Window(plug, t0, t0 + 6.0)
                e["window_s"] = [t0, t0 + 6.0]
            plugins.append((e["kind"], plug))
        else:
            for k, v in e["edit"].items():
                edit[k] = v
    truth_p = p
    if case["style"] == "decoy":
        h = p.hover_aero
        d = case["decoy"]
        truth_p = replace(p, hover_aero=replace(h, k_wd=h.k_wd * d["k_wd"], k_wl=h.k_wl * d["k_wl"], k_dd=h.k_dd * d["k_dd"]))
    rec = workdir / case["id"]
    # hover_box comes from thor_control (all_scenarios() merges it in when installed)
    scenario = "hover_box" if case["style"] == "cyclic_null" else "lift_test"
    summ = run_scenario(truth_p, scenario, case["seed"], rec, duration_s=duration_s, options=ModelOptions(),
                        extra_physics=tuple(plugins))
    if summ.error:
        return {**_public(case), "error": summ.error}
    if edit:
        rec2 = workdir / (case["id"] + "_edited")
        te.rewrite_recording(rec, rec2, **edit)
        shutil.rmtree(rec, ignore_errors=True)
        rec = rec2
    res = diagnose(rec, p, "full", settings=settings, rollouts=False)
    base_named: list[str] = []
    if case["style"] == "cyclic_null":
        # the demo's question (issue 6): the base model on a steady cyclic hover may name
        # only physics the truth has and the base lacks, or nothing
        fb = diagnose(rec, p, "base", settings=settings, rollouts=False).findings
        base_named = sorted({e["candidate"] for e in fb["named"]} | {a for e in fb["named"]
                                                                     for a in e.get("ambiguous_with", [])})
    shutil.rmtree(rec, ignore_errors=True)
    f = res.findings
    named: set[str] = set()
    primary: set[str] = {e["candidate"] for e in f["named"]} | ({"imu_bias"} if f["imu"]["named"] else set())
    truth_kinds = [str(e["kind"]) for e in effects]
    accepted = set().union(*[ACCEPT[k] for k in truth_kinds]) if truth_kinds else set()
    false_named = []
    for e in f["named"]:
        group = {e["candidate"], *e.get("ambiguous_with", [])}
        named |= group
        # an "ambiguous between A, B" that contains the truth names it; otherwise each is wrong
        if not group & accepted:
            false_named += sorted(group)
    if f["imu"]["named"]:
        named.add("imu_bias")
        if "imu_bias" not in accepted:
            false_named.append("imu_bias")
    unexplained = [u["channel"] for u in f["unexplained"]]
    hits = {k: bool(ACCEPT[k] & named) for k in truth_kinds}
    # named outright, not only as one member of an "ambiguous between ..."
    clear = {k: bool(ACCEPT[k] & primary) and not any(
        (ACCEPT[k] & {e["candidate"]}) and e.get("ambiguous_with") for e in f["named"]) for k in truth_kinds}
    perr = {}
    params = {r["name"]: r["value"] for r in f["final_parameters"]}
    for e in effects:
        if not hits[e["kind"]]:
            continue
        tr = e["truth"]
        if e["kind"] == "imu_bias":
            est_g = np.array(f["imu"]["gyro_bias_rad_s"]["estimate"])
            est_a = np.array(f["imu"]["accel_bias_m_s2"]["estimate"])
            # the truth is the added bias plus the simulated sensor's own turn-on bias (the
            # scenario's generator draws it first: SensorSuite with the case's seed)
            own = SensorSuite(p, np.random.default_rng(case["seed"]))
            tg = np.array(tr["gyro_bias"]) + (own.gyro_bias if np.any(tr["gyro_bias"]) else 0.0)
            ta = np.array(tr["accel_bias"]) + (own.accel_bias if np.any(tr["accel_bias"]) else 0.0)
            tv, ev = (tg, est_g) if np.any(tg) else (ta, est_a)
            perr[e["kind"]] = float(np.linalg.norm(ev - tv) / np.linalg.norm(tv))
            continue
        keys = [k for k in tr if k in params]
        if len(keys) == len(tr):
            tv = np.array([tr[k] for k in keys])
            ev = np.array([params[k] for k in keys])
            perr[e["kind"]] = float(np.linalg.norm(ev - tv) / np.linalg.norm(tv))
    return {**_public(case), "truth": truth_kinds, "named": sorted(named), "hits": hits, "clear": clear,
            "false_named": false_named, "base_named": base_named,
            "base_false_named": sorted(set(base_named) - BASE_MISSING_TRUTH),
            "unexplained": unexplained, "param_error": perr, "gain": f["eqn_error_gain_heldout"],
            "verdict": f["verdict"], "time_s": f["analysis_time_s"]}


def _public(case: dict) -> dict:
    return {k: case[k] for k in ("id", "style", "kinds", "seed", "factor")}


def summarise(results: list[dict]) -> dict:
    eff = [r for r in results if r.get("truth") and "error" not in r]
    null = [r for r in results if r["style"] in ("null", "decoy", "cyclic_null") and "error" not in r]
    cyclic = [r for r in null if r["style"] == "cyclic_null"]
    n_truth = sum(len(r["truth"]) for r in eff)
    n_hit = sum(sum(r["hits"].values()) for r in eff)
    n_clear = sum(sum(r.get("clear", {}).values()) for r in eff)
    false_null = [r["id"] for r in null if r["named"] or r.get("base_false_named")]
    labels = list(EFFECTS)
    cols = sorted({n for r in results if "named" in r for n in r["named"]} | {"(nothing)"})
    conf = {k: {c: 0 for c in cols} for k in labels + ["(null)"]}
    for r in results:
        if "named" not in r:
            continue
        rows = r["truth"] if r.get("truth") else ["(null)"]
        for k in rows:
            if not r["named"]:
                conf[k]["(nothing)"] += 1
            for n in r["named"]:
                conf[k][n] += 1
    # not named, but the generic fallback put an unexplained residual in the effect's channel
    located = sum(1 for r in eff for k in r["truth"] if not r["hits"][k] and CHANNEL_OF[k] & set(r["unexplained"]))
    perr = [v for r in eff for v in r["param_error"].values()]
    extra_names = sum(len(r["false_named"]) for r in eff)
    return {
        "effect_cases": len(eff), "null_cases": len(null), "effects_hidden": n_truth, "effects_named": n_hit,
        "detection_rate": n_hit / n_truth if n_truth else float("nan"),
        "located_not_named": located,
        "named_unambiguously": n_clear,
        "named_or_located_rate": (n_hit + located) / n_truth if n_truth else float("nan"),
        "false_naming_rate_null": len(false_null) / len(null) if null else float("nan"), "false_null_ids": false_null,
        "cyclic_null_cases": len(cyclic),
        "cyclic_base_named": {r["id"]: r.get("base_named", []) for r in cyclic},
        "wrong_extra_names_in_effect_cases": extra_names,
        "median_param_error": float(np.median(perr)) if perr else float("nan"),
        "param_errors": sorted(round(v, 3) for v in perr),
        "median_heldout_gain_effect_cases": float(np.median([r["gain"] for r in eff])) if eff else float("nan"),
        "errors": [r["id"] for r in results if "error" in r], "confusion": conf,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="thor-blind-benchmark", description=__doc__.split("\n\n")[0])
    ap.add_argument("--effects", type=int, default=40, help="recordings with hidden effects (default 40)")
    ap.add_argument("--null", type=int, default=10, help="recordings with nothing hidden (default 10)")
    ap.add_argument("--decoys", type=int, default=6, help="parameter-error decoys (default 6)")
    ap.add_argument("--cyclic", type=int, default=3,
                    help="cyclic-hover null cases (hover_box, diagnosed against the full and the base model; default 3)")
    ap.add_argument("--duration", type=float, default=20.0, help="seconds per recording (default 20)")
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--json", default=None, help="write all case results here")
    a = ap.parse_args(argv)
    if a.effects < 0 or a.null < 0 or a.decoys < 0 or a.cyclic < 0 or not (12.0 <= a.duration <= 120.0):
        print("thor-blind-benchmark: counts must be >= 0 and --duration within 12..120 s", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    p = load_vehicle("spartan")
    cases = make_cases(a.effects, a.null, a.decoys, a.seed, a.cyclic)
    results = []
    with tempfile.TemporaryDirectory(prefix="thor_blind_") as tmp:
        for c in cases:
            try:
                r = run_case(c, p, Path(tmp), a.duration, Settings())
            except Exception as exc:  # noqa: BLE001 - one failed case is reported, the rest run
                r = {**_public(c), "error": f"{type(exc).__name__}: {exc}"}
            results.append(r)
            tag = "ERROR " + r["error"] if "error" in r else (
                f"truth={r['truth'] or '-'} named={r['named'] or '-'} perr={ {k: round(v, 3) for k, v in r['param_error'].items()} }"
                + (f" base-model named={r['base_named'] or '-'}" if r["style"] == "cyclic_null" else ""))
            print(f"{c['id']:>8} {c['style']:>6}  {tag}", flush=True)
    s = summarise(results)
    wall = time.perf_counter() - t0
    print()
    print(f"detection rate: {s['effects_named']}/{s['effects_hidden']} = {s['detection_rate']:.1%}")
    print(f"  of which named unambiguously: {s['named_unambiguously']} (the rest within an 'ambiguous between ...')")
    print(f"not named but located by the fallback (unexplained residual in the effect's channel): "
          f"{s['located_not_named']}; named or located: {s['named_or_located_rate']:.1%}")
    print(f"false naming on null + decoy + cyclic-hover cases: {len(s['false_null_ids'])}/{s['null_cases']} = "
          f"{s['false_naming_rate_null']:.1%} {s['false_null_ids']}")
    if s["cyclic_null_cases"]:
        print(f"cyclic-hover null cases against the base model (only {sorted(BASE_MISSING_TRUTH)} are not false): "
              f"{s['cyclic_base_named']}")
    print(f"wrong extra names in effect cases: {s['wrong_extra_names_in_effect_cases']}")
    print(f"median parameter error of named effects: {s['median_param_error']:.1%} (n = {len(s['param_errors'])})")
    print(f"median held-out equation-error gain (effect cases): {s['median_heldout_gain_effect_cases']:.3f}")
    print("confusion (rows: hidden effect; columns: named):")
    cols = sorted({c for row in s["confusion"].values() for c, v in row.items() if v} | {"(nothing)"})
    print("  " + " " * 20 + " ".join(f"{c[:10]:>10}" for c in cols))
    for k, row in s["confusion"].items():
        print(f"  {k:>20} " + " ".join(f"{row.get(c, 0):>10}" for c in cols))
    print(f"wall time: {wall:.1f} s for {len(cases)} recordings")
    if a.json:
        Path(a.json).write_text(json.dumps({"summary": s, "cases": results, "wall_time_s": wall}, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
