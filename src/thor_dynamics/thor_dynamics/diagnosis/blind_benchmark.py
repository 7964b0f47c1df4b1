"""``thor-blind-benchmark``: concealed effects, drawn at their own detection limits, diagnosed blind.

What "concealed" means here, measurably:

* each effect flies the closed loop that would hide it: the position-hold hover
  (``hover_box``: flaps as the electronic swashplate) for horizontal and tilt effects, the
  omega_z steps near the ground (``lift_test``) for vertical and actuator effects, THOR-Mini's
  cruise orbit (``cruise_orbit``) for a wind in cruise;
* its flight never tilts past 0.1 rad nor leaves the 1.5 x 1.5 m box, and its visible
  imprint (mean position offset, attitude trim, throttle trim, omega_z error: the largest
  shift against the null flights, in units of their spread) is at most 5; cases beyond that
  are reported as not concealed and left out of the power figures;
* its magnitude is drawn in units of its own **detection limit on that flight**, log-uniform
  over 1-10x: the magnitude at which the likelihood ratio of the effect's true signature,
  evaluated on the null twin of the flight (same seed, same imperfections, no effect) and
  whitened by the diagnosis's own noise model, projected off the recalibration and nuisance
  columns, equals the naming bar (``alpha_name``) of its candidate, widened by the ratio of the
  candidate's block-jackknife to Cramer-Rao standard error on the null twin where that is above
  1 (the error the estimator itself reports). An efficient estimator names an effect at 1x
  about half the time and at 3x almost always;
* nulls are realistic: every flight, null twin included, has small imperfections within a
  manufacturing spec (CoM offset, thrust asymmetry, rotor-speed mismatch, k_wl and k_wd off
  by a few percent; for THOR-Mini also its wing section's profile drag and flap coefficients)
  and the simulated sensors' turn-on biases within spec.

Seeds are split: :data:`TUNING_SEEDS` (the thresholds of :class:`.selection.Settings` were
chosen on them) and :data:`HELDOUT_SEEDS` (frozen, run once at the end, never used to change
a threshold). Prints the per-family power summary; writes JSON and PNG power curves.
"""
from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import tempfile
import time
import zlib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np
from scipy.stats import chi2 as chi2_dist

from ..model import ModelOptions
from ..monocopter import from_thor
from ..params import VehicleParams, load_vehicle
from . import truth_effects as te
from .flight import DiagnosisInputError, load, rotations
from .library import by_name
from .selection import Selector, Settings
from .setup import Setup
from .tool import diagnose
from ..distributed import RunError, add_engine_arguments, engine_options, run_tasks

#: Seeds on which the decision rules were chosen.
TUNING_SEEDS = tuple(range(101, 113))
#: Frozen held-out seeds: run once at the end, reported beside the tuning figure; the figures
#: in docs/diagnosis.md are this estimator's on them. A set is spent once an estimator has been
#: run on it: 9001-9012 measured the estimator before the consider-parameter gyro bias, the
#: FGLS values and the smoothed hover velocity; 9101-9112 were run once on an estimator that
#: was not kept (its figures are in the commit that reverted it); 9201-9212 measured the
#: estimator before the encompassing test and the cruise law's measured start; 9301-9312 the
#: one before the cruise wind's own-wind columns, the recalibration note and the CoM-offset
#: family's ForceAtOffset truth; 9401-9412 the one before the cruise thrust asymmetry (its
#: cruise nulls named the lift-curve scale for their own thrust asymmetry); 9501-9512 the one
#: before output error decided between actuator candidates; 9601-9612 the one before the
#: hover's noise model left the revolution's sinusoids out (with the encompassing leader and
#: the measured horizontal velocity). A changed estimator needs a fresh set.
HELDOUT_SEEDS = tuple(range(9701, 9713))
SPENT_HELDOUT_SEEDS = (tuple(range(9001, 9013)) + tuple(range(9101, 9113)) + tuple(range(9201, 9213))
                       + tuple(range(9301, 9313)) + tuple(range(9401, 9413)) + tuple(range(9501, 9513))
                       + tuple(range(9601, 9613)))
DURATION_S = 20.0
#: Magnitudes in detection-limit units, log-uniform over this range.
MAGNITUDE_RANGE = (1.0, 10.0)
MAX_TILT_RAD = 0.1
BOX_M = 1.5
MAX_IMPRINT = 5.0


@dataclass(frozen=True)
class Family:
    """One kind of hidden effect: where it flies, how it is made, what names it."""

    name: str
    scenario: str
    accept: frozenset
    #: Candidates that share its signature in this scenario (naming it with them is "within an ambiguity").
    k: int
    make: Callable[..., dict]
    #: model under test (None: the full model)
    model: ModelOptions | None = None
    in_library: bool = True


def _unit(rng: np.random.Generator) -> np.ndarray:
    a = rng.uniform(0, 2 * math.pi)
    return np.array([math.cos(a), math.sin(a)])


def _mk_wind(p: VehicleParams, m: float, rng: np.random.Generator) -> dict:
    d = _unit(rng)
    c = 0.05
    speed = math.sqrt(max(m, 1e-12) / c)
    plug = te.SteadyWind((speed * d[0], speed * d[1]), c)
    f = plug.force_at_rest()
    return {"plugin": plug, "truth": {"constant_wind.f_x [N]": f[0], "constant_wind.f_y [N]": f[1]}}


