"""``thor-ft-tables``: build, check and plot the FT-b lookup tables.

    thor-ft-tables build --vehicle mini --out src/thor_transition/thor_transition/data/ft_table_mini.npz
    thor-ft-tables check --vehicle mini [--table PATH]       # refuses a stale or corrupt table
    thor-ft-tables plot  --vehicle mini [--table PATH] --out DIR   # Figs. 18 and 19 as PNGs

Exit codes: 0 ok, 2 bad input or a refused table, 3 a solve did not converge (nothing written).
"""
from __future__ import annotations

import argparse
import math
import sys
from typing import NoReturn, Sequence

import numpy as np

from thor_dynamics.params import ParameterError, load_vehicle

from .authority import NoTransitionError
from .optimize import SolverSettings
from .plots import plot_tables
from .tables import BuildError, FtTable, TableError, build_table, default_table_path


class OneLineParser(argparse.ArgumentParser):
    """argparse with bad input reported on one line (``error: ...``), exit 2, no usage dump."""

    def error(self, message: str) -> NoReturn:
        print(f"error: {self.prog}: {message} (see --help)", file=sys.stderr)
        raise SystemExit(2)


def _error(msg: str, code: int = 2) -> int:
    print(f"error: {msg}", file=sys.stderr)
    return code


class _Progress:
    """A one-line progress bar on stderr."""

    def __init__(self, width: int = 30) -> None:
        self.width = width

    def __call__(self, done: int, total: int, sol) -> None:  # noqa: ANN001 - FtbSolution
        filled = int(self.width * done / total)
        flag = "" if sol.converged else "  NOT CONVERGED"
        sys.stderr.write(f"\r[{'#' * filled}{'.' * (self.width - filled)}] {done}/{total} "
                         f"yaw {sol.yaw_init_rad:+.3f} rad t_f {sol.t_f_s:.3f} s{flag}   ")
        if done == total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 2:
        raise argparse.ArgumentTypeError(f"must be >= 2, got {v}")
    return v


def _fraction(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(v) and 0 < v <= 1):
        raise argparse.ArgumentTypeError(f"must be in (0, 1], got {v}")
    return v


def main(argv: Sequence[str] | None = None) -> int:
    ap = OneLineParser(prog="thor-ft-tables", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True, parser_class=OneLineParser)
    b = sub.add_parser("build", help="solve Eq. (41) over the yaw grid and write the table")
    b.add_argument("--vehicle", default="mini", help="mini, or a vehicle YAML file (needs a collective servo)")
    b.add_argument("--out", required=True, help="table path (<stem>.npz; <stem>.json is written beside it)")
    b.add_argument("--n-yaw", type=_positive_int, default=33, help="yaws solved over [0, pi] (default 33)")
    b.add_argument("--intervals", type=_positive_int, default=SolverSettings().n_intervals,
                   help="shooting intervals per trajectory")
    b.add_argument("--share", type=_fraction, default=0.5, help="share of actuator authority for the trajectory")
    b.add_argument("--rest-to-rest", action="store_true",
                   help="also require zero body rates at the start and end (not in Eq. 41)")
    c = sub.add_parser("check", help="load a table and refuse it if stale, corrupt or missing")
    c.add_argument("--vehicle", default="mini")
    c.add_argument("--table", default=None,
                   help="table path (default: the shipped table of the vehicle; mini's for a YAML file)")
    pl = sub.add_parser("plot", help="write Figs. 18 and 19 as PNGs")
    pl.add_argument("--vehicle", default="mini")
    pl.add_argument("--table", default=None)
    pl.add_argument("--out", required=True, help="output folder")
    args = ap.parse_args(argv)

    try:
        p = load_vehicle(args.vehicle)
    except ParameterError as exc:
        return _error(f"--vehicle: {exc}")
    if args.cmd == "build":
        settings = SolverSettings(n_intervals=args.intervals, rest_to_rest=args.rest_to_rest)
        try:
            table, report = build_table(p, n_yaw=args.n_yaw, settings=settings, share=args.share,
                                        progress=_Progress())
        except NoTransitionError as exc:
            return _error(f"--vehicle: {exc}")
        except BuildError as exc:
            return _error(str(exc), 3)
        try:
            npz, js = table.save(args.out)
        except OSError as exc:
            return _error(f"--out: cannot write {args.out}: {exc}")
        print(f"wrote {npz} and {js}: {len(table.yaw_rad)} yaws ({args.n_yaw} solved, mirrored), "
              f"t_f {table.t_f_s.min():.3f}-{table.t_f_s.max():.3f} s, build {report.build_time_s:.1f} s, "
              f"median solve {1e3 * float(np.median(report.solve_times_s)):.0f} ms")
        return 0
    vehicle_key = args.vehicle if args.vehicle in ("mini", "spartan") else "mini"
    path = args.table or default_table_path(vehicle_key)
    try:
        table = FtTable.load(path, p)
    except TableError as exc:
        return _error(str(exc))
    if args.cmd == "check":
        m = table.meta
        print(f"ok: {path}: vehicle {m['vehicle']} digest {m['vehicle_digest']}, format {m['format_version']}, "
              f"{len(table.yaw_rad)} yaws, {table.t_s.shape[1] - 1} intervals, "
              f"t_f {table.t_f_s.min():.3f}-{table.t_f_s.max():.3f} s, built {m.get('created_utc', '?')}")
        return 0
    try:
        files = plot_tables(table, args.out)
    except OSError as exc:
        return _error(f"--out: cannot write {args.out}: {exc}")
    for f in files:
        print(f"wrote {f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
