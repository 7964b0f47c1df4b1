"""Closed-loop forward-transition campaign: many hover -> FT-a -> FT-b -> cruise flights.

Each case flies the compiled THOR-Mini simulator with sensor noise through
:func:`thor_dynamics.scenarios.run_scenario`, with a :class:`~thor_dynamics.scenarios.Scenario`
whose controller is thor_control's whole-flight controller
(:func:`thor_control.flight.build_transition_flight`: the :class:`~.sequencer.FtSequencer`
with HoverController / FtAController / FtBRateFollower / CruiseController). The craft is
hand-launched spinning at ``hover_height_m`` with a random initial yaw, hovers >= 5 s
(Sec. 3.4.2), and the transition starts from the heading FT-a leaves; the target heading
is random too. All draws come from one ``np.random.Generator(seed)``.

**Stable cruise** (the success measure; ground truth of the simulator, 250 Hz):

1. the sequencer reached CRUISE and never ABORTed, and the run did not stop early;
2. CRUISE was held for at least ``settle_s + window_s`` (5 + 5 s);
3. over the last ``window_s`` of the flight: speed within ``airspeed_sp +- speed_tol`` (8 +- 1.5 m/s),
   height within ``altitude_tol`` (2 m) of the cruise altitude (the altitude at the start of
   FT-a), ground course within ``course_tol`` (0.3 rad) of the target, body z (the roll axis)
   within ``nose_tol`` (0.8 rad) of the target direction, and |bank| (body x against the
   horizontal) below ``bank_tol`` (0.5 rad);
4. never below ``floor_m`` (2 m) after the start of FT-a.

Reported per case: initial yaw, target heading, yaw_init, the phase times (FT-a length,
FT-b length against the table's t_f), the altitude lost in the transition (altitude at the
start of FT-a minus the lowest altitude until CRUISE), the lowest altitude over the whole
flight after the start of FT-a and how far that is below the FT-a altitude (``sink``), the
largest distance from the FT-a altitude after the hand-over to cruise (``dev``, the
sequencer's CRUISE onwards: issue 14 asks for <= 0.5 m), and why a case failed.

``python -m thor_transition.campaign --n 64 --seed 0 --out DIR`` prints the table and the
success rate, writes ``campaign.json`` and, for the first case, ``fig22_attitude.png``
(attitude through FT-a and FT-b) and ``fig23_rates.png`` (desired vs actual body rates in
FT-b). The CLI flies the cases on the distributed engine (:func:`run_campaign_distributed`:
a local cluster of one worker per core by default, ``--workers N``, ``--workers 0`` for
this process alone, ``--scheduler tcp://HOST:PORT`` for an existing cluster); each case's
result is written to ``DIR/results`` as it comes, and the same command on the same DIR
flies only the cases not yet done (docs/scale.md). :func:`run_campaign` flies them one
after the other in this process, with the same results.
"""
from __future__ import annotations

import argparse
import functools
import json
import math
import os
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from thor_dynamics.distributed import RunError, add_engine_arguments, engine_options
from thor_dynamics.model import ModelOptions, initial_state
from thor_dynamics.params import VehicleParams, load_vehicle
from thor_dynamics.scenarios import Scenario, Setpoints, run_scenario
from thor_msgs_py.recording import read_recording

from .attitude import angle_between, enu_yaw_from_paper_heading, rotate, wrap_pi
from .tables import FtTable, TableError, default_table_path


#: Issue 14 (the cruise hand-over): the cruise law's hand-over was tuned on campaigns of these
#: seeds only ...
TUNING_SEEDS: tuple[int, ...] = (0, 77)
#: ... and these, frozen before the tuning ended, were flown once afterwards (docs/transition.md,
#: "Closed loop"); a change of the law is judged on fresh seeds, not on these again.
HELD_OUT_SEEDS: tuple[int, ...] = (1401, 1402)
#: The back-transition campaign's seed (flown once; seed 5 was used while writing it).
BACK_TRANSITION_SEED = 1403


@dataclass(frozen=True)
class CampaignConfig:
    """Flight and success-measure settings (m, s, rad, m/s)."""

    hover_height_m: float = 10.0
    airspeed_sp_m_s: float = 8.0
    settle_s: float = 5.0
    window_s: float = 5.0
    speed_tol_m_s: float = 1.5
    altitude_tol_m: float = 2.0
    course_tol_rad: float = 0.3
    nose_tol_rad: float = 0.8
    bank_tol_rad: float = 0.5
    floor_m: float = 2.0
    #: Simulated time allowed to reach CRUISE (s; about 8.5 s are needed: 5 s hover, FT-a,
    #: FT-b); every run lasts this plus settle_s + window_s.
    reach_cruise_by_s: float = 14.0


@dataclass
class CaseResult:
    """One flight of the campaign (angles rad, times s, heights m)."""

    index: int
    initial_yaw_rad: float
    target_heading_rad: float
    noise_seed: int
    success: bool = False
    reason: str = ""
    modes: list[str] = field(default_factory=list)
    yaw_init_rad: float | None = None
    t_f_s: float | None = None
    t_ft_a_s: float | None = None
    ft_a_duration_s: float | None = None
    ft_b_duration_s: float | None = None
    cruise_held_s: float = 0.0
    altitude_at_ft_m: float | None = None
    altitude_lost_ft_m: float | None = None
    min_altitude_after_ft_m: float | None = None
    sink_below_ft_m: float | None = None
    handover_deviation_m: float | None = None
    window_speed_m_s: tuple[float, float] | None = None
    window_altitude_error_m: float | None = None
    window_course_error_rad: float | None = None
    window_nose_error_rad: float | None = None
    window_bank_rad: float | None = None
    abort: str = ""
    respin_unavailable: bool = False
    wall_s: float = 0.0


