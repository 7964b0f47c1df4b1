"""``thor-transition-bench``: speed of the FT-b table build and lookups, printed (never asserted).

Figures: whole table build time (33 yaws by default, in a temporary folder; the shipped
table is not touched), median solve time per yaw, microseconds per table lookup (one
point per call as the sequencer would at its control rate, and per point in a batch),
and the FT-b start cost of the sequencer (replay of the reference).
"""
from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path
from typing import Sequence

import numpy as np


def main(argv: Sequence[str] | None = None) -> int:
    from thor_dynamics.params import ParameterError, load_vehicle

    from .authority import NoTransitionError
    from .optimize import SolverSettings
    from .tables import FtTable, build_table

    from .tables_cli import OneLineParser

    ap = OneLineParser(prog="thor-transition-bench", description=__doc__)
    ap.add_argument("--vehicle", default="mini")
    ap.add_argument("--n-yaw", type=int, default=33)
    ap.add_argument("--intervals", type=int, default=SolverSettings().n_intervals)
    args = ap.parse_args(argv)
    if args.n_yaw < 2 or args.intervals < 2:
        print("error: --n-yaw and --intervals must be >= 2", file=sys.stderr)
        return 2
    try:
        p = load_vehicle(args.vehicle)
        t0 = time.perf_counter()
        table, report = build_table(p, n_yaw=args.n_yaw, settings=SolverSettings(n_intervals=args.intervals))
    except (ParameterError, NoTransitionError) as exc:
        print(f"error: --vehicle: {exc}", file=sys.stderr)
        return 2
    build = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        table.save(Path(tmp) / "t.npz")
        t1 = time.perf_counter()
        table = FtTable.load(Path(tmp) / "t.npz", p)
        load = time.perf_counter() - t1
    print(f"vehicle {p.name}: {args.n_yaw} yaws x {args.intervals} intervals")
    print(f"whole table build (incl. the one-off NLP construction): {build:.2f} s")
    print(f"median solve time per yaw: {1e3 * float(np.median(report.solve_times_s)):.1f} ms "
          f"(max {1e3 * max(report.solve_times_s):.1f} ms, median {int(np.median(report.iterations))} IPOPT iterations)")
    print(f"table load + triangulation: {1e3 * load:.1f} ms")
    rng = np.random.default_rng(0)
    yaws = rng.uniform(-np.pi, np.pi, 2000)
    ts = rng.uniform(0.0, 1.8, 2000)
    t2 = time.perf_counter()
    for t, y in zip(ts, yaws):
        table.rates(t, y)
    single = (time.perf_counter() - t2) / len(ts)
    t3 = time.perf_counter()
    for y in yaws:
        table.t_f(y)
    tf_single = (time.perf_counter() - t3) / len(ts)
    big_t = rng.uniform(0.0, 1.8, 200_000)
    big_y = rng.uniform(-np.pi, np.pi, 200_000)
    t4 = time.perf_counter()
    table.rates(big_t, big_y)
    batch = (time.perf_counter() - t4) / len(big_t)
    print(f"rate lookup F_i(t, yaw), one point per call: {1e6 * single:.1f} us")
    print(f"rate lookup F_i(t, yaw), batch of 200000:    {1e6 * batch:.2f} us per point")
    print(f"t_f(yaw) lookup, one per call:               {1e6 * tf_single:.1f} us")
    t5 = time.perf_counter()
    for y in yaws[:50]:
        table.replay(float(y), 400)
    print(f"FT-b start (reference replay, 400 RK4 steps): {1e3 * (time.perf_counter() - t5) / 50:.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