def _mk_com(p: VehicleParams, m: float, rng: np.random.Generator) -> dict:
    # the model's own forces (wings, flaps, motors) acting at d from the CoM: the torque follows
    # the thrust through spin-rate steps and the ground effect, as a built craft's does (the
    # nulls' small CoM shift scales its lift as omega_z^2, a product of inertia's signature)
    d = _unit(rng) * m
    plug = te.ForceAtOffset(p, ModelOptions(), (float(d[0]), float(d[1])), every_s=0.004)
    return {"plugin": plug, "truth": {"com_offset.d_x [m]": d[0], "com_offset.d_y [m]": d[1]}}


def _sign(rng: np.random.Generator) -> float:
    return float(rng.choice([-1.0, 1.0]))


def _mk_asym(p: VehicleParams, m: float, rng: np.random.Generator) -> dict:
    e = m * _sign(rng)
    return {"plugin": te.MotorMismatch(p, e), "truth": {"thrust_asymmetry.eps [-]": e}}


def _mk_prec(p: VehicleParams, m: float, rng: np.random.Generator) -> dict:
    w = m * _sign(rng)
    return {"plugin": te.RotorSpeedMismatch(p, w), "truth": {"precession_mismatch.dOmega [rad/s]": w}}


def _mk_lag(p: VehicleParams, m: float, rng: np.random.Generator) -> dict:
    return {"plugin": te.LaggingMotors(p, m), "truth": {"motor_lag.tau_motor [s]": m}}


def _mk_offset(p: VehicleParams, m: float, rng: np.random.Generator) -> dict:
    s = m * _sign(rng)
    return {"edit": {"actuator_delay_s": s}, "truth": {"time_offset.delta [s]": -s}}


def _mk_fade(p: VehicleParams, m: float, rng: np.random.Generator) -> dict:
    # nominal (whole flight); run_seed scores against the analysed segment's span (drift_truth)
    return {"plugin": te.ThrustFade(p, m), "truth": {"thrust_drift.a [-]": -m * DURATION_S}}


def drift_truth(res: Any, rate_per_s: float) -> float:
    """The thrust-drift candidate's ``a`` that a fade of ``rate_per_s`` is on the analysed
    segment: the candidate's time is normalised by that segment's span (library
    ``_thrust_drift``), which is shorter than the flight (take-off and landing are cut), and
    gain x (1 - rate t) = gain x (1 - rate t_mean) - gain x rate x span x s there: the
    constant goes to the recalibrated thrust, the drift column (thrust x s) takes
    a = -rate x span. (Scored against the flight's length, the estimates were 5-10 % "off"
    by the ratio of the two spans alone.)"""
    seg = next(s for s in res.segments if s.selector is not None)
    st = seg.selector.setup
    tm = st.flight.t[st.mask]
    return -rate_per_s * float(tm.max() - tm.min())


def _mk_inflow(p: VehicleParams, m: float, rng: np.random.Generator) -> dict:
    off = replace(ModelOptions(), blade_inflow=False)
    return {"plugin": te.ScaledSwitch(p, off, ModelOptions(), m), "truth": {"climb_inflow.s [-]": m}, "options": off}


def _mk_gyro(p: VehicleParams, m: float, rng: np.random.Generator) -> dict:
    b = np.zeros(3)
    b[int(rng.integers(0, 2))] = m * _sign(rng)
    return {"edit": {"gyro_bias": tuple(b)}, "truth": {"gyro_bias": b.tolist()}}


def _mk_flap_sat(p: VehicleParams, m: float, rng: np.random.Generator) -> dict:
    return {"plugin": te.FlapSaturation(p, m), "truth": {}}


def _mk_cruise_wind(p: VehicleParams, m: float, rng: np.random.Generator) -> dict:
    d = _unit(rng) * m
    return {"plugin": te.ModelWind(p, ModelOptions(), (d[0], d[1], 0.0)),
            "truth": {"cruise_wind.w_x [m/s]": d[0], "cruise_wind.w_y [m/s]": d[1]}}


def _mk_cruise_lift_curve(p: VehicleParams, m: float, rng: np.random.Generator) -> dict:
    # the identifiable sub-form: the lift-curve scale (the stall shift is fixed in cruise, library.py)
    k = m * _sign(rng)
    return {"plugin": te.CruiseSectionMismatch(p, k, 0.0), "truth": {"cruise_lift_curve.k_L [-]": k}}


def _mk_rev_torque(p: VehicleParams, m: float, rng: np.random.Generator) -> dict:
    d = _unit(rng) * m
    return {"plugin": te.WorldFixedTorque((d[0], d[1])), "truth": {}}


