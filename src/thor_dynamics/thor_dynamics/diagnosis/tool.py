"""The diagnosis end to end: recording in, findings (JSON), report (Markdown) and plots out.

Stages (each a module): :mod:`.flight` (a recording on a grid, whatever sensors it has),
:mod:`.predictors` (the model under test behind a small protocol), :mod:`.setup` and
:mod:`.estimation` (the equation-error problem, whitened, Cramér-Rao bounds),
:mod:`.library` (the candidates), :mod:`.selection` (evidence and verdict levels),
:mod:`.output_error` (the fit shown in rollouts), :mod:`.report` (the view of the result).
A flight is split into flight-mode segments (``/thor/mode`` when recorded, otherwise from
the collective and the spin rate) and each regime is analysed with its own calibration
parameters and the candidates that belong to it.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..model import BASE_HOVER_OPTIONS, ModelOptions
from ..monocopter import MonocopterDescription, load_description
from ..params import VehicleParams
from .flight import Flight, FlightSettings, load, mode_segments
from .library import LIBRARY, Candidate
from .predictors import predictor_for
from .selection import Selector, Settings
from .setup import Setup

#: Models the CLI knows by name (``--model``), for THOR vehicles.
MODELS: dict[str, ModelOptions] = {
    "base": BASE_HOVER_OPTIONS,
    "minimal": ModelOptions(disc_drag=False, ground_effect="off", blade_inflow=False, freestream_effect=False,
                            precession=False),
    "full": ModelOptions(),
}
#: Regimes analysed, in the order they are reported.
REGIMES = ("HOVER", "TRANSITION", "CRUISE")


@dataclass
class SegmentResult:
    regime: str
    mask: np.ndarray
    spans_s: list
    usable_s: float
    findings: dict
    selector: Selector | None = None


@dataclass
class Diagnosis:
    """The result: ``findings`` (JSON-ready), the flight, and each regime's selector."""

    findings: dict
    flight: Flight
    segments: list[SegmentResult] = field(default_factory=list)

    @property
    def verdict(self) -> str:
        return str(self.findings["verdict"])

    def named(self, regime: str | None = None) -> list[dict]:
        return [e for s in self.segments if regime in (None, s.regime) for e in s.findings.get("named", [])]

    def summary(self) -> str:
        from .report import summary_text

        return summary_text(self.findings)


def diagnose(recording: str | Path | Flight, vehicle: str | Path | VehicleParams | MonocopterDescription = "spartan",
             model: str | ModelOptions = "full", out: str | Path | None = None, settings: Settings = Settings(),
             flight_settings: FlightSettings = FlightSettings(), rollouts: bool = True,
             library: tuple[Candidate, ...] = LIBRARY, regimes: tuple[str, ...] = REGIMES) -> Diagnosis:
    """Diagnose a recording against a model.

    Parameters
    ----------
    recording : path or Flight
        rosbag2 folder / bare MCAP (simulated, or imported by ``thor-import``).
    vehicle : name, file, VehicleParams or MonocopterDescription
        ``spartan``, ``mini``, ``sam-short``, ... or a vehicle file.
    model : str or ModelOptions
        For THOR: ``full`` (default), ``base`` (the paper's base model), ``minimal``, or
        ModelOptions; other vehicles use their lumped model.
    out : path, optional
        Folder for ``findings.json``, ``report.md`` and the plots.
    rollouts : bool
        Also show the fit in 1 s rollouts from measured states (THOR vehicles).

    Raises
    ------
    DiagnosisInputError
        Unreadable recording, missing position or commands, too little usable flight.
    """
    t_start = time.perf_counter()
    v = load_description(vehicle)
    if isinstance(model, str):
        if model not in MODELS:
            raise ValueError(f"unknown model {model!r} (known: {', '.join(MODELS)})")
        opts = MODELS[model]
    else:
        opts = model
    flight = recording if isinstance(recording, Flight) else load(recording, v, flight_settings)
    pred = predictor_for(v, opts)
    segs = mode_segments(flight, v)
    results: list[SegmentResult] = []
    for regime in regimes:
        parts = [(a, b) for r, a, b in segs if r == regime]
        if not parts:
            continue
        mask = np.zeros(flight.n, dtype=bool)
        for a, b in parts:
            mask[a:b] = True
        spans = [[round(float(flight.t[a]), 2), round(float(flight.t[b - 1]), 2)] for a, b in parts]
        usable = float(np.count_nonzero(mask & flight.valid) * flight.dt)
        base = {"regime": regime, "spans_s": spans, "usable_s": round(usable, 2)}
        if usable < flight_settings.min_duration_s:
            results.append(SegmentResult(regime, mask, spans, usable, {
                **base, "analysed": False,
                "why": f"{usable:.1f} s usable, below the {flight_settings.min_duration_s:.0f} s the analysis needs"}))
            continue
        setup = Setup(flight, v, pred, regime, segment=mask)
        sel = Selector(setup, library, settings)
        f = sel.run()
        if sel.bias_beyond_spec:
            f, sel = _again_without_bias(flight, v, pred, regime, mask, library, settings, f, sel)
        results.append(SegmentResult(regime, mask, spans, usable, {**base, "analysed": True, **f}, sel))
    other = sorted({r for r, _a, _b in segs} - set(regimes))
    findings: dict[str, Any] = {
        "recording": flight.source, "vehicle": v.summary(), "model": pred.label,
        "provenance": _provenance(flight.provenance), "channels_present": flight.channels_present,
        "duration_s": round(float(flight.t[-1]), 2), "usable_s": round(flight.usable_s(), 2),
        "stamps": flight.stamps, "smoothing": flight.smoother.kind,
        "dropped_segments": _dropped(flight.dropped),
        "segments": [s.findings for s in results],
        "not_analysed_modes": other,
    }
    if rollouts and v.is_thor:
        for s in results:
            if s.selector is not None and s.regime == "HOVER":
                s.findings["short_horizon_heldout"] = _rollouts(s.selector, opts)
    findings["verdict"] = verdict(findings)
    findings["analysis_time_s"] = round(time.perf_counter() - t_start, 2)
    res = Diagnosis(findings, flight, results)
    if out is not None:
        from .report import write_report

        write_report(res, Path(out))
    return res


