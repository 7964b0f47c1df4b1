"""The report: a view of a :class:`.tool.Diagnosis` (``findings.json``, ``report.md``, plots)."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.bool_):
        return bool(o)
    return str(o)


def summary_text(f: dict) -> str:
    """A few lines: the verdict, the named terms with their values, what was not assessed."""
    out = [f"verdict: {f['verdict']}"]
    for s in f["segments"]:
        if not s.get("analysed"):
            out.append(f"  {s['regime']}: not analysed ({s.get('why', '')})")
            continue
        for e in s["named"]:
            vals = ", ".join(f"{k.split('.', 1)[1]} = {v:.4g} +- {e['se'].get(k, float('nan')):.2g}"
                             for k, v in e["values"].items())
            nl = ", ".join(f"{k.split('.', 1)[1]} = {v:.4g}" for k, v in e["nonlinear"].items())
            out.append(f"  {s['regime']}: named {e['candidate']} ({'; '.join(x for x in (vals, nl) if x)}), "
                       f"LR {e['lr']:.1f} (bar {e['bar']:.1f})")
        for e in s["suspected"]:
            out.append(f"  {s['regime']}: suspected {e['candidate']}: {e['why_not_named']}")
    return "\n".join(out)


def write_report(res: Any, out: Path) -> None:
    """``findings.json``, ``report.md`` and the residual plot in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    f = res.findings
    (out / "findings.json").write_text(json.dumps(f, indent=1, default=_json_default))
    plots = _plots(res, out)
    lines = [f"# Model-mismatch diagnosis: {Path(f.get('recording', '')).name}", "",
             f"Vehicle {f['vehicle']}; model: {f['model']}; {f['usable_s']:.1f} s usable of {f['duration_s']:.1f} s; "
             f"smoothing {f['smoothing']}; analysed in {f['analysis_time_s']} s.", "", f"**Verdict: {f['verdict']}**", ""]
    prov = f.get("provenance")
    if prov:
        lines += ["## Source", "", f"Imported from `{prov.get('source_file', '?')}` ({prov.get('source_format', '?')}) by "
                  f"{prov.get('importer', '?')} with mapping `{prov.get('mapping_file', '?')}`.", ""]
    cp = f["channels_present"]
    lines += ["## What the recording has", "",
              f"position; attitude: {'yes' if cp['attitude'] else 'no'}; gyro axes: {', '.join(cp['gyro_axes']) or 'none'} "
              f"(rates from {cp['rates_from']}); commands: {', '.join(cp['command'])}; battery: "
              f"{'yes' if cp['battery'] else 'no'}; modes: {cp['mode'] or 'inferred'}.", ""]
    pos = f["stamps"].get("position", {})
    if pos:
        lines.append(f"Position stamps: median interval {1e3 * pos['median_interval_s']:.1f} ms, {pos['jitter_intervals']} "
                     f"jittery intervals kept, {pos['gaps']} gaps (> {1e3 * pos['gap_threshold_s']:.0f} ms) dropped.")
        lines.append("")
    if f["dropped_segments"]:
        lines += ["| dropped for | spans | seconds | first spans (s) |", "|---|---|---|---|"]
        for r, e in f["dropped_segments"].items():
            lines.append(f"| {r} | {e['count']} | {e['seconds']} | {e['first_s']} |")
        lines.append("")
    for s in f["segments"]:
        lines += [f"## {s['regime']} ({', '.join(f'{a}-{b} s' for a, b in s['spans_s'][:4])})", ""]
        if not s.get("analysed"):
            lines += [f"Not analysed: {s.get('why', '')}.", ""]
            continue
        lines.append(f"Model: {s['model']}. Channels assessed: {', '.join(s['channels_assessed'])}.")
        for c, why in s.get("not_assessable", {}).items():
            lines.append(f"* {c} not assessed: {why}.")
        lines += ["", "### Recalibration (existing parameters first)", "", "| parameter | nominal | fitted | std err |",
                  "|---|---|---|---|"]
        lines += [f"| {r['name']} | {_fmt(r['nominal'])} | {_fmt(r['value']) if r['fitted'] else 'kept'} | "
                  f"{_fmt(r['sigma'])} |" for r in s["recalibration"]]
        if s["plausibility"]["message"]:
            lines += ["", f"**Warning:** {s['plausibility']['message']}"]
        lines += ["", "### Candidates (first round)", "",
                  "| candidate | status | LR | naming bar | held-out gain | held-out t | blocks better | estimate |",
                  "|---|---|---|---|---|---|---|---|"]
        for t in s["tested"]:
            if "lr" not in t:
                lines.append(f"| {t['candidate']} | {t['status']}: {t['why']} | | | | | | |")
                continue
            est = ", ".join(f"{k.split('.', 1)[1]} = {v:.3g}" for k, v in {**t["values"], **t["nonlinear"]}.items())
            lines.append(f"| {t['candidate']} | {t['status']} | {t['lr']:.1f} | {t['bar']:.1f} | {t['heldout_gain']:+.4f} | "
                         f"{t['heldout_t']:.2f} | {t['blocks_better']} | {est} |")
        lines += ["", "### Verdict levels", ""]
        if not s["named"] and not s["suspected"] and not s["unexplained"]:
            lines.append("Nothing beyond the noise: no candidate passes, none is suspected, and the residual has no "
                         "structure beyond the noise model (slow functions of time, once-per-revolution harmonics).")
        for e in s["named"]:
            vals = ", ".join(f"{k.split('.', 1)[1]} = {v:.4g} +- {e['se'].get(k, float('nan')):.2g}"
                             for k, v in e["values"].items())
            lines.append(f"* **named: {e['label']}** (`{e['candidate']}`): {e['formula']}. {vals}. LR {e['lr']:.1f} against "
                         f"the bar {e['bar']:.1f}; held out {e['blocks_better']} blocks better, gain {e['heldout_gain']:+.4f}."
                         + (f" *{e['ambiguity']}*." if "ambiguity" in e else ""))
        for a in s.get("told_apart", []):
            lines.append(f"* told apart: `{a['winner']}` over `{a['rival']}` (LR {a['rival_lr']:.1f}, within the ambiguity "
                         f"margin): the rival adds nothing once `{a['winner']}` is in, `{a['winner']}` adds LR "
                         f"{a['winner_lr_on_top_of_rival']:.1f} on top of the rival, held out.")
        for e in s["suspected"]:
            lines.append(f"* suspected: {e['label']} (`{e['candidate']}`): not named because {e['why_not_named']}.")
        for u in s["unexplained"]:
            corr = ", ".join(f"{c['variable']}" + (f" (eta^2 {c['eta2']})" if c.get("eta2") is not None else "")
                             for c in u["correlates_with"]) or "no measured variable"
            lines.append(f"* unexplained residual in {u['channel']}: structure {', '.join(x['kind'] for x in u['structure'])}"
                         f", correlated with {corr}" + (f"; these move together: {u['collinear']}" if u.get("collinear")
                                                        else "") + "; no family in the library explains it.")
        if s["imu"].get("gyro_bias_rad_s"):
            g = s["imu"]["gyro_bias_rad_s"]
            lines.append(f"* gyro bias (fitted with the attitude kinematics): {[round(x * 1e3, 3) for x in g['estimate']]} "
                         f"mrad/s +- {[round(x * 1e3, 3) for x in g['se']]} (spec {g['spec_sigma'] * 1e3:.1f} mrad/s)")
        if s.get("fit"):
            lines += ["", "### The fit improves (held-out whitened chi^2, two-fold)", "",
                      "| channel | recalibrated | final | gain |", "|---|---|---|---|"]
            lines += [f"| {c} | {v['heldout_chi2_recalibrated']} | {v['heldout_chi2_final']} | {v['gain']:+.4f} |"
                      for c, v in s["fit"].items()]
        sh = s.get("short_horizon_heldout")
        if sh and sh.get("segments"):
            lines += ["", f"Held-out 1 s rollouts from measured states ({sh['segments']} segments), RMSE:", "",
                      "| channel | unit | recalibrated | final |", "|---|---|---|---|"]
            lines += [f"| {c} | {sh['units'][c]} | {_fmt(sh['before'][c])} | {_fmt(sh['after'][c])} |" for c in sh["before"]]
        if s["notes"]:
            lines += [""] + [f"Note: {n}" for n in s["notes"]]
        lines.append("")
    lines += [f"![{p.stem}]({p.name})" for p in plots]
    (out / "report.md").write_text("\n".join(lines) + "\n")