BODY_TORQUE = frozenset({"com_offset", "products_of_inertia", "precession_mismatch"})
FAMILIES: dict[str, Family] = {f.name: f for f in (
    Family("constant_wind", "hover_box", frozenset({"constant_wind"}), 2, _mk_wind),
    Family("com_offset", "hover_box", frozenset({"com_offset"}), 2, _mk_com),
    Family("thrust_asymmetry", "hover_box", frozenset({"thrust_asymmetry"}), 1, _mk_asym),
    Family("precession_mismatch", "hover_box", frozenset({"precession_mismatch"}), 1, _mk_prec),
    Family("gyro_bias", "hover_box", frozenset({"gyro_bias"}), 1, _mk_gyro),
    Family("motor_lag", "lift_test", frozenset({"motor_lag"}), 2, _mk_lag),
    Family("time_offset", "lift_test", frozenset({"time_offset"}), 2, _mk_offset),
    Family("thrust_drift", "lift_test", frozenset({"thrust_drift"}), 1, _mk_fade),
    Family("climb_inflow", "lift_test", frozenset({"climb_inflow"}), 1, _mk_inflow,
           model=replace(ModelOptions(), blade_inflow=False)),
    Family("cruise_wind", "cruise_orbit", frozenset({"cruise_wind"}), 2, _mk_cruise_wind),
    Family("flap_saturation", "hover_box", frozenset(), 1, _mk_flap_sat, in_library=False),
    Family("once_per_rev_torque", "hover_box", frozenset(), 2, _mk_rev_torque, in_library=False),
    Family("cruise_lift_curve", "cruise_orbit", frozenset({"cruise_lift_curve"}), 1, _mk_cruise_lift_curve),
)}
#: Names that count as "within an ambiguity" of a family (they share its signature here).
SHARED = {"com_offset": BODY_TORQUE, "precession_mismatch": BODY_TORQUE}


# ----------------------------------------------------------------------------- imperfections

def imperfections(p: VehicleParams, rng: np.random.Generator) -> tuple[VehicleParams, list[Any], dict]:
    """Small asymmetries within a manufacturing spec (below the detection limits measured
    on the tuning seeds, docs/diagnosis.md), a few percent of calibration error, and a mocap
    rigid body misaligned with the IMU by ~2 mrad (a realistic attitude-trim spread)."""
    d = np.array([rng.normal(0, 5e-5), rng.normal(0, 5e-6)])
    eps = float(rng.normal(0, 5e-4))
    if p.actuators.has_collective_servo:
        # in cruise the motors are the propulsion and a thrust asymmetry is far easier to see
        # than in a hover (THOR-Mini, held-out seed 9410: eps = -3.9e-4 named at LR 102, a perfect
        # airframe LR 1.0; tuning seeds 105 and 108 named it at 1.0e-4, 110 not at 6.2e-5): the
        # spec is scaled to stay below that detection limit (same draws)
        eps *= 0.02
    dw = float(rng.normal(0, 0.1))
    mis = [float(rng.normal(0, 2e-3)), float(rng.normal(0, 2e-3)), 0.0]
    h = p.hover_aero
    kwl, kwd = float(rng.uniform(0.97, 1.03)), float(rng.uniform(0.97, 1.03))
    truth_p = replace(p, hover_aero=replace(h, k_wl=h.k_wl * kwl, k_wd=h.k_wd * kwd))
    plugs = [te.CentreOfMassShift((d[0], d[1]), p.rigid_body.mass_kg * p.environment.gravity_m_s2,
                                  p.control.omega_z_target_rad_s),
             te.MotorMismatch(p, eps), te.RotorSpeedMismatch(p, dw)]
    return truth_p, plugs, {"com_offset_m": d.tolist(), "thrust_asymmetry": eps, "rotor_speed_mismatch_rad_s": dw,
                            "k_wl_factor": kwl, "k_wd_factor": kwd, "mocap_misalignment_rad": mis}


def section_imperfections(p: VehicleParams, rng: np.random.Generator) -> tuple[VehicleParams, dict]:
    """A transforming vehicle's wing section data a few percent off (profile drag, flap lift and
    pitching moment: what a built wing differs by from its table, and what the cruise
    recalibration fits). Without them the cruise orbit's null flights are all but identical
    (throttle trim spread 2e-5, height 1 mm: sensor noise averaged over 20 s), so every cruise
    effect's trim shift counted as visible, however far below what a fleet of real airframes
    spreads by. Drawn from their own generator, so the hover vehicle's draws are unchanged."""
    s = p.section
    f = {k: float(rng.uniform(0.97, 1.03)) for k in ("cd0", "cl_delta", "cm_delta")}
    out = replace(p, section=replace(s, cd0=s.cd0 * f["cd0"], cl_delta=s.cl_delta * f["cl_delta"],
                                     cm_delta=s.cm_delta * f["cm_delta"]))
    return out, {f"section_{k}_factor": v for k, v in f.items()}


# ----------------------------------------------------------------------------- detection limits

class _State:
    """The state a plug-in sees (thor_dynamics.extra_physics), filled per sample."""

    __slots__ = ("position", "velocity", "quaternion", "angular_velocity", "height", "wing_angles")

    position: np.ndarray
    velocity: np.ndarray
    quaternion: np.ndarray
    angular_velocity: np.ndarray
    height: float
    wing_angles: np.ndarray


def signature(setup: Setup, plugin: Any, names: tuple[str, ...]) -> np.ndarray:
    """The body wrench (N, 6) a plug-in adds along the measured flight (its signature)."""
    f = setup.flight
    out = np.zeros((f.n, 6))
    st = _State()
    q = f.quaternion
    assert q is not None
    for i in range(f.n):
        st.position = f.position[i]
        st.velocity = f.velocity[i]
        st.quaternion = q[i]
        st.angular_velocity = np.nan_to_num(f.rates[i])
        st.height = float(f.position[i, 2])
        st.wing_angles = setup.x[i, 13:15]
        cmd = {n: float(setup.u[i, j]) for j, n in enumerate(names)}
        a, b = plugin(f.t[i], st, cmd)
        out[i, 0:3] = a
        out[i, 3:6] = b
    return out


