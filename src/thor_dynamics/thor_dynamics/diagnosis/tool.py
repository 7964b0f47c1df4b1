"""The diagnosis end to end: recording in, findings (JSON), report (Markdown) and plots out."""
from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..model import BASE_HOVER_OPTIONS, ModelOptions
from ..params import VehicleParams, load_vehicle
from .analysis import Diagnoser, Settings
from .data import FlightData, load_flight
from .replay import (ROLLOUT_CHANNELS, UNITS, extra_body_wrench, model_parameters, open_loop, open_loop_rmse,
                     open_loop_scan, short_horizon, whole_flight_scan)

#: Models the CLI knows by name (``--model``).
MODELS: dict[str, ModelOptions] = {
    "base": BASE_HOVER_OPTIONS,
    "minimal": ModelOptions(disc_drag=False, ground_effect="off", blade_inflow=False, freestream_effect=False,
                            precession=False),
    "full": ModelOptions(),
}


@dataclass
class Diagnosis:
    """Findings (``findings``: JSON-ready dict) and what the plots need."""

    findings: dict
    diagnoser: Diagnoser
    series: dict


def diagnose(recording: str | Path | FlightData, vehicle: str | VehicleParams = "spartan",
             model: str | ModelOptions = "base", out: str | Path | None = None, settings: Settings = Settings(),
             rollouts: bool = True, paper_scan: bool = True) -> Diagnosis:
    """Diagnose a recording against a model.

    Parameters
    ----------
    recording : path or FlightData
        rosbag2 folder / bare MCAP (only imu, mag, mocap pose and actuators are read).
    vehicle : str or VehicleParams
    model : str or ModelOptions
        ``base`` (``BASE_HOVER_OPTIONS``, the paper's base model), ``minimal``, ``full``.
    out : path, optional
        Folder for ``findings.json``, ``report.md`` and the PNG plots.
    rollouts : bool
        Also run the output-error checks (short horizons, open loop). False is the fast
        path the blind benchmark uses for its many cases.

    Raises
    ------
    DiagnosisInputError
        Missing topics, too little usable data.
    """
    t_start = time.perf_counter()
    p = load_vehicle(vehicle) if isinstance(vehicle, str) else vehicle
    opts = MODELS[model] if isinstance(model, str) else model
    data = recording if isinstance(recording, FlightData) else load_flight(recording, p.geometry.rest_height_m)
    diag = Diagnoser(data, p, opts, settings)
    f = diag.run()
    f["vehicle"] = p.name
    f["recording"] = data.source
    f["usable_s"] = float(np.count_nonzero(data.valid) * data.dt)
    f["duration_s"] = float(data.t[-1])
    f["dropped_segments"] = [{"t0_s": round(a, 3), "t1_s": round(b, 3), "reason": r} for a, b, r in data.dropped]
    series: dict[str, Any] = {}
    if rollouts:
        fopts, extras, fin = diag.final
        recal = diag.recal_fit
        extra = extra_body_wrench(diag, fopts, extras, fin) if extras else None
        sh_before = short_horizon(diag, opts, recal)
        sh_after = short_horizon(diag, fopts, fin, extra, extras=extras)
        f["short_horizon_heldout"] = {
            "before": {c: sh_before.get(c) for c in ROLLOUT_CHANNELS},
            "after": {c: sh_after.get(c) for c in ROLLOUT_CHANNELS},
            "segments": sh_before.get("segments", 0), "horizon_s": 1.0, "units": UNITS,
        }
        f["location"]["short_horizon_segments"] = _hot_segments(sh_before)
        nominal_names, _ = model_parameters(recal)
        nominal_vals = np.array([float(getattr(getattr(p, n.split(".")[0]), n.split(".")[1])) for n in nominal_names])
        ol = {"base_nominal": open_loop(diag, opts, nominal_names, nominal_vals)[0],
              "base_recalibrated": open_loop(diag, opts, *model_parameters(recal))[0],
              "augmented": open_loop(diag, fopts, *model_parameters(fin), extra=extra, extras=extras)[0]}
        f["open_loop_rmse"] = {k: open_loop_rmse(diag, v) for k, v in ol.items()}
        series["open_loop"] = ol
        if paper_scan and "hover_aero.k_wl" in nominal_names:
            f["paper_open_loop_k_wl"] = open_loop_scan(diag, opts, recal)
            f["paper_whole_flight_k_wl"] = whole_flight_scan(diag, opts, recal)
    f["analysis_time_s"] = round(time.perf_counter() - t_start, 2)
    result = Diagnosis(f, diag, series)
    if out is not None:
        write_report(result, Path(out))
    return result