class _Logged:
    """Wraps the flight controller; keeps (t, phase, rate setpoint, attitude setpoint) per tick."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.t: list[float] = []
        self.phase: list[str] = []
        self.rate_sp: list[tuple[float, float, float]] = []
        self.att_sp: list[tuple[float, float, float, float]] = []

    @property
    def mode(self) -> str:
        return self.inner.mode

    def update(self, t: float, sensors: Any, dt_s: float) -> np.ndarray:
        cmd = self.inner.update(t, sensors, dt_s)
        sp = self.inner.last_setpoint
        self.t.append(t)
        self.phase.append(self.inner.mode)
        r = sp.body_rate_rad_s if sp is not None and sp.body_rate_rad_s is not None else (math.nan,) * 3
        a = sp.attitude_wxyz if sp is not None and sp.attitude_wxyz is not None else (math.nan,) * 4
        self.rate_sp.append(tuple(float(v) for v in r))  # type: ignore[arg-type]
        self.att_sp.append(tuple(float(v) for v in a))  # type: ignore[arg-type]
        return cmd


class _SharedParts:
    """Effectiveness tables and the FT table, built once per campaign."""

    def __init__(self, p: VehicleParams, table: FtTable) -> None:
        from thor_control.cruise import CruiseController
        from thor_control.ft_a import EffectivenessTable
        from thor_control.flight import CruisePlan
        from thor_control.ft_b import FtBConfig, SpeedScheduledAllocation

        self.table = table
        self.ft_a_table = EffectivenessTable.build(p)
        c = FtBConfig()
        self.ft_b_allocation = SpeedScheduledAllocation(p, c.airspeeds_m_s, c.allocation, c.throttles)
        self.cruise_table = CruiseController(p).table
        gains = CruisePlan().gains
        self.cruise_allocation = (None if gains.scheduled_airspeeds_m_s is None else
                                  SpeedScheduledAllocation(p, gains.scheduled_airspeeds_m_s, gains.allocation))


def draw_cases(n: int, seed: int) -> list[tuple[float, float, int]]:
    """``n`` (initial ENU yaw, target paper heading, noise seed), uniform angles in [-pi, pi)."""
    if n < 1:
        raise ValueError(f"--n must be >= 1, got {n}")
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):  # one case after the other: the first k cases do not depend on n
        yaw, heading = rng.uniform(-math.pi, math.pi, 2)
        out.append((float(yaw), float(heading), int(rng.integers(0, 2**31 - 1))))
    return out


def fly_case(p: VehicleParams, index: int, initial_yaw_rad: float, target_heading_rad: float, noise_seed: int,
             out: str | Path, config: CampaignConfig = CampaignConfig(), parts: _SharedParts | None = None,
             keep_log: bool = False) -> tuple[CaseResult, dict[str, Any] | None]:
    """Fly one case, record it to ``out`` and judge it (module docstring).

    Returns
    -------
    CaseResult, and (with ``keep_log``) the arrays for the figures: ground-truth t, quaternion,
    body rates, and the controller log (t, phase, rate and attitude setpoints).
    """
    from thor_control.flight import CruisePlan, build_transition_flight

    c = config
    if parts is None:
        parts = _SharedParts(p, FtTable.load(default_table_path("mini"), p))
    res = CaseResult(index, initial_yaw_rad, target_heading_rad, noise_seed)

    def start(pp: VehicleParams) -> np.ndarray:
        return initial_state(pp, position=(0.0, 0.0, c.hover_height_m), yaw_rad=initial_yaw_rad,
                             omega_z_rad_s=pp.control.omega_z_target_rad_s)

    def controller(pp: VehicleParams, opts: ModelOptions, x0: np.ndarray) -> Any:
        return build_transition_flight(pp, x0, target_heading_rad, CruisePlan(airspeed_m_s=c.airspeed_sp_m_s),
                                       table=parts.table, opts=opts, ft_a_table=parts.ft_a_table,
                                       ft_b_allocation=parts.ft_b_allocation, cruise_table=parts.cruise_table,
                                       cruise_allocation=parts.cruise_allocation)

    duration = c.reach_cruise_by_s + c.settle_s + c.window_s
    sc = Scenario("ft_campaign_case", "hover, FT from the heading FT-a leaves, cruise", duration,
                  lambda t, pp: Setpoints(), controller=controller, initial_state=start)
    x0 = start(p)
    flight = controller(p, ModelOptions(), x0)
    logged = _Logged(flight)

    wall = time.perf_counter()
    summary = run_scenario(p, sc, noise_seed, out, duration_s=duration, controller=logged)
    res.wall_s = time.perf_counter() - wall
    seq = flight.sequencer
    hist = seq.status.history
    res.modes = ["HOVER"] + [m for _, m in hist]
    res.yaw_init_rad, res.t_f_s = seq.status.yaw_init_rad, seq.status.t_f_s
    res.abort = "" if seq.status.abort_reason is None else f"{seq.status.abort_reason.value}: {seq._abort_detail}"
    res.respin_unavailable = flight.respin_unavailable
    times = {m: t for t, m in hist}
    gt = read_recording(out).ground_truth
    assert gt is not None
    t = gt.t
    if "FT_A" in times:
        res.t_ft_a_s = times["FT_A"]
        if "FT_B" in times:
            res.ft_a_duration_s = times["FT_B"] - times["FT_A"]
        if "CRUISE" in times:
            res.ft_b_duration_s = times["CRUISE"] - times["FT_B"]
            res.cruise_held_s = float(summary.duration_s - times["CRUISE"])
        altitude_figures(res, t, gt.position[:, 2], times)
    res.success, res.reason = _judge(res, gt, summary, c)
    log = None
    if keep_log:
        log = {"t": t, "q": gt.quaternion, "w": gt.angular_velocity_body, "z": gt.position[:, 2],
               "ctl_t": np.array(logged.t), "ctl_phase": list(logged.phase), "rate_sp": np.array(logged.rate_sp),
               "att_sp": np.array(logged.att_sp)}
    return res, log


def altitude_figures(res: CaseResult, t: np.ndarray, z: np.ndarray, times: dict[str, float]) -> None:
    """Fill the altitude figures of ``res`` from the true height ``z`` (m) at ``t`` (s) and the
    phase start times: the FT-a altitude, the lowest altitude over the whole flight after the
    start of FT-a and the sink below the FT-a altitude, the altitude lost until CRUISE, and
    the largest distance from the FT-a altitude after the hand-over (CRUISE onwards)."""
    i_a = int(np.searchsorted(t, times["FT_A"]))
    res.altitude_at_ft_m = float(z[i_a])
    res.min_altitude_after_ft_m = float(np.min(z[i_a:]))
    res.sink_below_ft_m = res.altitude_at_ft_m - res.min_altitude_after_ft_m
    if "CRUISE" in times:
        i_c = int(np.searchsorted(t, times["CRUISE"]))
        res.altitude_lost_ft_m = res.altitude_at_ft_m - float(np.min(z[i_a:i_c + 1]))
        res.handover_deviation_m = float(np.max(np.abs(z[i_c:] - res.altitude_at_ft_m)))


def _judge(res: CaseResult, gt: Any, summary: Any, c: CampaignConfig) -> tuple[bool, str]:
    if summary.error:
        return False, f"run stopped: {summary.error}"
    if "ABORT" in res.modes:
        return False, f"abort ({res.abort})"
    if "CRUISE" not in res.modes:
        return False, f"no CRUISE (modes {'>'.join(res.modes)})"
    if res.cruise_held_s < c.settle_s + c.window_s - 0.01:
        return False, f"CRUISE held {res.cruise_held_s:.1f} s < {c.settle_s + c.window_s} s"
    win = gt.t >= gt.t[-1] - c.window_s
    v = gt.velocity_world[win]
    speed = np.linalg.norm(v, axis=1)
    res.window_speed_m_s = (float(speed.min()), float(speed.max()))
    alt_err = np.abs(gt.position[win, 2] - float(res.altitude_at_ft_m))  # type: ignore[arg-type]
    res.window_altitude_error_m = float(alt_err.max())
    chi_t = enu_yaw_from_paper_heading(res.target_heading_rad)
    course_err = np.array([abs(wrap_pi(math.atan2(b, a) - chi_t)) for a, b in v[:, :2]])
    res.window_course_error_rad = float(course_err.max())
    target_dir = np.array([math.cos(chi_t), math.sin(chi_t), 0.0])
    q = gt.quaternion[win]
    nose = np.array([rotate(qq, np.array([0.0, 0.0, 1.0])) for qq in q])
    starboard = np.array([rotate(qq, np.array([1.0, 0.0, 0.0])) for qq in q])
    res.window_nose_error_rad = float(np.max(np.arccos(np.clip(nose @ target_dir, -1.0, 1.0))))
    res.window_bank_rad = float(np.max(np.abs(np.arcsin(np.clip(starboard[:, 2], -1.0, 1.0)))))
    bad = []
    if res.window_speed_m_s[0] < c.airspeed_sp_m_s - c.speed_tol_m_s or res.window_speed_m_s[1] > c.airspeed_sp_m_s + c.speed_tol_m_s:
        bad.append(f"speed {res.window_speed_m_s[0]:.1f}-{res.window_speed_m_s[1]:.1f} m/s")
    if res.window_altitude_error_m > c.altitude_tol_m:
        bad.append(f"altitude error {res.window_altitude_error_m:.2f} m")
    if res.window_course_error_rad > c.course_tol_rad:
        bad.append(f"course error {res.window_course_error_rad:.2f} rad")
    if res.window_nose_error_rad > c.nose_tol_rad:
        bad.append(f"nose {res.window_nose_error_rad:.2f} rad off the target direction")
    if res.window_bank_rad > c.bank_tol_rad:
        bad.append(f"bank {res.window_bank_rad:.2f} rad")
    if res.min_altitude_after_ft_m is not None and res.min_altitude_after_ft_m < c.floor_m:
        bad.append(f"down to {res.min_altitude_after_ft_m:.2f} m")
    return (not bad), "; ".join(bad)


def run_campaign(p: VehicleParams, n: int, seed: int, out_dir: str | Path, config: CampaignConfig = CampaignConfig(),
                 table: FtTable | None = None, figures: bool = True, keep_recordings: bool = False,
                 progress: Any = None, only: Sequence[int] | None = None) -> list[CaseResult]:
    """Fly ``n`` cases (seeded), write ``campaign.json`` and the figures to ``out_dir``.

    ``progress``: optional callable(CaseResult) after each case (the CLI prints a row).
    ``only``: fly just these case indices of the ``n`` drawn (the draws, hence each case, are
    the same as in the full campaign; the figures are of the first case flown).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    parts = _SharedParts(p, FtTable.load(default_table_path("mini"), p) if table is None else table)
    results: list[CaseResult] = []
    with tempfile.TemporaryDirectory(prefix="thor_campaign_") as tmp:
        rec_dir = out / "recordings" if keep_recordings else Path(tmp)
        rec_dir.mkdir(parents=True, exist_ok=True)
        for i, (yaw, heading, noise) in enumerate(draw_cases(n, seed)):
            if only is not None and i not in only:
                continue
            res, log = fly_case(p, i, yaw, heading, noise, rec_dir / f"case_{i:03d}.mcap", config, parts,
                                keep_log=figures and not results)
            results.append(res)
            if log is not None:
                plot_fig22(log, out / "fig22_attitude.png", res)
                plot_fig23(log, out / "fig23_rates.png", res)
            if progress is not None:
                progress(res)
    (out / "campaign.json").write_text(json.dumps({"vehicle": p.name, "n": n, "seed": seed,
                                                   "config": asdict(config),
                                                   "success_rate": success_rate(results),
                                                   "cases": [asdict(r) for r in results]}, indent=1))
    return results