def _detection_limit(sel: Selector, fam: Family, p: VehicleParams, ref: float, seed: int, settings: Settings) -> float:
    from thor_msgs_py.names import ACTUATOR_NAMES

    rs = sel.round_state([])
    bar = float(chi2_dist.isf(settings.alpha_name, fam.k))
    if fam.name == "gyro_bias":
        se = sel.recal.bse[[sel.recal.names.index(n) for n in ("nuisance.gyro_bias_x", "nuisance.gyro_bias_y")]]
        spec = sel.setup.vehicle.sensors.gyro_bias_sigma_rad_s
        return float(max(settings.imu_bias_sigmas * spec, 4.0 * float(np.max(se))))
    dt = sel.setup.flight.dt
    if fam.name == "time_offset":
        # lags and delays shorter than one grid interval are not resolved (selection.Selector._profile)
        op = rs.basis.perp(sel._actuator_column(rs, by_name("time_offset"), ref))[:, 0]
        return max(ref * math.sqrt(bar / max(float(op @ op), 1e-300)) * _inflation(sel, rs, fam), dt)
    made = fam.make(p, ref, np.random.default_rng(seed))
    plug = made["plugin"]
    sig = signature(sel.setup, plug, ACTUATOR_NAMES)
    cw = sel.whitened_columns(rs, sel.setup.observe(sig)[:, :, None])
    cp = rs.basis.perp(cw)[:, 0]
    lr1 = float(cp @ cp)
    dl = ref * math.sqrt(bar / max(lr1, 1e-300)) * _inflation(sel, rs, fam)
    return max(dl, dt) if fam.name == "motor_lag" else dl


def _inflation(sel: Selector, rs: Any, fam: Family) -> float:
    """How much the block jackknife widens the matching candidate's standard errors on the null
    twin (>= 1): the detection limit is the magnitude at the naming bar under the error the
    estimator itself reports, not under the noise model alone."""
    if not fam.accept or fam.name in ("gyro_bias",):
        return 1.0
    cand = by_name(next(iter(fam.accept)))
    if cand.kind == "actuator":
        assert cand.nonlinear is not None
        cw = sel._actuator_column(rs, cand, REFERENCE[fam.name])
    else:
        _off, cols = sel.candidate_columns(cand, None)
        k = min(cols.shape[2], fam.k)
        cw = sel.whitened_columns(rs, cols[:, :, :k])
    _lr, beta, cov = rs.basis.test(cw)
    _w, cj = sel.robust(rs, cw, beta, cov)
    d0, d1 = np.diag(cov), np.diag(cj)
    return float(math.sqrt(max(1.0, float(np.max(d1 / np.maximum(d0, 1e-300))))))


#: Reference magnitude of each family for the signature (the signature is linear in it to first order).
REFERENCE = {"constant_wind": 0.005, "com_offset": 5e-4, "thrust_asymmetry": 0.005, "precession_mismatch": 2.0,
             "gyro_bias": 0.01, "motor_lag": 0.02, "time_offset": 0.02, "thrust_drift": 0.002, "climb_inflow": 0.3,
             "flap_saturation": 5.0, "once_per_rev_torque": 0.002, "cruise_wind": 0.3,
             "cruise_lift_curve": 0.01}
#: The vehicle each scenario flies (THOR-Mini alone transforms).
VEHICLE_OF = {"hover_box": "spartan", "lift_test": "spartan", "cruise_orbit": "mini"}


# ----------------------------------------------------------------------------- one flight

def _fly(p: VehicleParams, scenario: str, seed: int, out: Path, plugs: list[Any], options: ModelOptions,
         edit: dict | None, duration_s: float) -> tuple[Path, str | None]:
    from ..scenarios import run_scenario

    summ = run_scenario(p, scenario, seed, out, duration_s=duration_s, options=options,
                        extra_physics=(("truth", te.Sum(plugs)),) if plugs else ())
    if summ.error:
        return out, summ.error
    if edit:
        out2 = out.parent / (out.name + "_edited")
        te.rewrite_recording(out, out2, **edit)
        shutil.rmtree(out, ignore_errors=True)
        return out2, None
    return out, None


def imprint_metrics(rec: Path, p: VehicleParams) -> dict:
    """What a look at the flight shows: mean position offset, attitude trim, throttle trim,
    omega_z error, and the limits (max tilt, box)."""
    f = load(rec, from_thor(p))
    m = f.valid
    r = rotations(f.quaternion)[m] if f.quaternion is not None else np.zeros((1, 3, 3))
    z = r[:, :, 2]
    tilt = np.arccos(np.clip(z[:, 2], -1, 1))
    return {"pos_x": float(np.mean(f.position[m, 0])), "pos_y": float(np.mean(f.position[m, 1])),
            "height": float(np.mean(f.position[m, 2])),
            "tilt_x": float(np.mean(z[:, 0])), "tilt_y": float(np.mean(z[:, 1])),
            "throttle": float(np.mean(f.command[m, 0:2])),
            "omega_z": float(np.mean(f.rates[m, 2])), "max_tilt": float(np.max(tilt)) if tilt.size else 0.0,
            "box": float(max(np.ptp(f.position[m, 0]), np.ptp(f.position[m, 1])))}


IMPRINT_KEYS = ("pos_x", "pos_y", "height", "tilt_x", "tilt_y", "throttle", "omega_z")


