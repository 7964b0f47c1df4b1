"""``thor-control-bench``: microseconds per controller update (hover and FT-a stacks).

Feeds each controller synthetic sensor snapshots of a spinning craft (new IMU every tick,
magnetometer every 2.5 ticks, mocap every 2 ticks at 250 Hz control) and times
``update``. Prints one line per stack; nothing is asserted (speed is measured, not tested).
"""
from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from thor_dynamics.params import ParameterError, load_vehicle
from thor_dynamics.scenarios import SensorSnapshot
from thor_msgs_py.samples import ImuSample, MagSample, PoseSample

from .ft_a import EffectivenessTable, FtAController
from .hover import HoverController


def _snapshots(n: int, omega: float, rng: np.random.Generator) -> list[SensorSnapshot]:
    out = []
    snap = SensorSnapshot()
    for k in range(n):
        t_ns = k * 4_000_000
        psi = omega * t_ns * 1e-9
        snap = SensorSnapshot(
            imu=ImuSample(t_ns, (float(rng.normal(0, 0.005)), float(rng.normal(0, 0.005)), omega), (0.0, 0.0, 9.8)),
            mag=MagSample(t_ns, (4e-5 * math.sin(psi), 4e-5 * math.cos(psi), 1.2e-5)) if k % 5 in (0, 2) else snap.mag,
            pose=(PoseSample(t_ns, (0.01, -0.02, 1.0), (math.cos(psi / 2), 0.001, 0.0, math.sin(psi / 2)))
                  if k % 2 == 0 else snap.pose),
        )
        out.append(snap)
    return out


def _time(ctl: object, snaps: list[SensorSnapshot]) -> float:
    update = ctl.update  # type: ignore[attr-defined]
    t0 = time.perf_counter()
    for k, s in enumerate(snaps):
        update(k * 0.004, s, 0.004)
    return (time.perf_counter() - t0) / len(snaps) * 1e6


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="thor-control-bench", description=__doc__.splitlines()[0])
    ap.add_argument("--vehicle", default="mini", help="spartan, mini or a vehicle YAML (default mini)")
    ap.add_argument("--updates", type=int, default=2000, help="updates timed per stack (default 2000)")
    args = ap.parse_args(argv)
    if args.updates <= 0:
        print(f"thor-control-bench: --updates must be > 0, got {args.updates}", file=sys.stderr)
        return 2
    try:
        p = load_vehicle(args.vehicle)
    except (ParameterError, OSError, ValueError) as exc:
        print(f"thor-control-bench: --vehicle {args.vehicle!r}: {exc}", file=sys.stderr)
        return 2
    rng = np.random.default_rng(0)
    snaps = _snapshots(args.updates, p.control.omega_z_target_rad_s, rng)
    print(f"hover stack ({p.name}): {_time(HoverController(p, throttle_preload=0.5), snaps):.1f} us/update")
    if p.actuators.has_collective_servo:
        t0 = time.perf_counter()
        table = EffectivenessTable.build(p)
        build_ms = (time.perf_counter() - t0) * 1e3
        print(f"FT-a stack ({p.name}): {_time(FtAController(p, table=table), snaps):.1f} us/update "
              f"(effectiveness table built once in {build_ms:.0f} ms)")
    else:
        print(f"FT-a stack: skipped, {p.name} has no collective servo")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