def altitude_summary(results: Sequence[CaseResult], bound_m: float = 0.5) -> list[str]:
    """Lines on the altitude over the whole flight: lowest altitude (after the start of FT-a)
    and sink below the FT-a altitude, and the largest distance from it after the hand-over."""
    out = []
    low = [r.min_altitude_after_ft_m for r in results if r.min_altitude_after_ft_m is not None]
    sink = [r.sink_below_ft_m for r in results if r.sink_below_ft_m is not None]
    if low:
        out.append(f"lowest altitude over the whole flight (after the start of FT-a): {min(low):.2f} m; sink below "
                   f"the FT-a altitude: mean {np.mean(sink):.2f} m, max {np.max(sink):.2f} m")
    dev = [r.handover_deviation_m for r in results if r.handover_deviation_m is not None]
    if dev:
        within = sum(d <= bound_m for d in dev)
        out.append(f"after the hand-over to cruise, largest distance from the FT-a altitude: mean {np.mean(dev):.2f} m, "
                   f"max {np.max(dev):.2f} m; within {bound_m} m: {within}/{len(dev)}")
    return out


def success_rate(results: Sequence[CaseResult]) -> float:
    """Fraction of the cases that reached stable cruise."""
    return sum(r.success for r in results) / len(results) if results else 0.0


