"""Command lines: ``thor-sim`` (headless scenarios) and ``thor-plot`` (time histories).

Errors are reported as one line naming the input and what is wrong (exit 2 for bad input,
3 for a run that stopped early); never a bare traceback.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Sequence

EXIT_BAD_INPUT = 2
EXIT_RUN_FAILED = 3


def _fail(msg: str, code: int = EXIT_BAD_INPUT) -> int:
    print(f"error: {msg}", file=sys.stderr)
    return code


def sim_main(argv: Sequence[str] | None = None) -> int:
    from .model import GROUND_EFFECT_FORMS, ModelOptions
    from .params import ParameterError, load_vehicle
    from .scenarios import PLUGIN_ERRORS, all_scenarios, run_scenario
    from .simulator import INTEGRATOR_NAMES, ExtraPhysicsError, SimConfig

    scenarios = all_scenarios()
    ap = argparse.ArgumentParser(prog="thor-sim", description="THOR headless simulator (no ROS graph needed)")
    sub = ap.add_subparsers(dest="cmd", required=True)
    run = sub.add_parser("run", help="run a scenario and record it")
    run.add_argument("--vehicle", default="spartan", help="spartan, mini, or a vehicle YAML file")
    run.add_argument("--scenario", default="hover", help=f"one of: {', '.join(scenarios)}")
    run.add_argument("--seed", type=int, default=0)
    run.add_argument("--out", required=True, help="recording: a rosbag2 folder, or a file ending in .mcap")
    run.add_argument("--duration", type=float, default=None, help="seconds (default: the scenario's)")
    run.add_argument("--extra-physics", action="append", default=[], metavar="MODULE:CALLABLE",
                     help="add a force/torque model (repeatable), see INTERFACES.md")
    run.add_argument("--disable", default="", help="comma list of effects to switch off, e.g. disc_drag,ground_effect")
    run.add_argument("--ground-effect", choices=GROUND_EFFECT_FORMS, default=None)
    run.add_argument("--integrator", choices=INTEGRATOR_NAMES, default="rk4-mid")
    run.add_argument("--backend", choices=("compiled", "numpy"), default="compiled")
    run.add_argument("--no-noise", action="store_true", help="ideal sensors")
    run.add_argument("--force", action="store_true", help="overwrite an existing recording")
    sub.add_parser("list", help="list the scenarios")
    args = ap.parse_args(argv)

    if args.cmd == "list":
        for s in scenarios.values():
            print(f"{s.name:16s} {s.duration_s:5.0f} s  {s.description}")
        for err in PLUGIN_ERRORS:
            print(f"note: scenario plug-in not loaded: {err}", file=sys.stderr)
        return 0
    if args.scenario not in scenarios:
        return _fail(f"--scenario {args.scenario!r}: unknown; choose one of {', '.join(scenarios)}")
    try:
        p = load_vehicle(args.vehicle)
        opts = ModelOptions.from_spec(args.disable, args.ground_effect)
        cfg = SimConfig(integrator=args.integrator, backend=args.backend)
    except (ParameterError, ValueError) as exc:
        return _fail(str(exc))
    out = Path(args.out)
    if out.exists():
        if not args.force:
            return _fail(f"--out {out}: already exists (use --force to overwrite)")
        import shutil

        shutil.rmtree(out) if out.is_dir() else out.unlink()
    if args.duration is not None and not args.duration > 0:
        return _fail(f"--duration {args.duration}: must be > 0")
    try:
        summary = run_scenario(p, args.scenario, args.seed, out, args.duration, opts, cfg, tuple(args.extra_physics),
                               sensor_noise=not args.no_noise)
    except (ExtraPhysicsError, ValueError) as exc:  # e.g. a scenario that needs another vehicle
        return _fail(f"--scenario {args.scenario} --vehicle {args.vehicle}: {exc}")
    print(json.dumps(asdict(summary), indent=1))
    if summary.error:
        return _fail(f"run stopped at t = {summary.duration_s:.3f} s: {summary.error}; "
                     f"the recording up to then is in {out}", EXIT_RUN_FAILED)
    return 0


def plot_main(argv: Sequence[str] | None = None) -> int:
    from thor_msgs_py.recording import RecordingError, read_recording

    from .plotting import plot_recording

    ap = argparse.ArgumentParser(prog="thor-plot", description="plot the time histories of a THOR recording")
    ap.add_argument("recording", help="rosbag2 folder or .mcap file")
    ap.add_argument("--out", default=None, help="folder for the PNGs (default: RECORDING_plots)")
    args = ap.parse_args(argv)
    try:
        rec = read_recording(args.recording)
    except RecordingError as exc:
        return _fail(str(exc))
    if rec.missing_required:
        return _fail(f"{args.recording}: missing topics {', '.join(rec.missing_required)}; "
                     f"present: {', '.join(sorted(rec.topics)) or 'none'}")
    out = Path(args.out) if args.out else Path(str(Path(args.recording)).rstrip("/") + "_plots")
    for path in plot_recording(rec, out, title=Path(args.recording).name):
        print(path)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(sim_main())