def _again_without_bias(flight: Flight, v: MonocopterDescription, pred: Any, regime: str, mask: np.ndarray,
                        library: tuple[Candidate, ...], settings: Settings, f: dict, sel: Selector) -> tuple[dict, Selector]:
    """A gyro bias beyond its spec, taken out of the gyro and the analysis run again.

    The model is linearised at the measured rates; with a faulty gyro (0.1 rad/s) they are
    far from the true ones and the fitted bias came out 1-3 % off, several of its standard
    errors (2 of 11 within 2 sigma on the tuning seeds). The second pass sees the corrected
    gyro; the bias reported is the sum of both passes."""
    import dataclasses

    from .setup import GYRO_BIAS

    fit = sel.final
    b = np.array([float(fit.params[fit.names.index(n)]) if n in fit.names else 0.0 for n in GYRO_BIAS])
    f2_flight = dataclasses.replace(flight, rates=flight.rates - b, imu_gyro=flight.imu_gyro - b)
    setup2 = Setup(f2_flight, v, pred, regime, segment=mask)
    sel2 = Selector(setup2, library, settings)
    sel2.bias_beyond_spec = True
    f2 = sel2.run()
    entry = next((e for e in f["named"] if e["candidate"] == "gyro_bias"), None)
    g2 = f2["imu"].get("gyro_bias_rad_s")
    if g2 is not None:
        total = np.array(g2["estimate"]) + b
        g2["estimate"] = total.tolist()
        spec = setup2.vehicle.sensors.gyro_bias_sigma_rad_s
        g2["axes_named"] = (np.abs(total) > settings.imu_bias_sigmas * spec).tolist()
        f2["imu"]["named"] = ["gyro_bias"] if any(g2["axes_named"]) else []
    for r in f2["final_parameters"]:
        if r["name"] in GYRO_BIAS:
            r["value"] += float(b[GYRO_BIAS.index(r["name"])])
    if entry is not None and not any(e["candidate"] == "gyro_bias" for e in f2["named"]):
        entry = dict(entry)
        entry["values"] = {n: float(g2["estimate"][i]) for i, n in enumerate(GYRO_BIAS)} if g2 else entry["values"]
        entry["se"] = {n: float(g2["se"][i]) for i, n in enumerate(GYRO_BIAS)} if g2 else entry["se"]
        f2["named"] = [entry] + f2["named"]
    f2["notes"] = list(f2["notes"]) + [f"the gyro was corrected by the first pass's bias "
                                       f"{[round(float(x) * 1e3, 2) for x in b]} mrad/s and the analysis run again"]
    return f2, sel2