# ------------------------------------------------------------------ execution on the distributed engine
# How the flights are dispatched (thor_dynamics.distributed, docs/scale.md): one task per
# case, each flown by fly_case on a worker exactly as run_campaign flies it in this process,
# so the results are the same; the tasks' results go to OUT/results as they come and a
# stopped campaign resumes where it stopped.


@functools.lru_cache(maxsize=4)
def _worker_parts(vehicle: str, digest: str) -> tuple[VehicleParams, _SharedParts]:
    """The vehicle and the shared tables, built once per worker process."""
    p = load_vehicle(vehicle)
    if p.digest() != digest:
        raise ValueError(f"vehicle {vehicle!r} on this worker has digest {p.digest()}, the campaign's is {digest}")
    return p, _SharedParts(p, FtTable.load(default_table_path("mini"), p))


def campaign_tasks(vehicle: str, p: VehicleParams, n: int, seed: int, config: CampaignConfig,
                   recordings: str | Path | None = None, only: Sequence[int] | None = None) -> list[dict[str, Any]]:
    """One task per case (``key`` ``case_NNN``): the draws of :func:`draw_cases` and what a worker needs to fly it."""
    tasks = []
    for i, (yaw, heading, noise) in enumerate(draw_cases(n, seed)):
        if only is not None and i not in only:
            continue
        tasks.append({"key": f"case_{i:03d}", "vehicle": vehicle, "vehicle_digest": p.digest(), "index": i,
                      "initial_yaw_rad": yaw, "target_heading_rad": heading, "noise_seed": noise,
                      "config": asdict(config),
                      "recording": None if recordings is None else str(Path(recordings) / f"case_{i:03d}.mcap")})
    return tasks


def fly_campaign_task(task: dict[str, Any]) -> dict[str, Any]:
    """Fly one task of :func:`campaign_tasks` on a worker; the CaseResult as a dict.

    The recording goes to a temporary folder (beside its target when the task keeps it,
    then renamed there, so a flight killed half-way leaves none in its place).
    """
    p, parts = _worker_parts(task["vehicle"], task["vehicle_digest"])
    config = CampaignConfig(**task["config"])
    target = task["recording"]
    with tempfile.TemporaryDirectory(prefix="thor_campaign_", dir=None if target is None else Path(target).parent) as tmp:
        rec = Path(tmp) / "case.mcap"
        res, _ = fly_case(p, task["index"], task["initial_yaw_rad"], task["target_heading_rad"], task["noise_seed"],
                          rec, config, parts)
        if target is not None:
            os.replace(rec, target)
    return asdict(res)


def case_from_dict(d: dict[str, Any]) -> CaseResult:
    """A CaseResult back from its dict (JSON turned its tuples into lists)."""
    d = dict(d)
    if d.get("window_speed_m_s") is not None:
        d["window_speed_m_s"] = tuple(d["window_speed_m_s"])
    return CaseResult(**d)


