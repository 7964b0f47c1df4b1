"""``thor-sweep``: a scenario flown over seeds x a parameter grid, on the distributed engine.

Each flight is one task of :func:`thor_dynamics.distributed.run_tasks`: the vehicle with
the grid point's parameters (``group.key`` of the vehicle file, e.g. ``hover_aero.k_wl``)
flies the scenario with the seed's sensor noise through
:func:`thor_dynamics.scenarios.run_scenario`, its recording goes to
``OUT/recordings/<key>.mcap`` (written by the worker: on a cluster of several machines OUT
must be on a file system they share), and :func:`fly` reads it back and measures it. The
figures of a flight (ground truth of the simulator, which only simulated flights have):

=======================  ==========================================================
``max_tilt_rad``         largest angle between body z (the spin axis) and world z
``box_x_m``, ``box_y_m`` largest \\|x - x0\\|, \\|y - y0\\| from the start position (the
                         hover_box setpoint is the start), m
``alt_min_m``            lowest and highest altitude, m
``alt_max_m``
``omega_z_err_mean``     mean and RMS of omega_z minus the vehicle's
``omega_z_err_rms``      ``control.omega_z_target_rad_s`` over the last 5 s, rad/s
``messages``             messages per topic of the recording; ``messages_total``
``error``                the run's error if it stopped early (e.g. a NaN), else empty
=======================  ==========================================================

The same task (vehicle, scenario, seed, parameters, duration) gives the same figures on any
worker, in any order (the tests assert it). Results, the manifest and the summary tables
(``summary.csv``, ``summary.json``, ``summary.md``) are written to OUT; a stopped sweep
started again with the same arguments flies only what is missing (docs/scale.md).

``thor-sweep --vehicle spartan --scenario hover_box --seeds 0-7 --grid hover_aero.k_wl=0.0016,0.0017,0.0018
--duration 10 --out /tmp/sweep``
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import functools
import itertools
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .params import ParameterError, VehicleParams, load_vehicle, validate_vehicle

#: The figures of one flight, in the order of the summary table.
METRICS = ("max_tilt_rad", "box_x_m", "box_y_m", "alt_min_m", "alt_max_m", "omega_z_err_mean", "omega_z_err_rms",
           "messages_total")
#: Window at the end of the flight for the omega_z figures, s.
OMEGA_WINDOW_S = 5.0


class SweepError(ValueError):
    """A bad seed list, grid or parameter name (the message names the input)."""


# ------------------------------------------------------------------ inputs


def parse_seeds(text: str) -> list[int]:
    """``"0-7"``, ``"0,3,9"`` or ``"0-3,8"`` -> the seeds, in order, each once."""
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        try:
            if "-" in part:
                a, b = part.split("-", 1)
                lo, hi = int(a), int(b)
                if hi < lo:
                    raise SweepError(f"--seeds {text!r}: range {part!r} runs backwards")
                out.extend(range(lo, hi + 1))
            else:
                out.append(int(part))
        except ValueError:
            raise SweepError(f"--seeds {text!r}: {part!r} is not a seed >= 0 or a range a-b") from None
    if not out:
        raise SweepError(f"--seeds {text!r}: no seed")
    return list(dict.fromkeys(out))


def parse_grid(items: Sequence[str], p: VehicleParams) -> list[dict[str, float]]:
    """``["hover_aero.k_wl=0.0016,0.0017", "motor.k_t=..."]`` -> the grid's points (the cartesian product).

    Each name must be a numeric parameter of ``p``; no item gives one point (the vehicle as loaded).
    """
    axes: list[tuple[str, list[float]]] = []
    for item in items:
        name, sep, values = item.partition("=")
        name = name.strip()
        if not sep or not name or not values.strip():
            raise SweepError(f"--grid {item!r}: expected group.key=v1,v2,...")
        if any(name == n for n, _ in axes):
            raise SweepError(f"--grid {item!r}: {name} is given twice")
        _check_parameter(p, name, item)
        try:
            vals = [float(v) for v in values.split(",") if v.strip()]
        except ValueError:
            raise SweepError(f"--grid {item!r}: the values must be numbers") from None
        if not vals or not all(math.isfinite(v) for v in vals):
            raise SweepError(f"--grid {item!r}: the values must be finite numbers")
        axes.append((name, vals))
    if not axes:
        return [{}]
    names = [n for n, _ in axes]
    return [dict(zip(names, combo)) for combo in itertools.product(*(v for _, v in axes))]


def _check_parameter(p: VehicleParams, name: str, where: str) -> None:
    group, _, key = name.partition(".")
    fields = {f.name for f in dataclasses.fields(p)}
    if group not in fields or group in ("name", "source_file", "sources") or not dataclasses.is_dataclass(getattr(p, group)):
        raise SweepError(f"--grid {where!r}: {group!r} is not a parameter group of {p.name}")
    g = getattr(p, group)
    if key not in {f.name for f in dataclasses.fields(g)}:
        raise SweepError(f"--grid {where!r}: {name!r} is not a parameter of {p.name}")
    value = getattr(g, key)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SweepError(f"--grid {where!r}: {name} is not a number ({value!r})")


def with_overrides(p: VehicleParams, values: dict[str, float]) -> VehicleParams:
    """``p`` with ``group.key`` values replaced, validated as a vehicle file is."""
    groups: dict[str, dict[str, Any]] = {}
    for name, v in values.items():
        _check_parameter(p, name, f"{name}={v}")
        g, _, k = name.partition(".")
        old = getattr(getattr(p, g), k)
        groups.setdefault(g, {})[k] = int(v) if isinstance(old, int) and float(v).is_integer() else float(v)
    out = dataclasses.replace(p, **{g: dataclasses.replace(getattr(p, g), **kv) for g, kv in groups.items()})
    try:
        validate_vehicle(out)
    except ParameterError as exc:
        raise SweepError(f"--grid {values}: {exc}") from None
    return out


def make_tasks(vehicle: str, scenario: str, seeds: Sequence[int], grid: Sequence[dict[str, float]],
               duration_s: float | None, recordings: str | None, sensor_noise: bool = True) -> list[dict[str, Any]]:
    """One task per (grid point, seed): ``key`` ``g<point>-s<seed>``, plain JSON values only."""
    tasks = []
    for gi, point in enumerate(grid):
        for seed in seeds:
            key = f"g{gi:03d}-s{seed:04d}"
            tasks.append({"key": key, "vehicle": vehicle, "scenario": scenario, "seed": int(seed),
                          "duration_s": duration_s, "overrides": dict(point), "sensor_noise": sensor_noise,
                          "recording": None if recordings is None else str(Path(recordings) / f"{key}.mcap")})
    return tasks


# ------------------------------------------------------------------ one flight (a task)


@functools.lru_cache(maxsize=8)
def _vehicle(spec: str) -> VehicleParams:
    return load_vehicle(spec)


def fly(task: dict[str, Any]) -> dict[str, Any]:
    """Fly one sweep task (see :func:`make_tasks`) and measure it (module docstring).

    A top-level function of plain-JSON input and output, as :func:`~thor_dynamics.distributed.run_tasks`
    wants. The recording is written under a temporary name beside its target and renamed
    when the flight ends, so a flight killed half-way leaves no recording in its place.
    """
    from .scenarios import run_scenario

    p = with_overrides(_vehicle(task["vehicle"]), task.get("overrides") or {})
    target = task.get("recording")
    with tempfile.TemporaryDirectory(prefix="thor_sweep_",
                                     dir=None if target is None else Path(target).parent) as tmp:
        rec = Path(tmp) / "flight.mcap"
        wall = time.perf_counter()
        summary = run_scenario(p, task["scenario"], int(task["seed"]), rec, duration_s=task.get("duration_s"),
                               sensor_noise=bool(task.get("sensor_noise", True)))
        flight_s = time.perf_counter() - wall
        out = measure(rec, p)
        if target is not None:
            os.replace(rec, target)
    out.update({"error": summary.error or "", "duration_s": float(summary.duration_s), "flight_wall_s": flight_s})
    return out


def measure(recording: str | Path, p: VehicleParams) -> dict[str, Any]:
    """The figures of the module docstring from a recording's ground truth (None where it has none)."""
    from thor_msgs_py.recording import read_recording

    rec = read_recording(recording)
    messages = {topic: int(n) for topic, (_, n) in sorted(rec.topics.items())}
    out: dict[str, Any] = {m: None for m in METRICS}
    out["messages"] = messages
    out["messages_total"] = sum(messages.values())
    gt = rec.ground_truth
    if gt is None or gt.t.size == 0:
        return out
    q = gt.quaternion
    cos_tilt = 1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2)  # world z of body z, (w, x, y, z)
    pos = gt.position
    w_err = gt.angular_velocity_body[gt.t >= gt.t[-1] - OMEGA_WINDOW_S, 2] - p.control.omega_z_target_rad_s
    out.update({
        "max_tilt_rad": float(np.max(np.arccos(np.clip(cos_tilt, -1.0, 1.0)))),
        "box_x_m": float(np.max(np.abs(pos[:, 0] - pos[0, 0]))),
        "box_y_m": float(np.max(np.abs(pos[:, 1] - pos[0, 1]))),
        "alt_min_m": float(np.min(pos[:, 2])),
        "alt_max_m": float(np.max(pos[:, 2])),
        "omega_z_err_mean": float(np.mean(w_err)),
        "omega_z_err_rms": float(np.sqrt(np.mean(w_err ** 2))),
    })
    return out


