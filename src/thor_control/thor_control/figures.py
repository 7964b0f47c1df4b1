"""``python -m thor_control.figures``: the closed-loop figures of docs/control.md.

    python -m thor_control.figures hover_box --vehicle spartan --seed 1 --gust 1 --png track.png
    python -m thor_control.figures ft_a --seed 1
    python -m thor_control.figures cruise_orbit --seed 1
    python -m thor_control.figures cyclic_response --vehicle spartan

Each prints one line of figures (``key=value``). Recordings go to a temporary folder
unless ``--out`` names a path that does not exist yet.
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

from thor_dynamics.params import ParameterError, load_vehicle

from .evaluate import fly_cruise_orbit, fly_ft_a, fly_hover_box
from .identify import cyclic_response, free_tilt_mode

FIGURES = ("hover_box", "ft_a", "cruise_orbit", "cyclic_response")


def _fail(msg: str) -> int:
    print(f"thor_control.figures: {msg}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m thor_control.figures", description=__doc__.splitlines()[0])
    ap.add_argument("figure", help=f"one of {', '.join(FIGURES)}")
    ap.add_argument("--vehicle", default=None, help="spartan, mini or a YAML (default: spartan for hover_box, "
                                                    "mini otherwise)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the scenario's)")
    ap.add_argument("--gust", type=float, default=1.0, help="hover_box: gust scale (x the small gust; 0 = none)")
    ap.add_argument("--motor-cyclic", action="store_true", help="hover_box: differential-throttle cyclic too")
    ap.add_argument("--png", default=None, help="hover_box: write the x-y track here")
    ap.add_argument("--out", default=None, help="recording path (must not exist)")
    a = ap.parse_args(argv)
    if a.figure not in FIGURES:
        return _fail(f"figure {a.figure!r}: expected one of {', '.join(FIGURES)}")
    if a.duration is not None and not (math.isfinite(a.duration) and a.duration > 0):
        return _fail(f"--duration must be a positive number of seconds, got {a.duration}")
    if not (math.isfinite(a.gust) and a.gust >= 0):
        return _fail(f"--gust must be >= 0, got {a.gust}")
    if a.out is not None and Path(a.out).exists():
        return _fail(f"--out {a.out!r}: already exists (recordings are never overwritten)")
    vehicle = a.vehicle or ("spartan" if a.figure in ("hover_box", "cyclic_response") else "mini")
    try:
        p = load_vehicle(vehicle)
    except (ParameterError, OSError, ValueError) as exc:
        return _fail(f"--vehicle {vehicle!r}: {exc}")
    if a.figure in ("ft_a", "cruise_orbit") and not p.actuators.has_collective_servo:
        return _fail(f"--vehicle {vehicle!r}: {a.figure} needs the collective servo (THOR-Mini)")
    with tempfile.TemporaryDirectory(prefix="thor_fig_") as tmp:
        out = Path(a.out) if a.out else Path(tmp) / "run.mcap"
        if a.figure == "hover_box":
            r = fly_hover_box(p, a.seed, out, duration_s=a.duration or 70.0, gust_scale=a.gust,
                              motor_cyclic=a.motor_cyclic, png=a.png)
            print(f"{p.name} hover_box seed={a.seed} gust=x{a.gust:g} motor_cyclic={a.motor_cyclic}: "
                  f"extent_x={r.extent_m[0]:.3f} m extent_y={r.extent_m[1]:.3f} m inside_box={r.inside_box} "
                  f"z=[{r.height_range_m[0]:.3f}, {r.height_range_m[1]:.3f}] m azimuth_rms={r.azimuth_rms_rad:.4f} rad "
                  f"azimuth_max={r.azimuth_max_rad:.4f} rad max_tilt={r.max_tilt_rad:.4f} rad "
                  f"flown={r.duration_s:.1f} s error={r.error}")
        elif a.figure == "ft_a":
            f = fly_ft_a(p, a.seed, out, duration_s=a.duration)
            print(f"{p.name} ft_a seed={a.seed}: time_to_stop={f.time_to_stop_s:.3f} s "
                  f"altitude_lost={f.altitude_lost_m:.3f} m max_tilt={f.max_tilt_rad:.4f} rad "
                  f"final_wing={f.final_wing_angle_rad:.4f} rad final_rates=({f.final_omega_rad_s[0]:.3f}, "
                  f"{f.final_omega_rad_s[1]:.3f}, {f.final_omega_rad_s[2]:.3f}) rad/s error={f.error}")
        elif a.figure == "cruise_orbit":
            c = fly_cruise_orbit(p, a.seed, out, duration_s=a.duration or 40.0)
            print(f"{p.name} cruise_orbit seed={a.seed} (after 20 s): radius_error_mean={c.radius_error_m[0]:.3f} m "
                  f"radius_error_max={c.radius_error_m[1]:.3f} m speed_mean={c.speed_m_s[0]:.2f} m/s "
                  f"speed_range=[{c.speed_m_s[1]:.2f}, {c.speed_m_s[2]:.2f}] m/s altitude_error_max="
                  f"{c.altitude_error_m:.3f} m turned={c.turned_rad:.2f} rad error={c.error}")
        else:
            lam = free_tilt_mode(p)
            parts = [f"{p.name} free_tilt_mode={lam.real:.3f}{lam.imag:+.3f}j 1/s"]
            for ch in ("flaps", "motors"):
                r2 = cyclic_response(p, ch)
                parts.append(f"{ch}: gain={r2.gain:.4f} phase={math.degrees(r2.phase_rad):.1f} deg")
            print("  ".join(parts))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
