"""``thor-import SOURCE --map MAPPING --out REC``: import a real log as a recording.

Prints the import summary (streams, rates, jitter and gaps, kept and trimmed spans,
channels present and missing), which the recording's metadata also holds. Every bad input
gets one line on stderr naming it, and exit code 2.
"""
from __future__ import annotations

import argparse
import sys

from thor_msgs_py.importers.core import import_log
from thor_msgs_py.importers.mapping import ImportFailure, builtin_names, load_mapping


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="thor-import",
        description="Import a real flight log (PX4 ULog, ROS 2 bag, .mat, CSV) into a THOR "
                    "recording, through a mapping file (docs/import.md).")
    p.add_argument("source", help="the log: a .ulg, a rosbag2 folder or .mcap, a .mat, a .csv")
    p.add_argument("--map", required=True, dest="mapping",
                   help=f"mapping file (YAML), or a built-in name: {', '.join(builtin_names())}")
    p.add_argument("--out", help="the recording to write (a new folder); omit with --dry-run")
    p.add_argument("--resample", default="keep",
                   help="keep (default: the source's stamps) or uniform:RATE_HZ (inside kept spans)")
    p.add_argument("--trim", default="free-flight", choices=("free-flight", "none"),
                   help="leave out what is not free flight by the mapping's rule (default), or nothing")
    p.add_argument("--require", action="append", default=[], metavar="CHANNEL",
                   choices=("attitude", "onboard_attitude", "gyro", "accel", "battery", "mode"),
                   help="fail if this channel, optional in the mapping, is absent from the source")
    p.add_argument("--dry-run", action="store_true", help="print the summary, write nothing")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.out is None and not args.dry_run:
        print("thor-import: error: --out REC is required (or --dry-run)", file=sys.stderr)
        return 2
    try:
        mapping = load_mapping(args.mapping)
        result = import_log(args.source, mapping, None if args.dry_run else args.out,
                            resample=args.resample, trim=args.trim, require=tuple(args.require))
    except ImportFailure as exc:
        print(f"thor-import: error: {exc}", file=sys.stderr)
        return 2
    except (OSError, ValueError, KeyError, IndexError, TypeError) as exc:
        # A reader library failing on input it could not parse: still one line, naming it.
        print(f"thor-import: error: {args.source}: cannot import ({type(exc).__name__}: {exc})",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("thor-import: interrupted", file=sys.stderr)
        return 130
    print(result.summary())
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