# ------------------------------------------------------------------ summary tables


def summary_rows(tasks: Sequence[dict[str, Any]], results: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per task that has a result: key, seed, the grid's parameters, the figures, error."""
    rows = []
    for t in tasks:
        r = results.get(t["key"])
        if r is None:
            continue
        row: dict[str, Any] = {"key": t["key"], "seed": t["seed"], **t["overrides"]}
        row.update({m: r.get(m) for m in METRICS})
        row["error"] = r.get("error", "")
        rows.append(row)
    return rows


def write_summary(out_dir: str | Path, tasks: Sequence[dict[str, Any]], results: dict[str, dict[str, Any]],
                  title: str) -> list[Path]:
    """``summary.csv`` and ``summary.json`` (one row a flight), ``summary.md`` (per grid point: mean and max over seeds)."""
    out = Path(out_dir)
    rows = summary_rows(tasks, results)
    grid_names = list(dict.fromkeys(k for t in tasks for k in t["overrides"]))
    cols = ["key", "seed", *grid_names, *METRICS, "error"]
    with open(out / "summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for row in rows:
            w.writerow({c: ("" if row.get(c) is None else row.get(c)) for c in cols})
    (out / "summary.json").write_text(json.dumps(rows, indent=1))
    lines = [f"# {title}", "", f"{len(rows)} of {len(tasks)} flights done; per grid point, mean / max over its seeds.", ""]
    head = [*grid_names, "flights", "errors", *(f"{m} mean / max" for m in METRICS if m != "messages_total"), "messages"]
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "---|" * len(head))
    points: dict[tuple, list[dict[str, Any]]] = {}
    for row in rows:
        points.setdefault(tuple(row.get(n) for n in grid_names), []).append(row)
    for point, prow in points.items():
        cells = [format(v, "g") for v in point]
        cells += [str(len(prow)), str(sum(1 for r in prow if r["error"]))]
        for m in METRICS:
            vals = [r[m] for r in prow if r[m] is not None]
            if m == "messages_total":
                cells.append(f"{min(vals)}-{max(vals)}" if vals else "-")
            else:
                cells.append(f"{np.mean(vals):.4g} / {np.max(vals):.4g}" if vals else "-")
        lines.append("| " + " | ".join(cells) + " |")
    errors = [r for r in rows if r["error"]]
    if errors:
        lines += ["", "Errors:", ""] + [f"- {r['key']}: {r['error']}" for r in errors]
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    return [out / "summary.csv", out / "summary.json", out / "summary.md"]


def running_summary(results: dict[str, dict[str, Any]]) -> str:
    """One line over the flights done so far (the progress bar's tail)."""
    tilts = [r["max_tilt_rad"] for r in results.values() if r.get("max_tilt_rad") is not None]
    errors = sum(1 for r in results.values() if r.get("error"))
    tilt = f"max tilt {max(tilts):.3f} rad" if tilts else "max tilt -"
    return f"{tilt}, {errors} stopped early"


# ------------------------------------------------------------------ CLI


def main(argv: Sequence[str] | None = None) -> int:
    from .distributed import RunError, add_engine_arguments, engine_options, run_tasks
    from .scenarios import all_scenarios

    ap = argparse.ArgumentParser(prog="thor-sweep", description="A scenario over seeds x a parameter grid, "
                                 "on a local or an existing Dask cluster: recordings and one summary table.")
    ap.add_argument("--vehicle", default="spartan", help="spartan, mini, or a vehicle YAML file")
    ap.add_argument("--scenario", required=True, help="a scenario of thor-sim list")
    ap.add_argument("--seeds", default="0", help="seeds: 0-7, 0,3,9 or 0-3,8 (default 0)")
    ap.add_argument("--grid", action="append", default=[], metavar="GROUP.KEY=V1,V2,...",
                    help="a parameter and its values (repeatable: the grid is the product)")
    ap.add_argument("--duration", type=float, default=None, help="seconds of each flight (default: the scenario's)")
    ap.add_argument("--no-noise", action="store_true", help="ideal sensors")
    ap.add_argument("--no-recordings", action="store_true", help="measure each flight, keep no recording")
    ap.add_argument("--out", required=True, help="output folder (manifest, results/, recordings/, summary.*)")
    add_engine_arguments(ap)
    a = ap.parse_args(argv)
    try:
        p = load_vehicle(a.vehicle)
    except Exception as exc:  # noqa: BLE001 - one line naming the input
        print(f"error: --vehicle {a.vehicle!r}: {exc}", file=sys.stderr)
        return 2
    known = all_scenarios()
    if a.scenario not in known:
        print(f"error: --scenario {a.scenario!r}: unknown; known: {', '.join(known)}", file=sys.stderr)
        return 2
    if a.duration is not None and not (math.isfinite(a.duration) and a.duration > 0):
        print(f"error: --duration must be > 0 s, got {a.duration}", file=sys.stderr)
        return 2
    out = Path(a.out)
    if out.exists() and not out.is_dir():
        print(f"error: --out {a.out!r} exists and is not a folder", file=sys.stderr)
        return 2
    try:
        seeds = parse_seeds(a.seeds)
        grid = parse_grid(a.grid, p)
        for point in grid:
            with_overrides(p, point)
        engine = engine_options(a)
    except (SweepError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    vehicle = str(Path(a.vehicle).resolve()) if Path(a.vehicle).suffix in (".yaml", ".yml") else a.vehicle
    rec_dir = None if a.no_recordings else out / "recordings"
    if rec_dir is not None:
        rec_dir.mkdir(parents=True, exist_ok=True)
    tasks = make_tasks(vehicle, a.scenario, seeds, grid, a.duration, None if rec_dir is None else str(rec_dir.resolve()),
                       sensor_noise=not a.no_noise)
    params = {"vehicle": vehicle, "vehicle_digest": p.digest(), "scenario": a.scenario, "seeds": seeds,
              "grid": a.grid, "duration_s": a.duration, "sensor_noise": not a.no_noise,
              "recordings": rec_dir is not None}
    print(f"thor-sweep: {len(tasks)} flights ({len(grid)} grid points x {len(seeds)} seeds) of {a.scenario} "
          f"on {p.name} -> {out}", flush=True)
    t0 = time.perf_counter()
    try:
        run = run_tasks(fly, tasks, out, params=params, summary=running_summary, **engine)
    except RunError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        done = len(list((out / "results").glob("*.json"))) if (out / "results").is_dir() else 0
        print(f"stopped ({exc or 'Ctrl-C'}): {done} of {len(tasks)} results in {out / 'results'}; "
              "the same command resumes", file=sys.stderr)
        return 130
    files = write_summary(out, tasks, run.results, f"thor-sweep: {a.scenario} on {p.name}")
    print(Path(files[2]).read_text(), end="")
    print(f"{len(run.ran)} flown now, {len(run.skipped)} done before, {len(run.failed)} failed "
          f"({time.perf_counter() - t0:.0f} s wall); wrote {', '.join(str(f) for f in files)}")
    for key, err in run.failed.items():
        print(f"failed: {key}: {err.splitlines()[-1] if err else ''}", file=sys.stderr)
    return 1 if run.failed else 0


if __name__ == "__main__":
    sys.exit(main())