def recalibrated(res: Any) -> dict[str, float]:
    """The analysed segment's recalibrated model parameters (fitted ones, no nuisances): what
    the recalibration absorbed of an effect shows against the null twin's."""
    seg = next((s for s in res.findings["segments"] if s.get("analysed")), None)
    if seg is None:
        return {}
    return {r["name"]: float(r["value"]) for r in seg["recalibration"]
            if r.get("fitted") and not r["name"].startswith("nuisance.")}


def score(res: Any, fam: Family, truth: dict) -> dict:
    """Named / outright / within an ambiguity / suspected / located, parameter error, calibration."""
    seg = next((s for s in res.findings["segments"] if s.get("analysed")), None)
    if seg is None:
        return {"named": False, "outright": False, "error": "not analysed"}
    named_groups = [(e["candidate"], set([e["candidate"]] + e.get("ambiguous_with", []))) for e in seg["named"]]
    all_named = set().union(*[g for _c, g in named_groups]) if named_groups else set()
    if seg["imu"]["named"] and "gyro_bias" not in all_named:
        all_named.add("gyro_bias")
        named_groups.append(("gyro_bias", {"gyro_bias"}))
    hit = bool(fam.accept & all_named)
    outright = any(c in fam.accept and len(g) == 1 for c, g in named_groups)
    shared = SHARED.get(fam.name, frozenset()) | fam.accept
    wrong = sorted(c for c, g in named_groups if not (g & shared))
    suspected = [e["candidate"] for e in seg["suspected"]]
    located = [u["channel"] for u in seg["unexplained"]]
    perr = None
    calibrated = None
    values = {r["name"]: (r["value"], r["sigma"]) for r in seg["final_parameters"]}
    if hit and truth:
        if fam.name == "gyro_bias":
            g = seg["imu"]["gyro_bias_rad_s"]
            tv = np.array(truth["gyro_bias"])
            ev = np.array(g["estimate"]) - truth.get("own_bias", np.zeros(3))
            j = int(np.argmax(np.abs(tv)))
            perr = float(abs(ev[j] - tv[j]) / abs(tv[j]))
            calibrated = bool(abs(ev[j] - tv[j]) <= 2 * g["se"][j] + 1e-12)
        else:
            keys = [k for k in truth if k in values]
            if len(keys) == len(truth):
                tv = np.array([truth[k] for k in keys])
                ev = np.array([values[k][0] for k in keys])
                sv = np.array([values[k][1] if values[k][1] is not None else np.nan for k in keys])
                perr = float(np.linalg.norm(ev - tv) / np.linalg.norm(tv))
                calibrated = bool(np.all(np.abs(ev - tv) <= 2 * sv)) if np.all(np.isfinite(sv)) else None
    return {"named": hit, "outright": outright, "wrong_names": wrong, "suspected": suspected, "located": located,
            "param_error": perr, "calibrated": calibrated, "verdict": res.findings["verdict"]}


def run_seed(seed: int, scenario: str, families: tuple[str, ...], workdir: str, duration_s: float = DURATION_S,
             settings: Settings = Settings()) -> list[dict]:
    """One seed of one scenario: its null twin (a null case, and the detection limits), then
    one case per family at a magnitude drawn in detection-limit units. Picklable, for engines."""
    p0 = load_vehicle(VEHICLE_OF[scenario])
    rng = np.random.default_rng(seed)
    truth_p, base_plugs, imperf = imperfections(p0, rng)
    if p0.actuators.has_collective_servo:
        truth_p, sec = section_imperfections(truth_p, np.random.default_rng([seed, 0x5EC]))
        imperf.update(sec)
    wd = Path(workdir)
    out: list[dict] = []
    # the null twin
    t0 = time.perf_counter()
    base_edit = {"mocap_misalignment": tuple(imperf["mocap_misalignment_rad"])}
    null_rec, err = _fly(truth_p, scenario, seed, wd / f"s{seed}_{scenario}_null", base_plugs, ModelOptions(), base_edit,
                         duration_s)
    if err:
        return [{"seed": seed, "scenario": scenario, "family": None, "error": err}]
    res = diagnose(null_rec, p0, "full", settings=settings, rollouts=False)
    seg = next(s for s in res.segments if s.selector is not None)
    null_named = sorted({e["candidate"] for e in seg.findings["named"]} | set(seg.findings["imu"]["named"]))
    out.append({"seed": seed, "scenario": scenario, "family": None, "style": "null", "imperfections": imperf,
                "named_any": null_named, "suspected": [e["candidate"] for e in seg.findings["suspected"]],
                "located": [u["channel"] for u in seg.findings["unexplained"]], "verdict": res.verdict,
                "imprint": imprint_metrics(null_rec, truth_p), "recalibration": recalibrated(res),
                "time_s": round(time.perf_counter() - t0, 2)})
    for name in families:
        fam = FAMILIES[name]
        t1 = time.perf_counter()
        sel = seg.selector
        if fam.model is not None:
            r2 = diagnose(null_rec, p0, fam.model, settings=settings, rollouts=False)
            sel = next(s for s in r2.segments if s.selector is not None).selector
        assert sel is not None
        dl = _detection_limit(sel, fam, p0, REFERENCE[name], seed, settings)
        lo, hi = MAGNITUDE_RANGE
        units = float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
        made = fam.make(p0, units * dl, np.random.default_rng(seed * 1000 + zlib.crc32(name.encode()) % 997))
        plugs = list(base_plugs) + ([made["plugin"]] if "plugin" in made else [])
        opts = made.get("options", ModelOptions())
        rec, err = _fly(truth_p, scenario, seed, wd / f"s{seed}_{scenario}_{name}", plugs, opts,
                        {**base_edit, **made.get("edit", {})}, duration_s)
        case = {"seed": seed, "scenario": scenario, "family": name, "style": "effect", "dl": dl, "dl_units": units,
                "magnitude": units * dl, "imperfections": imperf}
        if err:
            case["error"] = err
            out.append(case)
            continue
        model = fam.model if fam.model is not None else "full"
        try:
            r = diagnose(rec, p0, model, settings=settings, rollouts=False)
        except DiagnosisInputError as exc:
            # an effect that grounds the craft (or leaves too little flight) is not concealed:
            # the case is an error of its own, the seed's other cases stand
            case["error"] = f"DiagnosisInputError: {exc}"
            out.append(case)
            shutil.rmtree(rec, ignore_errors=True)
            continue
        truth = dict(made["truth"])
        if name == "thrust_drift":
            truth = {"thrust_drift.a [-]": drift_truth(r, units * dl)}
        if name == "gyro_bias":
            from ..sensors import SensorSuite

            truth["own_bias"] = SensorSuite(truth_p, np.random.default_rng(seed)).gyro_bias
        case.update(score(r, fam, truth))
        case["recalibration"] = recalibrated(r)
        case["imprint"] = imprint_metrics(rec, truth_p)
        case["null_height"] = out[0]["imprint"]["height"]
        case["time_s"] = round(time.perf_counter() - t1, 2)
        out.append(case)
        shutil.rmtree(rec, ignore_errors=True)
    shutil.rmtree(null_rec, ignore_errors=True)
    return out