def _plots(res: Any, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .flight import CHANNELS, smooth

    paths = []
    for s in res.segments:
        sel = s.selector
        if sel is None:
            continue
        st = sel.setup
        pr, _fx = sel.problem([])
        pr_f, _ff = sel.problem(sel.terms)
        r0 = pr.target - np.einsum("nck,k->nc", pr.columns, sel.recal.params)
        r1 = pr_f.target - np.einsum("nck,k->nc", pr_f.columns, sel.final.params)
        k = max(3, int(round(1.0 / st.flight.dt)))
        chans = pr.channels
        fig, axs = plt.subplots(len(chans), 1, figsize=(9, 1.8 * len(chans) + 1), sharex=True, squeeze=False)
        t = st.flight.t
        m = st.mask
        for ax, c in zip(axs[:, 0], chans):
            for r, col, lab in ((r0, "r", "recalibrated"), (r1, "b", "final")):
                slow = smooth(np.where(m, r[:, c], 0.0)[:, None], np.ones(k) / k)[:, 0]
                ax.plot(t[m], slow[m], ",", color=col, label=lab)
            ax.set_ylabel(CHANNELS[c].replace("_", " "), fontsize=8)
        axs[0, 0].legend(loc="upper right", fontsize=7, markerscale=20)
        axs[-1, 0].set_xlabel("time (s)")
        fig.suptitle(f"{s.regime}: equation-error residual, 1 s running mean (N, N m)")
        fig.tight_layout()
        p = out / f"residual_{s.regime.lower()}.png"
        fig.savefig(p, dpi=80)
        plt.close(fig)
        paths.append(p)
    return paths