def run_campaign_distributed(vehicle: str, n: int, seed: int, out_dir: str | Path,
                             config: CampaignConfig = CampaignConfig(), figures: bool = True,
                             keep_recordings: bool = False, only: Sequence[int] | None = None,
                             scheduler: str | None = None, workers: int | None = None, resume: bool = True,
                             progress: bool = True, on_case: Any = None) -> list[CaseResult]:
    """:func:`run_campaign` on the distributed engine: the same cases, the same results, in index order.

    ``vehicle``: name or YAML path (every worker loads it). ``on_case``: optional
    callable(CaseResult) -> line to print, after each case. Writes ``campaign.json`` as
    run_campaign does (over every case of the folder's results that this call asks for) and,
    with ``figures``, flies the first case again in this process for its figures (the same
    flight: a check that it gives the stored result).
    """
    from thor_dynamics.distributed import run_tasks

    p = load_vehicle(vehicle)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rec_dir = out / "recordings" if keep_recordings else None
    if rec_dir is not None:
        rec_dir.mkdir(parents=True, exist_ok=True)
    tasks = campaign_tasks(vehicle, p, n, seed, config, None if rec_dir is None else rec_dir.resolve(), only)
    params = {"campaign": "forward transition", "vehicle": vehicle, "vehicle_digest": p.digest(), "seed": seed,
              "config": asdict(config)}

    def summary(done: dict[str, Any]) -> str:
        ok = sum(1 for r in done.values() if r["success"])
        return f"stable cruise {ok}/{len(done)}"

    run = run_tasks(fly_campaign_task, tasks, out, scheduler=scheduler, workers=workers, resume=resume,
                    progress=progress, params=params, summary=summary,
                    on_result=None if on_case is None else (lambda key, r: on_case(case_from_dict(r))))
    results = [case_from_dict(run.results[t["key"]]) for t in tasks if t["key"] in run.results]
    if figures and results:
        first = results[0]
        t0 = tasks[[t["index"] for t in tasks].index(first.index)]
        with tempfile.TemporaryDirectory(prefix="thor_campaign_fig_") as tmp:
            again, log = fly_case(p, first.index, t0["initial_yaw_rad"], t0["target_heading_rad"], t0["noise_seed"],
                                  Path(tmp) / "case.mcap", config, keep_log=True)
        if {**asdict(again), "wall_s": 0.0} != {**asdict(first), "wall_s": 0.0}:
            print(f"warning: case {first.index} flown again for the figures differs from its stored result",
                  file=sys.stderr)
        assert log is not None
        plot_fig22(log, out / "fig22_attitude.png", again)
        plot_fig23(log, out / "fig23_rates.png", again)
    (out / "campaign.json").write_text(json.dumps({"vehicle": p.name, "n": n, "seed": seed,
                                                   "config": asdict(config),
                                                   "success_rate": success_rate(results),
                                                   "cases": [asdict(r) for r in results]}, indent=1))
    if run.failed:
        raise CampaignTaskError(run.failed)
    return results


class CampaignTaskError(RuntimeError):
    """Some cases raised instead of returning a result (key -> traceback); the others are written."""

    def __init__(self, failed: dict[str, str]) -> None:
        self.failed = failed
        first = next(iter(failed.items()))
        super().__init__(f"{len(failed)} case(s) failed, e.g. {first[0]}: "
                         f"{(first[1].strip().splitlines() or [''])[-1]}")

# ------------------------------------------------------------------ back transition


@dataclass(frozen=True)
class BackCampaignConfig:
    """The back-transition campaign (m, s, rad, m/s): hover, FT to a random heading, cruise at a
    random speed for ``cruise_s``, then the planned back transition (BT_FLARE, BT_SPIN) to the hover.

    **Stable hover**: the sequencer reached HOVER after BT_SPIN and never ABORTed, and from then on,
    before the flight ends, |omega_z - target| <= ``omega_tol`` x target, tilt < ``tilt_tol`` and
    |v| < ``speed_tol`` were all held for ``hold_s`` without a break (ground truth, 250 Hz).
    """

    hover_height_m: float = 10.0
    speed_range_m_s: tuple[float, float] = (6.5, 10.0)
    cruise_s: float = 8.0
    reach_cruise_by_s: float = 14.0
    after_request_s: float = 12.0
    omega_tol: float = 0.1
    tilt_tol_rad: float = 0.1
    speed_tol_m_s: float = 0.5
    hold_s: float = 3.0


@dataclass
class BackCaseResult:
    """One back-transition flight (angles rad, times s, heights m)."""

    index: int
    initial_yaw_rad: float
    target_heading_rad: float
    airspeed_m_s: float
    noise_seed: int
    success: bool = False
    reason: str = ""
    modes: list[str] = field(default_factory=list)
    t_request_s: float | None = None
    flare_s: float | None = None
    spin_s: float | None = None
    altitude_at_request_m: float | None = None
    altitude_lost_m: float | None = None
    max_climb_m: float | None = None
    stable_after_s: float | None = None
    abort: str = ""
    wall_s: float = 0.0


def draw_back_cases(n: int, seed: int, config: BackCampaignConfig = BackCampaignConfig()
                    ) -> list[tuple[float, float, float, int]]:
    """``n`` (initial ENU yaw, target paper heading, cruise airspeed, noise seed) from ``default_rng(seed)``."""
    if n < 1:
        raise ValueError(f"--n must be >= 1, got {n}")
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        yaw, heading = rng.uniform(-math.pi, math.pi, 2)
        speed = rng.uniform(*config.speed_range_m_s)
        out.append((float(yaw), float(heading), float(speed), int(rng.integers(0, 2**31 - 1))))
    return out


def stable_hover_since(t: np.ndarray, ok: np.ndarray, hold_s: float) -> float | None:
    """The start of the first run of ``ok`` samples lasting ``hold_s`` (s), None without one."""
    start = None
    for tt, good in zip(t, ok):
        if not good:
            start = None
        elif start is None:
            start = float(tt)
        if start is not None and tt - start >= hold_s:
            return start
    return None