# ----------------------------------------------------------------------------- summary

def looks_normal(r: dict) -> bool:
    """A hover that never tilts past 0.1 rad nor leaves the 1.5 m box; a cruise whose mean
    height stays within 1 m of its null twin's (it flies a 25 m orbit, tilted by design)."""
    if r["scenario"] == "cruise_orbit":
        return abs(r["imprint"]["height"] - r.get("null_height", r["imprint"]["height"])) < 1.0
    return bool(r["imprint"]["max_tilt"] < MAX_TILT_RAD and r["imprint"]["box"] < BOX_M)


def concealment(results: list[dict]) -> None:
    """Imprint of every effect case against the null flights of its scenario (in place)."""
    for sc in {r["scenario"] for r in results}:
        nulls = [r["imprint"] for r in results if r["scenario"] == sc and r.get("style") == "null" and "imprint" in r]
        if len(nulls) < 3:
            continue
        mu = {k: float(np.mean([n[k] for n in nulls])) for k in IMPRINT_KEYS}
        sd = {k: float(np.std([n[k] for n in nulls], ddof=1)) or 1e-12 for k in IMPRINT_KEYS}
        for r in results:
            if r["scenario"] != sc or "imprint" not in r:
                continue
            ratios = {k: abs(r["imprint"][k] - mu[k]) / sd[k] for k in IMPRINT_KEYS}
            r["imprint_ratio"] = round(max(ratios.values()), 2)
            r["imprint_worst"] = max(ratios, key=ratios.get)  # type: ignore[arg-type]
            r["concealed"] = bool(r["imprint_ratio"] <= MAX_IMPRINT and looks_normal(r))


BINS = ((1.0, 2.0), (2.0, 3.0), (3.0, 5.0), (5.0, 10.0))


