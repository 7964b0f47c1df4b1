"""``thor-diagnose RECORDING --vehicle spartan [--model base|minimal|full] [--out DIR]``."""
from __future__ import annotations

import argparse
import json
import sys

from .data import DiagnosisInputError
from .tool import MODELS, diagnose


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="thor-diagnose", description=__doc__)
    ap.add_argument("recording", help="rosbag2 folder or bare .mcap (imu, mag, mocap pose, actuators are read)")
    ap.add_argument("--vehicle", default="spartan", help="spartan, mini, or a vehicle YAML")
    ap.add_argument("--model", default="base", help=f"model under test: {', '.join(MODELS)}")
    ap.add_argument("--out", default=None, help="report folder (findings.json, report.md, PNG plots)")
    ap.add_argument("--no-rollouts", action="store_true", help="equation error only (faster)")
    a = ap.parse_args(argv)
    if a.model not in MODELS:
        print(f"thor-diagnose: --model {a.model!r}: unknown (known: {', '.join(MODELS)})", file=sys.stderr)
        return 2
    try:
        from ..params import ParameterError, load_vehicle
        try:
            p = load_vehicle(a.vehicle)
        except (ParameterError, FileNotFoundError, OSError, ValueError) as exc:
            print(f"thor-diagnose: --vehicle {a.vehicle!r}: {str(exc).splitlines()[0]}", file=sys.stderr)
            return 2
        res = diagnose(a.recording, p, a.model, out=a.out, rollouts=not a.no_rollouts)
    except DiagnosisInputError as exc:
        print(f"thor-diagnose: {exc}", file=sys.stderr)
        return 3
    f = res.findings
    summary = {"verdict": f["verdict"], "named": [e["candidate"] for e in f["named"]],
               "parameters": {r["name"]: r["value"] for r in f["final_parameters"] if r["fitted"]},
               "plausibility": f["plausibility"]["message"] or "ok", "analysis_time_s": f["analysis_time_s"],
               "dropped_segments": len(f["dropped_segments"]), "out": a.out}
    if "short_horizon_heldout" in f:
        summary["heldout_rmse_before_after"] = {c: [f["short_horizon_heldout"]["before"][c],
                                                    f["short_horizon_heldout"]["after"][c]]
                                                for c in f["short_horizon_heldout"]["before"]}
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