def _provenance(p: dict | None) -> dict | None:
    if not p:
        return None
    keys = ("source_file", "source_format", "importer", "vehicle", "mapping_file", "channels", "resampling", "trimmed",
            "kept", "jitter", "gaps")
    return {k: p[k] for k in keys if k in p}


def _dropped(dropped: list) -> dict:
    by: dict[str, dict] = {}
    for a, b, r in dropped:
        e = by.setdefault(r, {"count": 0, "seconds": 0.0, "first_s": []})
        e["count"] += 1
        e["seconds"] = round(e["seconds"] + max(b - a, 0.0), 3)
        if len(e["first_s"]) < 5:
            e["first_s"].append([round(a, 2), round(b, 2)])
    return by


def verdict(f: dict) -> str:
    """One line per analysed regime: named, suspected, unexplained, or nothing beyond the noise."""
    lines = []
    analysed = [s for s in f["segments"] if s.get("analysed")]
    for s in f["segments"]:
        if not s.get("analysed"):
            continue
        parts = []
        for e in s["named"]:
            parts.append(e.get("ambiguity", e["label"]))
        if s["imu"]["named"] and not any(e["candidate"] == "gyro_bias" for e in s["named"]):
            parts.append("IMU gyro bias beyond its spec")
        text = ("missing: " + "; ".join(parts)) if parts else ""
        sus = [f"{e['label']} ({e['why_not_named']})" for e in s["suspected"]]
        une = []
        for u in s["unexplained"]:
            corr = [c["variable"] for c in u["correlates_with"]]
            if u.get("collinear"):
                lead = corr[0]
                rs = ", ".join(f"r = {list(c.values())[1]:+.2f}" for c in u["collinear"])
                what = f"ambiguous between {', '.join([lead] + [c['variable'] for c in u['collinear']])} ({rs})"
            elif corr:
                what = f"correlated with {corr[0]}"
            else:
                what = "with slow structure no measured variable explains"
            une.append(f"unexplained {u['channel']} residual {what}: no family in the library explains it")
        bits = [b for b in (text, ("suspected: " + "; ".join(sus)) if sus else "", "; ".join(une)) if b]
        line = "; ".join(bits) if bits else "nothing beyond the noise"
        far = s.get("plausibility", {}).get("far", [])
        if far:
            line += (" (recalibrated far from the vehicle's values: "
                     + ", ".join(f"{r['name']} {r['ratio']:.2f}x" for r in far)
                     + ": a wrong value in its description, or physics the recalibration absorbed)")
        if s.get("not_assessable"):
            line += f" (not assessed: {', '.join(s['not_assessable'])})"
        lines.append(f"{s['regime']}: {line}" if len(analysed) > 1 else line)
    if not analysed:
        return "not analysed: " + "; ".join(f"{s['regime']} {s.get('why', '')}" for s in f["segments"])
    return " | ".join(lines)


def _rollouts(sel: Selector, opts: ModelOptions) -> dict:
    """Held-out 1 s rollouts: the recalibrated model against the final one."""
    from .output_error import ModelView, applied_terms, bias_of, calibration_values, short_horizon

    st = sel.setup
    mask = st.mask & (sel.block % 2 == 1)
    recal, final = sel.recal, sel.final
    names = tuple(st.calib_names)
    before = ModelView(opts, names, calibration_values(st, recal), None, st.fine_command(),
                       bias_of(recal.names, recal.params))
    o2, command = applied_terms(st, sel.terms, opts)
    extra = np.zeros((st.n, 6))
    for t in sel.terms:
        c = t.cand
        applied = c.kind == "switch" or (c.kind == "actuator" and c.command_transform is not None)
        if not applied and c.columns is not None:  # a wrench term: the final fit's values
            _off, cols = c.columns(st, 0.0)
            idx = [final.names.index(n) for n in t.names]
            extra += np.einsum("nik,k->ni", cols, final.params[idx])
    after = ModelView(o2, names, calibration_values(st, final), extra if np.any(extra) else None, command,
                      bias_of(final.names, final.params))
    try:
        b = short_horizon(st, before, mask)
        a = short_horizon(st, after, mask)
    except (RuntimeError, ValueError, OSError) as exc:
        return {"segments": 0, "why": f"rollouts not run: {exc}"}
    from .output_error import CHANNELS, UNITS

    return {"segments": b.get("segments", 0), "horizon_s": 1.0, "units": UNITS,
            "before": {c: b.get(c) for c in CHANNELS}, "after": {c: a.get(c) for c in CHANNELS}}