def summarise(results: list[dict]) -> dict:
    concealment(results)
    eff = [r for r in results if r.get("style") == "effect" and "error" not in r and "named" in r]
    nulls = [r for r in results if r.get("style") == "null" and "error" not in r]
    out: dict[str, Any] = {"families": {}, "null_cases": len(nulls),
                           "false_naming_nulls": sum(1 for r in nulls if r["named_any"]),
                           "false_null_cases": [(r["seed"], r["scenario"], r["named_any"]) for r in nulls if r["named_any"]],
                           "not_concealed": sum(1 for r in eff if not r.get("concealed", True)),
                           "errors": [(r["seed"], r.get("family"), r["error"]) for r in results if "error" in r]}
    use = [r for r in eff if r.get("concealed", True)]
    out["effect_cases"] = len(use)
    out["wrong_extra_names"] = sum(1 for r in use if r["wrong_names"])
    for name, fam in FAMILIES.items():
        rs = [r for r in use if r["family"] == name]
        if not rs:
            continue
        row: dict[str, Any] = {"cases": len(rs), "in_library": fam.in_library, "bins": {}}
        for lo, hi in BINS:
            b = [r for r in rs if lo <= r["dl_units"] < hi]
            row["bins"][f"{lo:g}-{hi:g}"] = {"n": len(b), "named": sum(r["named"] for r in b),
                                             "outright": sum(r["outright"] for r in b),
                                             "located": sum(bool(r["located"]) or bool(r["suspected"]) for r in b)}
        above = [r for r in rs if r["dl_units"] >= 3.0]
        row["above_3x"] = {"n": len(above), "named": sum(r["named"] for r in above),
                           "outright": sum(r["outright"] for r in above),
                           "wrong_names": sum(1 for r in above if r["wrong_names"]),
                           "located_or_suspected": sum(bool(r["located"]) or bool(r["suspected"]) for r in above)}
        # the value of an effect named within an ambiguity is one of several explanations the
        # flight allows (a roll gyro bias of 68 mrad/s taken by a product of inertia): only
        # outright names are scored for their value
        pe = [r["param_error"] for r in rs if r.get("param_error") is not None and r["outright"]]
        row["median_param_error"] = float(np.median(pe)) if pe else None
        cal = [r["calibrated"] for r in rs if r.get("calibrated") is not None and r["outright"]]
        row["calibrated"] = f"{sum(cal)} of {len(cal)}" if cal else None
        out["families"][name] = row
    lib_above = [r for r in use if FAMILIES[r["family"]].in_library and r["dl_units"] >= 3.0]
    out["above_3x_named"] = (sum(r["named"] for r in lib_above), len(lib_above))
    out["above_3x_outright"] = (sum(r["outright"] for r in lib_above), len(lib_above))
    sep = [r for r in lib_above if r["family"] not in SHARED]
    out["above_3x_outright_separable"] = (sum(r["outright"] for r in sep), len(sep))
    # every flight that looks normal (tilt and box), concealed by the imprint rule or not
    normal = [r for r in eff if looks_normal(r)]
    nab = [r for r in normal if FAMILIES[r["family"]].in_library and r["dl_units"] >= 3.0]
    out["normal_flights"] = len(normal)
    out["normal_above_3x_named"] = (sum(r["named"] for r in nab), len(nab))
    out["normal_above_3x_outright"] = (sum(r["outright"] for r in nab), len(nab))
    out["normal_by_family"] = {n: (sum(r["named"] for r in nab if r["family"] == n),
                                   sum(r["outright"] for r in nab if r["family"] == n),
                                   sum(1 for r in nab if r["family"] == n)) for n in FAMILIES}
    pe = [r["param_error"] for r in use if r.get("param_error") is not None and r["outright"]]
    out["median_param_error"] = float(np.median(pe)) if pe else None
    cal = [r["calibrated"] for r in use if r.get("calibrated") is not None and r["outright"]]
    out["calibrated"] = (sum(cal), len(cal))
    return out


