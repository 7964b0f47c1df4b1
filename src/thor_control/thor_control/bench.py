"""``thor-control-bench``: microseconds per controller update (hover and FT-a stacks, the whole flight).

Feeds each controller synthetic sensor snapshots of a spinning craft (new IMU every tick,
magnetometer every 2.5 ticks, mocap every 2 ticks at 250 Hz control) and times
``update``. Prints one line per stack; nothing is asserted (speed is measured, not tested).

``--full-flight TRACE``: the whole-flight controller of the ``full_flight`` scenario
(:func:`thor_control.flight.build_transition_flight`), replayed on a recorded trace of its
own headless flight (:mod:`thor_control.replay`; ``--record-trace`` makes one), timed per
tick and per flight mode, ``--repeat`` times (the median per mode is printed); ``--cpu`` times
thread CPU time instead of wall time.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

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
    ap.add_argument("--full-flight", default=None, metavar="TRACE",
                    help="time the whole-flight controller replayed on this trace (.npz, thor_control.replay)")
    ap.add_argument("--record-trace", default=None, metavar="TRACE",
                    help="fly full_flight headless (--seconds, seed 1) and write its controller trace here first")
    ap.add_argument("--seconds", type=float, default=40.0, help="--record-trace: sim time, s (default 40)")
    ap.add_argument("--repeat", type=int, default=3, help="--full-flight: replays (default 3)")
    ap.add_argument("--cpu", action="store_true",
                    help="--full-flight: time each update in thread CPU time instead of wall time (a shared machine)")
    args = ap.parse_args(argv)
    if args.full_flight is not None or args.record_trace is not None:
        return _full_flight_main(args)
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


def record_full_flight_trace(path: str, seconds: float, seed: int = 1) -> Any:
    """Fly ``full_flight`` headless for ``seconds`` and save its controller trace to ``path``."""
    import tempfile

    from thor_dynamics.model import ModelOptions
    from thor_dynamics.scenarios import find_scenario, run_scenario

    from .replay import TraceRecorder

    p = load_vehicle("mini")
    sc = find_scenario("full_flight")
    assert sc.controller is not None and sc.initial_state is not None
    rec = TraceRecorder(sc.controller(p, ModelOptions(), sc.initial_state(p)))
    with tempfile.TemporaryDirectory() as tmp:
        summary = run_scenario(p, sc, seed, Path(tmp) / "flight.mcap", duration_s=seconds, controller=rec)
    if summary.error:
        raise RuntimeError(f"the flight stopped: {summary.error}")
    tr = rec.trace()
    tr.save(path)
    return tr


def _full_flight_main(args: argparse.Namespace) -> int:
    from statistics import median

    from thor_dynamics.model import ModelOptions
    from thor_dynamics.scenarios import find_scenario

    from .replay import ControllerTrace, replay

    if args.record_trace is not None:
        if not args.seconds > 0:
            print(f"thor-control-bench: --seconds must be > 0, got {args.seconds}", file=sys.stderr)
            return 2
        tr = record_full_flight_trace(args.record_trace, args.seconds)
        print(f"recorded {len(tr.t)} ticks of full_flight to {args.record_trace}")
        if args.full_flight is None:
            return 0
    try:
        trace = ControllerTrace.load(args.full_flight)
    except (OSError, KeyError, ValueError) as exc:
        print(f"thor-control-bench: --full-flight {args.full_flight!r}: not a controller trace ({exc})", file=sys.stderr)
        return 2
    if args.repeat < 1:
        print(f"thor-control-bench: --repeat must be >= 1, got {args.repeat}", file=sys.stderr)
        return 2
    p = load_vehicle("mini")
    sc = find_scenario("full_flight")
    assert sc.controller is not None and sc.initial_state is not None
    per_mode: dict[str, list[float]] = {}
    build: list[float] = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        ctl = sc.controller(p, ModelOptions(), sc.initial_state(p))
        build.append(time.perf_counter() - t0)
        _, _, wall = replay(ctl, trace, timed=True, cpu=args.cpu)
        assert wall is not None
        for m in dict.fromkeys(trace.modes):
            per_mode.setdefault(str(m), []).append(float(np.mean(wall[trace.modes == m])) * 1e6)
        per_mode.setdefault("all", []).append(float(np.mean(wall)) * 1e6)
    n = {m: int(np.sum(trace.modes == m)) for m in dict.fromkeys(trace.modes)}
    print(f"whole-flight controller (full_flight, {len(trace.t)} ticks, median of {args.repeat} replays"
          f"{', thread CPU time' if args.cpu else ''}): "
          + ", ".join(f"{m} {median(v):.0f} us/tick" + (f" ({n[m]} ticks)" if m in n else "")
                      for m, v in per_mode.items())
          + f"; built in {1e3 * median(build):.0f} ms")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
