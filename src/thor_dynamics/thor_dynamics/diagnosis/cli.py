"""``thor-diagnose RECORDING --vehicle spartan [--model full|base|minimal] [--out DIR]``.

Locate where a model and a recording (simulated, or imported from a real log with
``thor-import``) differ, name the physics left out, fit it, and show the fit improve.
"""
from __future__ import annotations

import argparse
import json
import sys
import warnings

from .flight import DiagnosisInputError
from .tool import MODELS, diagnose


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="thor-diagnose", description=__doc__.split("\n\n")[0])
    ap.add_argument("recording", help="rosbag2 folder or bare .mcap (position, commands; IMU, battery, mode if present)")
    ap.add_argument("--vehicle", default="spartan",
                    help="spartan, mini, sam-short, sam-long, sam-ultralight, or a vehicle YAML")
    ap.add_argument("--model", default="full", help=f"model under test (THOR): {', '.join(MODELS)} (default full)")
    ap.add_argument("--out", default=None, help="report folder (findings.json, report.md, PNG plots)")
    ap.add_argument("--no-rollouts", action="store_true", help="equation error only (faster)")
    a = ap.parse_args(argv)
    if a.model not in MODELS:
        print(f"thor-diagnose: --model {a.model!r}: unknown (known: {', '.join(MODELS)})", file=sys.stderr)
        return 2
    from ..monocopter import load_description
    from ..params import ParameterError

    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            vehicle = load_description(a.vehicle)
        for w in caught:
            print(f"thor-diagnose: warning: {w.message}", file=sys.stderr)
    except (ParameterError, OSError, ValueError) as exc:
        print(f"thor-diagnose: --vehicle {a.vehicle!r}: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    try:
        res = diagnose(a.recording, vehicle, a.model, out=a.out, rollouts=not a.no_rollouts)
    except DiagnosisInputError as exc:
        print(f"thor-diagnose: {exc}", file=sys.stderr)
        return 3
    f = res.findings
    print(res.summary())
    print(json.dumps({"analysis_time_s": f["analysis_time_s"], "usable_s": f["usable_s"], "out": a.out}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