def fly_back_case(p: VehicleParams, index: int, initial_yaw_rad: float, target_heading_rad: float,
                  airspeed_m_s: float, noise_seed: int, out: str | Path,
                  config: BackCampaignConfig = BackCampaignConfig(), parts: _SharedParts | None = None
                  ) -> BackCaseResult:
    """Fly one back-transition case, record it to ``out`` and judge it (:class:`BackCampaignConfig`)."""
    from thor_control.flight import CruisePlan, build_transition_flight

    c = config
    if parts is None:
        parts = _SharedParts(p, FtTable.load(default_table_path("mini"), p))
    res = BackCaseResult(index, initial_yaw_rad, target_heading_rad, airspeed_m_s, noise_seed)

    def start(pp: VehicleParams) -> np.ndarray:
        return initial_state(pp, position=(0.0, 0.0, c.hover_height_m), yaw_rad=initial_yaw_rad,
                             omega_z_rad_s=pp.control.omega_z_target_rad_s)

    def controller(pp: VehicleParams, opts: ModelOptions, x0: np.ndarray) -> Any:
        return build_transition_flight(pp, x0, target_heading_rad,
                                       CruisePlan(airspeed_m_s=airspeed_m_s, back_transition_after_s=c.cruise_s),
                                       table=parts.table, opts=opts, ft_a_table=parts.ft_a_table,
                                       ft_b_allocation=parts.ft_b_allocation, cruise_allocation=parts.cruise_allocation)

    duration = c.reach_cruise_by_s + c.cruise_s + c.after_request_s
    sc = Scenario("bt_campaign_case", "hover, FT, cruise, back transition to the hover", duration,
                  lambda t, pp: Setpoints(), controller=controller, initial_state=start)
    flight = controller(p, ModelOptions(), start(p))
    wall = time.perf_counter()
    summary = run_scenario(p, sc, noise_seed, out, duration_s=duration, controller=flight)
    res.wall_s = time.perf_counter() - wall
    seq = flight.sequencer
    hist = seq.status.history
    res.modes = ["HOVER"] + [m for _, m in hist]
    res.abort = "" if seq.status.abort_reason is None else f"{seq.status.abort_reason.value}: {seq._abort_detail}"
    times = {m: t for t, m in hist}
    gt = read_recording(out).ground_truth
    assert gt is not None
    res.success, res.reason = judge_back(res, gt, times, summary, p, c)
    return res


def judge_back(res: BackCaseResult, gt: Any, times: dict[str, float], summary: Any, p: VehicleParams,
               c: BackCampaignConfig) -> tuple[bool, str]:
    """Fill the figures of ``res`` and say whether it reached a stable hover (and why not)."""
    t, z = gt.t, gt.position[:, 2]
    if "BT_FLARE" in times:
        res.t_request_s = times["BT_FLARE"]
        i_r = int(np.searchsorted(t, times["BT_FLARE"]))
        res.altitude_at_request_m = float(z[i_r])
        res.altitude_lost_m = res.altitude_at_request_m - float(np.min(z[i_r:]))
        res.max_climb_m = float(np.max(z[i_r:])) - res.altitude_at_request_m
        if "BT_SPIN" in times:
            res.flare_s = times["BT_SPIN"] - times["BT_FLARE"]
    if summary.error:
        return False, f"run stopped: {summary.error}"
    if "ABORT" in res.modes:
        return False, f"abort ({res.abort})"
    if "BT_FLARE" not in res.modes:
        return False, f"no back transition (modes {'>'.join(res.modes)})"
    if res.modes[-1] != "HOVER" or "BT_SPIN" not in times:
        return False, f"not back in HOVER (modes {'>'.join(res.modes)})"
    t_h = [tt for tt, m in zip(times.values(), times.keys()) if m == "HOVER"]
    t_hover = max(t_h) if t_h else times["BT_SPIN"]
    res.spin_s = t_hover - times["BT_SPIN"]
    sel = t >= t_hover
    q = gt.quaternion[sel]
    tilt = np.arccos(np.clip(1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2), -1.0, 1.0))
    target = p.control.omega_z_target_rad_s
    ok = ((np.abs(gt.angular_velocity_body[sel, 2] - target) <= c.omega_tol * target) & (tilt < c.tilt_tol_rad)
          & (np.linalg.norm(gt.velocity_world[sel], axis=1) < c.speed_tol_m_s))
    since = stable_hover_since(t[sel], ok, c.hold_s)
    if since is None:
        return False, f"no stable hover for {c.hold_s} s after HOVER at {t_hover:.1f} s"
    res.stable_after_s = since - float(times["BT_FLARE"])
    return True, ""


def run_back_campaign(p: VehicleParams, n: int, seed: int, out_dir: str | Path,
                      config: BackCampaignConfig = BackCampaignConfig(), table: FtTable | None = None,
                      keep_recordings: bool = False, progress: Any = None,
                      only: Sequence[int] | None = None) -> list[BackCaseResult]:
    """Fly ``n`` seeded back-transition cases; write ``back_campaign.json`` to ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    parts = _SharedParts(p, FtTable.load(default_table_path("mini"), p) if table is None else table)
    results: list[BackCaseResult] = []
    with tempfile.TemporaryDirectory(prefix="thor_bt_campaign_") as tmp:
        rec_dir = out / "recordings" if keep_recordings else Path(tmp)
        rec_dir.mkdir(parents=True, exist_ok=True)
        for i, (yaw, heading, speed, noise) in enumerate(draw_back_cases(n, seed, config)):
            if only is not None and i not in only:
                continue
            res = fly_back_case(p, i, yaw, heading, speed, noise, rec_dir / f"bt_case_{i:03d}.mcap", config, parts)
            results.append(res)
            if progress is not None:
                progress(res)
    (out / "back_campaign.json").write_text(json.dumps({"vehicle": p.name, "n": n, "seed": seed,
                                                        "config": asdict(config),
                                                        "success_rate": success_rate(results),  # type: ignore[arg-type]
                                                        "cases": [asdict(r) for r in results]}, indent=1))
    return results


_BACK_HEADER = (f"{'case':>4} {'yaw0':>6} {'target':>6} {'V m/s':>5} {'flare s':>7} {'spin s':>6} {'lost m':>6} "
                f"{'climb m':>7} {'stable s':>8} {'ok':>3}  reason")


def _back_row(r: BackCaseResult) -> str:
    def f(v: float | None, fmt: str) -> str:
        return format(v, fmt) if v is not None else "-"

    return (f"{r.index:>4} {r.initial_yaw_rad:>+6.2f} {r.target_heading_rad:>+6.2f} {r.airspeed_m_s:>5.1f} "
            f"{f(r.flare_s, '7.2f'):>7} {f(r.spin_s, '6.2f'):>6} {f(r.altitude_lost_m, '6.2f'):>6} "
            f"{f(r.max_climb_m, '7.2f'):>7} {f(r.stable_after_s, '8.2f'):>8} {'yes' if r.success else 'NO':>3}  {r.reason}")


def back_summary(results: Sequence[BackCaseResult]) -> list[str]:
    """The back-transition campaign's summary lines."""
    ok = [r for r in results if r.success]
    lost = [r.altitude_lost_m for r in results if r.altitude_lost_m is not None]
    climb = [r.max_climb_m for r in results if r.max_climb_m is not None]
    lines = [f"stable hover after the back transition: {len(ok)}/{len(results)} = "
             f"{100.0 * len(ok) / max(len(results), 1):.1f} %"]
    if lost:
        lines.append(f"altitude lost from the request on: mean {np.mean(lost):.2f} m, max {np.max(lost):.2f} m; "
                     f"largest climb {np.max(climb):.2f} m")
    st = [r.stable_after_s for r in ok if r.stable_after_s is not None]
    if st:
        lines.append(f"stable hover reached {np.min(st):.1f}-{np.max(st):.1f} s after the request (median {np.median(st):.1f} s)")
    return lines