def _hot_segments(sh: dict) -> dict:
    out: dict[str, Any] = {}
    if not sh.get("segments"):
        return out
    t0 = np.array(sh["segment_t0_s"])
    for c, errs in sh["per_segment"].items():
        e = np.array(errs)
        thr = 2.0 * float(np.median(e))
        hot = t0[e > thr]
        out[c] = {"median_rmse": float(np.median(e)), "worst_segments_t0_s": [round(float(x), 2) for x in
                                                                             t0[np.argsort(-e)[:3]]],
                  "segments_above_2x_median": [round(float(x), 2) for x in hot]}
    return out


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def write_report(res: Diagnosis, out: Path) -> None:
    """``findings.json``, ``report.md`` and ``overlay.png`` / ``residual_location.png``."""
    out.mkdir(parents=True, exist_ok=True)
    f = res.findings
    (out / "findings.json").write_text(json.dumps(f, indent=1, default=_json_default))
    plots = _plots(res, out)
    lines = [f"# Model-mismatch diagnosis: {Path(f.get('recording', '')).name}", "",
             f"Vehicle **{f['vehicle']}**, model `{f['model']}`; {f['usable_s']:.1f} s usable of "
             f"{f['duration_s']:.1f} s; analysed in {f['analysis_time_s']} s.", "", f"**Verdict: {f['verdict']}**", ""]
    if f["plausibility"]["message"]:
        lines += [f"**Warning:** {f['plausibility']['message']}", ""]
    if f["dropped_segments"]:
        lines += ["## Dropped segments", "", "| from (s) | to (s) | reason |", "|---|---|---|"]
        lines += [f"| {d['t0_s']} | {d['t1_s']} | {d['reason']} |" for d in f["dropped_segments"][:30]]
        lines.append("")
    lines += ["## 1. Recalibration (existing parameters first)", "", "| parameter | nominal | fitted | sigma |",
              "|---|---|---|---|"]
    lines += [f"| {r['name']} | {_fmt(r['nominal'])} | {_fmt(r['value'])} | {_fmt(r['sigma'])} |"
              for r in f["recalibration"]]
    if "paper_open_loop_k_wl" in f and f["paper_open_loop_k_wl"]:
        s = f["paper_open_loop_k_wl"]
        lines += ["", f"The paper's way (Sec. 2.4.2): the k_wl with the lowest open-loop RMSE of vel_z on the "
                      f"base model is **{s['best_value']:.4g}** (nominal {s['nominal']:.4g}, "
                      f"ratio {s['best_value'] / s['nominal']:.2f}; 5 s windows from measured states)."]
    if f.get("paper_whole_flight_k_wl"):
        s = f["paper_whole_flight_k_wl"]
        lo, hi = s["plateau_ratio"]
        lines += ["", f"As the paper did it, one open loop of the whole flight ({s['t0_s']:.1f}-{s['t1_s']:.1f} s, "
                      f"ground contact {'on' if s['ground_contact'] else 'off'}): lowest vel_z RMSE "
                      f"{s['best_rmse']:.3g} m/s at k_wl = **{s['best_value']:.4g}** (ratio {s['best_ratio']:.2f}; "
                      f"ratios {lo:.2f}-{hi:.2f} within 1 % of it); the best simulation spends "
                      f"{100 * s['best_rest_fraction']:.0f} % of the flight on the floor (the recorded craft "
                      f"{100 * s['recorded_rest_fraction']:.0f} %; recorded vel_z rms {s['recorded_rms']:.3g} m/s). "
                      "A simulation that sinks to the floor has a bounded error, one that climbs away an unbounded one."]
    lines += ["", "## 2. Where the residual lives (recalibrated base model)", "",
              "| channel | affects | weighted rms | slow rms | time spans (s) | correlates with (eta^2) |",
              "|---|---|---|---|---|---|"]
    for ch, loc in f["location"].items():
        if ch == "short_horizon_segments":
            continue
        cw = ", ".join(f"{c['variable']} ({c['eta2']})" for c in loc["correlates_with"])
        lines.append(f"| {ch} | {loc['affects']} | {loc['rms_weighted']:.3g} | {loc['slow_rms_weighted']:.3g} | "
                     f"{loc['time_spans_s'][:4]} | {cw} |")
    if f["location"].get("short_horizon_segments"):
        lines += ["", "Short-horizon (1 s) prediction errors, worst segments (start time, s):", ""]
        for ch, v in f["location"]["short_horizon_segments"].items():
            lines.append(f"* {ch}: median {v['median_rmse']:.3g}, worst at {v['worst_segments_t0_s']}")
    lines += ["", "## 3. Candidates", "", "| candidate | status | delta BIC_eff | held-out gain | held-out t |",
              "|---|---|---|---|---|"]
    for t in f["tested"]:
        if t["status"] == "not tested":
            lines.append(f"| {t['candidate']} | not tested: {t['why']} | | | |")
        else:
            lines.append(f"| {t['candidate']} | {t['status']} | {t['delta_bic_eff']:.1f} | {t['heldout_gain']:.3f} |"
                         f" {t['heldout_t']:.2f} |")
    lines += ["", "## 4. Named (forward selection)", ""]
    if not f["named"]:
        lines.append("Nothing passes the held-out and information-criterion tests.")
    for e in f["named"]:
        lines += [f"* **{e['label']}** (`{e['candidate']}`): {e['formula']}. Signature: {e['signature']}. "
                  f"Held-out gain {e['heldout_gain']:.3f}, delta BIC_eff {e['delta_bic_eff']:.1f}."
                  + (f" *{e['ambiguity']}*." if "ambiguity" in e else "")]
    if f["imu"]["named"]:
        lines.append(f"* **IMU bias**: {', '.join(f['imu']['named'])} (against the mocap; see findings.json).")
    for u in f["unexplained"]:
        lines.append(f"* **Unexplained** residual in {u['channel']} ({u['affects']}), correlated with "
                     f"{u['variable']} (eta^2 = {u['eta2']}): no candidate of the library explains it.")
    for n in f["notes"]:
        lines.append(f"* Note: {n}")
    lines += ["", "## 5. Fitted model", "", "| parameter | value | sigma | nominal |", "|---|---|---|---|"]
    lines += [f"| {r['name']} | {_fmt(r['value'])} | {_fmt(r['sigma'])} | {_fmt(r['nominal'])} |"
              for r in f["final_parameters"]]
    if "short_horizon_heldout" in f:
        sh = f["short_horizon_heldout"]
        lines += ["", f"## 6. The fit improves: held-out RMSE ({sh['segments']} segments of {sh['horizon_s']} s from "
                      "measured states)", "", "| channel | unit | recalibrated base | augmented |", "|---|---|---|---|"]
        for c in ROLLOUT_CHANNELS:
            lines.append(f"| {c} | {UNITS[c]} | {_fmt(sh['before'][c])} | {_fmt(sh['after'][c])} |")
        lines += ["", "Open-loop replay of the recorded commands (5 s windows from measured states, whole flight), RMSE:", "",
                  "| model | " + " | ".join(ROLLOUT_CHANNELS) + " |", "|---" * (len(ROLLOUT_CHANNELS) + 1) + "|"]
        for k, v in f["open_loop_rmse"].items():
            lines.append(f"| {k} | " + " | ".join(f"{v[c]:.3g}" for c in ROLLOUT_CHANNELS) + " |")
    lines += [""] + [f"![{p.stem}]({p.name})" for p in plots]
    (out / "report.md").write_text("\n".join(lines) + "\n")


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.bool_):
        return bool(o)
    return str(o)