def plot(results: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [n for n in FAMILIES if any(r.get("family") == n and "named" in r for r in results)]
    if not names:
        return
    cols = 3
    rows = int(math.ceil(len(names) / cols))
    fig, axs = plt.subplots(rows, cols, figsize=(4 * cols, 2.8 * rows), squeeze=False)
    for ax, n in zip(axs.ravel(), names):
        rs = [r for r in results if r.get("family") == n and "named" in r and r.get("concealed", True)]
        x = np.array([r["dl_units"] for r in rs])
        for key, mk, lab in (("named", "o", "named"), ("outright", "s", "outright")):
            y = np.array([1.0 if r[key] else 0.0 for r in rs])
            ax.plot(x, y + (0.03 if key == "outright" else 0.0), mk, ms=4, alpha=0.6, label=lab)
            xs, ys = [], []
            for lo, hi in BINS:
                m = (x >= lo) & (x < hi)
                if np.any(m):
                    xs.append(math.sqrt(lo * hi))
                    ys.append(float(np.mean(y[m])))
            ax.plot(xs, ys, "-", lw=1.5)
        ax.set_xscale("log")
        ax.set_ylim(-0.1, 1.15)
        ax.set_title(n + ("" if FAMILIES[n].in_library else " (not in library)"), fontsize=9)
        ax.set_xlabel("magnitude / detection limit", fontsize=8)
    axs.ravel()[0].legend(fontsize=7)
    for ax in axs.ravel()[len(names):]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def cases(seeds: tuple[int, ...], families: tuple[str, ...]) -> list[tuple[int, str, tuple[str, ...]]]:
    """The tasks: (seed, scenario, families flown on it)."""
    by_sc: dict[str, list[str]] = {}
    for n in families:
        by_sc.setdefault(FAMILIES[n].scenario, []).append(n)
    return [(s, sc, tuple(fs)) for s in seeds for sc, fs in sorted(by_sc.items())]


def seed_task(task: dict) -> list[dict]:
    """One task of the engine (:func:`thor_dynamics.distributed.run_tasks`): a seed of a scenario."""
    with tempfile.TemporaryDirectory(prefix="thor_blind_") as tmp:
        try:
            return run_seed(int(task["seed"]), str(task["scenario"]), tuple(task["families"]), tmp,
                            float(task["duration_s"]))
        except Exception as exc:  # noqa: BLE001 - one failed seed is reported, the rest run
            return [{"seed": task["seed"], "scenario": task["scenario"], "family": None,
                     "error": f"{type(exc).__name__}: {exc}"}]


def _line(r: dict) -> str:
    tag = r.get("error") or (f"null named={r['named_any'] or '-'}" if r.get("style") == "null" else
                             f"{r['dl_units']:.2f}x DL named={r['named']} outright={r['outright']} "
                             f"perr={r['param_error'] if r['param_error'] is None else round(r['param_error'], 3)}"
                             f" wrong={r['wrong_names'] or '-'}")
    return f"seed {r['seed']:>5} {r['scenario']:>10} {str(r.get('family') or 'null'):>20}  {tag}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="thor-blind-benchmark", description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="tuning", help="tuning (default), heldout, or a comma list / a-b range of seeds")
    ap.add_argument("--families", default="all", help=f"comma list of {', '.join(FAMILIES)} (default all)")
    ap.add_argument("--duration", type=float, default=DURATION_S, help="seconds per flight (default 20)")
    ap.add_argument("--json", default=None, help="write every case and the summary here")
    ap.add_argument("--plot", default=None, help="PNG of the power curves")
    ap.add_argument("--out", default=None, help="results folder (one file per seed; a stopped run resumes there)")
    add_engine_arguments(ap)
    a = ap.parse_args(argv)
    try:
        if a.seeds == "tuning":
            seeds = TUNING_SEEDS
        elif a.seeds == "heldout":
            seeds = HELDOUT_SEEDS
        elif "-" in a.seeds and "," not in a.seeds:
            lo_s, hi_s = a.seeds.split("-")
            seeds = tuple(range(int(lo_s), int(hi_s) + 1))
        else:
            seeds = tuple(int(s) for s in a.seeds.split(","))
        fams = tuple(FAMILIES) if a.families == "all" else tuple(a.families.split(","))
        bad = [f for f in fams if f not in FAMILIES]
        if bad:
            raise ValueError(f"--families: unknown {bad} (known: {', '.join(FAMILIES)})")
        if not 12.0 <= a.duration <= 120.0:
            raise ValueError(f"--duration {a.duration}: must be within 12..120 s")
        engine = engine_options(a)
    except (ValueError, RunError) as exc:
        print(f"thor-blind-benchmark: {exc}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    tasks = [{"key": f"s{seed}_{sc}", "seed": seed, "scenario": sc, "families": list(fs), "duration_s": a.duration}
             for seed, sc, fs in cases(seeds, fams)]

    def report(_key: str, rs: list) -> str:
        return "\n".join(_line(r) for r in rs)

    with tempfile.TemporaryDirectory(prefix="thor_blind_run_") as tmp:
        try:
            run = run_tasks(seed_task, tasks, a.out or tmp, params={"duration_s": a.duration}, on_result=report,
                            **engine)
        except RunError as exc:
            print(f"thor-blind-benchmark: {exc}", file=sys.stderr)
            return 2
    results = [r for t in tasks if t["key"] in run.results for r in run.results[t["key"]]]
    for key, err in run.failed.items():
        results.append({"seed": key, "scenario": "", "family": None, "error": err.splitlines()[-1]})
    s = summarise(results)
    wall = time.perf_counter() - t0
    print()
    print(f"seeds: {a.seeds} ({len(seeds)}); effect cases {s['effect_cases']} (concealed), not concealed {s['not_concealed']}")
    print(f"{'family':>22} {'cases':>5} {'>=3x named':>11} {'outright':>9} {'wrong':>6} {'perr':>6} {'2-sigma':>8}   by DL bin (named/n)")
    for n, row in s["families"].items():
        a3 = row["above_3x"]
        bins = " ".join(f"{k}:{v['named']}/{v['n']}" for k, v in row["bins"].items())
        pe = "-" if row["median_param_error"] is None else f"{100 * row['median_param_error']:.0f}%"
        tag = "" if row["in_library"] else " (not in library: located or suspected " + str(a3["located_or_suspected"]) + ")"
        print(f"{n:>22} {row['cases']:>5} {a3['named']:>5}/{a3['n']:<5} {a3['outright']:>4}/{a3['n']:<4} {a3['wrong_names']:>6} "
              f"{pe:>6} {str(row['calibrated'] or '-'):>8}   {bins}{tag}")
    nn, na = s["above_3x_named"]
    no, _ = s["above_3x_outright"]
    print(f"in-library families above 3x DL: named {nn}/{na} = {nn / max(na, 1):.1%}, outright {no}/{na} = {no / max(na, 1):.1%}")
    so, sn = s["above_3x_outright_separable"]
    print(f"  outright without the body-fixed torques (CoM offset, rotor-speed mismatch: one column at constant spin): "
          f"{so}/{sn} = {so / max(sn, 1):.1%}")
    gn, gt = s["normal_above_3x_named"]
    go, _ = s["normal_above_3x_outright"]
    print(f"all {s['normal_flights']} effect flights that look normal (tilt < {MAX_TILT_RAD} rad, inside the box), "
          f"concealed by the imprint rule or not, above 3x DL: named {gn}/{gt} = {gn / max(gt, 1):.1%}, "
          f"outright {go}/{gt} = {go / max(gt, 1):.1%}; by family (named, outright, n): "
          + ", ".join(f"{k} {v[0]}/{v[1]}/{v[2]}" for k, v in s["normal_by_family"].items() if v[2]))
    print(f"false naming on null flights: {s['false_naming_nulls']}/{s['null_cases']} {s['false_null_cases']}")
    print(f"effect cases with a wrong extra name: {s['wrong_extra_names']}/{s['effect_cases']}")
    mpe = s["median_param_error"]
    print(f"median parameter error of effects named outright: {'-' if mpe is None else f'{100 * mpe:.1f}%'}; "
          f"truth within 2 sigma: {s['calibrated'][0]}/{s['calibrated'][1]}")
    if s["errors"]:
        print(f"errors: {s['errors']}")
    print(f"wall time: {wall:.1f} s")
    if a.json:
        Path(a.json).write_text(json.dumps({"summary": s, "cases": results, "wall_time_s": wall, "seeds": list(seeds)},
                                           indent=1, default=str))
    if a.plot:
        plot(results, Path(a.plot))
    return 0


if __name__ == "__main__":
    sys.exit(main())