# ------------------------------------------------------------------ figures


def _euler_zyx(q: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) of (N, 4) quaternions, rad (ZYX, body -> world)."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.column_stack([roll, pitch, yaw])


def _phase_spans(log: dict[str, Any]) -> dict[str, tuple[float, float]]:
    spans: dict[str, tuple[float, float]] = {}
    for tt, ph in zip(log["ctl_t"], log["ctl_phase"]):
        a, _ = spans.get(ph, (tt, tt))
        spans[ph] = (a, tt)
    return spans


def plot_fig22(log: dict[str, Any], png: str | Path, res: CaseResult) -> Path:
    """Fig. 22: attitude (ZYX Euler angles of the true attitude, and of the sequencer's setpoint) through FT-a and FT-b."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    spans = _phase_spans(log)
    t0 = spans.get("FT_A", (log["t"][0], 0))[0] - 0.5
    t1 = spans.get("FT_B", spans.get("FT_A", (0, log["t"][-1])))[1] + 1.0
    sel = (log["t"] >= t0) & (log["t"] <= t1)
    e = _euler_zyx(log["q"][sel])
    e[:, 2] = np.unwrap(e[:, 2])  # the spin of the hover winds the yaw
    csel = (log["ctl_t"] >= t0) & (log["ctl_t"] <= t1) & np.isfinite(log["att_sp"][:, 0])
    esp = _euler_zyx(log["att_sp"][csel]) if np.any(csel) else np.zeros((0, 3))
    if esp.size:
        esp[:, 2] = np.unwrap(esp[:, 2])
        # put the setpoint's yaw on the same branch as the true yaw at its first sample
        k = int(np.searchsorted(log["t"][sel], log["ctl_t"][csel][0]))
        k = min(k, len(e) - 1)
        esp[:, 2] += 2 * np.pi * np.round((e[k, 2] - esp[0, 2]) / (2 * np.pi))
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 6.5), sharex=True)
    for k, name in enumerate(("roll (about world x)", "pitch (about world y)", "yaw (about world z)")):
        ax = axes[k]
        ax.plot(log["t"][sel], e[:, k], lw=1.0, label="true")
        if esp.size:
            ax.plot(log["ctl_t"][csel], esp[:, k], "--", lw=0.9, label="sequencer setpoint")
        for ph, col in (("FT_A", "tab:orange"), ("FT_B", "tab:green")):
            if ph in spans:
                ax.axvspan(*spans[ph], color=col, alpha=0.12, label=ph if k == 0 else None)
        ax.set_ylabel(f"{name} (rad)", fontsize=8)
        ax.grid(True, lw=0.3)
    axes[0].legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"THOR-Mini FT-a + FT-b attitude (ZYX Euler, ENU), yaw_init {res.yaw_init_rad or 0:+.2f} rad", fontsize=9)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return Path(png)


def plot_fig23(log: dict[str, Any], png: str | Path, res: CaseResult) -> Path:
    """Fig. 23: desired (table feed-forward) vs actual body rates in FT-b (true rates)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    spans = _phase_spans(log)
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 6.0), sharex=True)
    if "FT_B" in spans:
        a, b = spans["FT_B"]
        sel = (log["t"] >= a) & (log["t"] <= b)
        csel = (log["ctl_t"] >= a) & (log["ctl_t"] <= b)
        for k, axis in enumerate("xyz"):
            ax = axes[k]
            ax.plot(log["ctl_t"][csel] - a, log["rate_sp"][csel, k], "--", lw=1.0, label="desired (table)")
            ax.plot(log["t"][sel] - a, log["w"][sel, k], lw=1.0, label="actual")
            ax.set_ylabel(f"w_{axis} (rad/s)")
            ax.grid(True, lw=0.3)
        axes[0].legend(fontsize=7)
    axes[-1].set_xlabel("time since the start of FT-b (s)")
    fig.suptitle(f"THOR-Mini FT-b body rates, yaw_init {res.yaw_init_rad or 0:+.2f} rad, t_f {res.t_f_s or 0:.2f} s",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return Path(png)


# ------------------------------------------------------------------ CLI

_HEADER = (f"{'case':>4} {'yaw0':>6} {'target':>6} {'yaw_init':>8} {'FT-a s':>6} {'FT-b s':>6} {'t_f s':>5} "
           f"{'lost m':>6} {'min z':>6} {'sink m':>6} {'dev m':>5} {'speed m/s':>11} {'ok':>3}  reason")


def _row(r: CaseResult) -> str:
    def f(v: float | None, fmt: str) -> str:
        return format(v, fmt) if v is not None else "-"

    spd = "-" if r.window_speed_m_s is None else f"{r.window_speed_m_s[0]:.1f}-{r.window_speed_m_s[1]:.1f}"
    return (f"{r.index:>4} {r.initial_yaw_rad:>+6.2f} {r.target_heading_rad:>+6.2f} {f(r.yaw_init_rad, '+8.3f'):>8} "
            f"{f(r.ft_a_duration_s, '6.2f'):>6} {f(r.ft_b_duration_s, '6.2f'):>6} {f(r.t_f_s, '5.2f'):>5} "
            f"{f(r.altitude_lost_ft_m, '6.2f'):>6} {f(r.min_altitude_after_ft_m, '6.2f'):>6} "
            f"{f(r.sink_below_ft_m, '6.2f'):>6} {f(r.handover_deviation_m, '5.2f'):>5} {spd:>11} "
            f"{'yes' if r.success else 'NO':>3}  {r.reason}")


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m thor_transition.campaign",
                                 description="Closed-loop FT campaign of the THOR-Mini (hover, FT-a, FT-b, cruise).")
    ap.add_argument("--n", type=int, default=64, help="number of cases (random initial yaw and target heading)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the case draws and of each case's sensor noise")
    ap.add_argument("--out", required=True, help="output folder (campaign.json, fig22_attitude.png, fig23_rates.png)")
    ap.add_argument("--vehicle", default="mini", help="vehicle name or YAML (must have a collective servo)")
    ap.add_argument("--keep-recordings", action="store_true", help="keep each case's MCAP under OUT/recordings")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--cases", default=None, help="comma-separated case indices (0..n-1) to fly alone, e.g. 9,41")
    ap.add_argument("--back", action="store_true",
                    help="the back-transition campaign: random headings and cruise speeds, then cruise -> hover")
    add_engine_arguments(ap)
    a = ap.parse_args(argv)
    try:
        engine = engine_options(a)
    except RunError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if a.n < 1:
        print(f"error: --n must be >= 1, got {a.n}", file=sys.stderr)
        return 2
    only: list[int] | None = None
    if a.cases is not None:
        try:
            only = sorted({int(v) for v in a.cases.split(",") if v.strip()})
        except ValueError:
            print(f"error: --cases must be comma-separated integers, got {a.cases!r}", file=sys.stderr)
            return 2
        if not only or only[0] < 0 or only[-1] >= a.n:
            print(f"error: --cases must be indices within 0..{a.n - 1}, got {a.cases!r}", file=sys.stderr)
            return 2
    if a.seed < 0:
        print(f"error: --seed must be >= 0, got {a.seed}", file=sys.stderr)
        return 2
    try:
        p = load_vehicle(a.vehicle)
    except Exception as exc:  # noqa: BLE001 - one line naming the input
        print(f"error: --vehicle {a.vehicle!r}: {exc}", file=sys.stderr)
        return 2
    if not p.actuators.has_collective_servo:
        print(f"error: --vehicle {a.vehicle!r}: {p.name} has no collective servo, it cannot transition", file=sys.stderr)
        return 2
    out = Path(a.out)
    if out.exists() and not out.is_dir():
        print(f"error: --out {a.out!r} exists and is not a folder", file=sys.stderr)
        return 2
    try:
        table = FtTable.load(default_table_path("mini"), p)
    except TableError as exc:
        print(f"error: FT table: {exc}", file=sys.stderr)
        return 2
    if a.back:
        print(_BACK_HEADER, flush=True)
        t0 = time.perf_counter()
        back = run_back_campaign(p, a.n, a.seed, out, table=table, keep_recordings=a.keep_recordings,
                                 progress=lambda r: print(_back_row(r), flush=True), only=only)
        for line in back_summary(back):
            print(line)
        print(f"seed {a.seed}, {time.perf_counter() - t0:.0f} s wall; wrote {out / 'back_campaign.json'}")
        return 0
    print(_HEADER, flush=True)
    t0 = time.perf_counter()
    vehicle = str(Path(a.vehicle).resolve()) if Path(a.vehicle).suffix in (".yaml", ".yml") else a.vehicle
    try:
        results = run_campaign_distributed(vehicle, a.n, a.seed, out, figures=not a.no_figures,
                                           keep_recordings=a.keep_recordings, only=only, on_case=_row, **engine)
    except RunError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except CampaignTaskError as exc:
        print(f"error: {exc} (see {out / 'results'})", file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:
        print(f"stopped ({exc or 'Ctrl-C'}): the cases done are in {out / 'results'}; the same command resumes",
              file=sys.stderr)
        return 130
    ok = [r for r in results if r.success]
    lost = [r.altitude_lost_ft_m for r in results if r.altitude_lost_ft_m is not None]
    fta = [r.ft_a_duration_s for r in results if r.ft_a_duration_s is not None]
    ftb = [r.ft_b_duration_s for r in results if r.ft_b_duration_s is not None]
    print(f"stable cruise: {len(ok)}/{len(results)} = {100.0 * success_rate(results):.1f} % "
          f"(seed {a.seed}, {time.perf_counter() - t0:.0f} s wall)")
    if lost:
        print(f"altitude lost in the transition: mean {np.mean(lost):.2f} m, max {np.max(lost):.2f} m; "
              f"FT-a {np.min(fta):.2f}-{np.max(fta):.2f} s; FT-b {np.min(ftb):.2f}-{np.max(ftb):.2f} s")
    for line in altitude_summary(results):
        print(line)
    print(f"wrote {out / 'campaign.json'}" + ("" if a.no_figures else f", {out / 'fig22_attitude.png'}, {out / 'fig23_rates.png'}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
