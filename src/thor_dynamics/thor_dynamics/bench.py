"""``thor-bench``: speed of the dynamics, printed (never asserted: machines here are noisy).

Figures: microseconds per 1 kHz physics step and the real-time factor for one vehicle
(compiled RK4 and RK4 with the wrench held per step, the NumPy reference), the simulator
loop with sensors and recording, the cost of an extra-physics plug-in, and vehicle-steps
per second for a batch.
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import Sequence

import numpy as np


def _best(fn, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _quiet_plugin(t, state, command):
    return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)


def main(argv: Sequence[str] | None = None) -> int:
    from .compiled import compiled_model
    from .model import initial_state
    from .params import load_vehicle
    from .scenarios import run_scenario, trim_throttle
    from .simulator import SimConfig, Simulator

    ap = argparse.ArgumentParser(prog="thor-bench", description=__doc__)
    ap.add_argument("--vehicle", default="spartan")
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per measurement")
    args = ap.parse_args(argv)
    p = load_vehicle(args.vehicle)
    dt = 1e-3
    n = int(args.seconds / dt)
    x0 = initial_state(p, position=(0.0, 0.0, 0.45), omega_z_rad_s=p.control.omega_z_target_rad_s)
    thr = trim_throttle(p, p.control.omega_z_target_rad_s, 0.45)
    th = p.actuators.hover_wing_angle_rad
    u = np.array([thr, thr, 0.02, -0.02, th, th])
    t0 = time.perf_counter()
    cm = compiled_model(p)
    print(f"vehicle {p.name}; compiled model ready in {time.perf_counter() - t0:.2f} s (cached after the first build)")
    print(f"{'what':58s} {'us/step':>9s} {'x real time':>12s}")
    for integ in ("rk4", "rk4-mid", "rk4-hold"):
        el = _best(lambda: cm.rollout(x0, u, dt, n=n, integrator=integ))
        print(f"{'one vehicle, compiled ' + integ + ', one call for ' + str(n) + ' steps':58s} {el / n * 1e6:9.2f} {args.seconds / el:12.1f}")
    for integ in ("rk4", "rk4-mid", "rk4-hold"):
        m = 2000
        el = _best(lambda: [cm.rollout(x0, u, dt, n=1, integrator=integ) for _ in range(m)])
        print(f"{'one vehicle, compiled ' + integ + ', one Python call per step':58s} {el / m * 1e6:9.2f} {m * dt / el:12.1f}")
    sim = Simulator(p, x0=x0)
    m = 2500
    el = _best(lambda: [sim.step(u, 4) for _ in range(m // 4)], repeat=1)
    print(f"{'Simulator.step, 4 steps per 250 Hz control tick':58s} {el / m * 1e6:9.2f} {m * dt / el:12.1f}")
    sim = Simulator(p, x0=x0, extra_physics=[("bench:quiet", _quiet_plugin)])
    el = _best(lambda: [sim.step(u, 4) for _ in range(m // 4)], repeat=1)
    print(f"{'Simulator.step with one (trivial) extra-physics plug-in':58s} {el / m * 1e6:9.2f} {m * dt / el:12.1f}")
    sim = Simulator(p, config=SimConfig(backend="numpy"), x0=x0)
    m = 40
    el = _best(lambda: [sim.step(u, 1) for _ in range(m)], repeat=1)
    print(f"{'NumPy reference (full RK4, same model code)':58s} {el / m * 1e6:9.2f} {m * dt / el:12.2f}")
    with tempfile.TemporaryDirectory() as tmp:
        dur = min(args.seconds, 10.0)
        t0 = time.perf_counter()
        run_scenario(p, "hover", 0, Path(tmp) / "bench_rec", duration_s=dur)
        el = time.perf_counter() - t0
        print(f"{'headless scenario: physics + sensors + PI + MCAP recording':58s} {el / (dur / dt) * 1e6:9.2f} {dur / el:12.1f}")
    for b in (16, 64):
        nb = max(200, n // 10)
        xb = np.repeat(x0[None, :], b, axis=0)
        ub = np.repeat(np.repeat(u[None, None, :], nb, axis=1), b, axis=0)
        for integ in ("rk4", "rk4-mid", "rk4-hold"):
            el = _best(lambda: cm.rollout_batch(xb, ub, dt, integrator=integ), repeat=2)
            print(f"batch of {b} vehicles, {integ}: {b * nb / el:,.0f} vehicle-steps/s")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