def _plots(res: Diagnosis, out: Path) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = res.diagnoser.data
    paths = []
    ol = res.series.get("open_loop")
    if ol:
        i0 = int(np.argmax(d.valid))
        t = d.t[i0:]
        fig, axs = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
        for ax, (lab, col, meas) in zip(axs, (("vel_z (m/s)", 5, d.velocity[i0:, 2]), ("pos_z (m)", 2, d.position[i0:, 2]),
                                             ("omega_z (rad/s)", 12, d.rates[i0:, 2]))):
            meas = np.where(d.valid[i0:], meas, np.nan)  # the filters' edges and dropped spans
            ax.plot(t, meas, "k", lw=1.2, label="recording")
            for k, style in (("base_nominal", "r:"), ("base_recalibrated", "r--"), ("augmented", "b-")):
                ax.plot(t, ol[k][:, col], style, lw=0.9, label=k.replace("_", " "))
            ax.set_ylabel(lab)
            if col == 2:
                ax.set_ylim(min(0, float(np.nanmin(meas))) - 0.1, float(np.nanmax(meas)) * 1.5 + 0.1)
            if col == 5:
                ax.set_ylim(float(np.nanmin(meas)) * 2 - 0.1, float(np.nanmax(meas)) * 2 + 0.1)
        axs[0].legend(loc="upper right", fontsize=8)
        axs[-1].set_xlabel("time (s)")
        fig.suptitle("Open-loop replay of the recorded commands (cf. Fig. 11)")
        fig.tight_layout()
        p = out / "overlay.png"
        fig.savefig(p, dpi=90)
        plt.close(fig)
        paths.append(p)
    fit = res.diagnoser.recal_fit
    fin = res.diagnoser.final[2]
    fig, axs = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    v = d.valid
    for ax, c, lab in ((axs[0], 2, "F_z world residual (weighted)"), (axs[1], 5, "tau_z body residual (weighted)")):
        ax.plot(d.t[v], fit.residual[v, c], ",", color="r", label="recalibrated base")
        ax.plot(d.t[v], fin.residual[v, c], ",", color="b", label="augmented")
        ax.set_ylabel(lab)
    axs[0].legend(loc="upper right", fontsize=8, markerscale=20)
    axs[1].set_xlabel("time (s)")
    fig.tight_layout()
    p = out / "residual_location.png"
    fig.savefig(p, dpi=90)
    plt.close(fig)
    paths.append(p)
    return paths
