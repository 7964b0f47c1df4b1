"""Stage 2: the model under test, as the diagnosis sees it: something that predicts the wrench.

A predictor gives, at the measured states of a :class:`.flight.Flight` and the recorded
commands, the body wrench it predicts and its Jacobians with respect to its free parameters,
the commands and the wind (:class:`Linearisation`). The rest of the diagnosis (estimation,
candidates, selection, report) uses only this protocol and the vehicle description, so
another monocopter plugs in through :func:`predictor_for`:

* :class:`ThorPredictor` — THOR's own model (:mod:`thor_dynamics.model`, the one the
  simulator steps), through its CasADi form; its model switches (disc drag, ground effect,
  climb inflow, ...) are candidates when they are off in the model under test.
* :class:`LumpedPredictor` — any :class:`~thor_dynamics.monocopter.MonocopterDescription`:
  the lumped hover model of Sec. 2.4 per wing (lift k_wl omega_z^2, Eq. 23; drag torque
  k_wd omega_z^2, Eq. 21), motors (thrust K u + c along their axis, Eqs. 12-15) and flaps
  (Eq. 26). Without a spin-rate measurement it integrates the spin from the commands
  (I_zz omega_z' = tau_z, Eq. 3), so a log with position and commands alone still has a
  vertical-force prediction.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Protocol, Sequence

import numpy as np

from ..monocopter import MonocopterDescription
from .flight import Flight, rotations


@dataclass
class Linearisation:
    """Model wrench at N samples (body frame, [F (3), tau (3)]) and its Jacobians:
    ``d_theta`` (N, 6, k) by the free parameters, ``d_u`` (N, 6, nu) by the commands,
    ``d_wind`` (N, 6, 3) by the wind (world, m/s; zeros where the model has no wind input)."""

    wrench: np.ndarray
    d_theta: np.ndarray
    d_u: np.ndarray
    d_wind: np.ndarray
    #: (N, 6, 3) by the body rates (the aerodynamic rate damping; needed for the gyro bias).
    d_rates: np.ndarray | None = None


@dataclass(frozen=True)
class ParamSpec:
    """A model parameter the diagnosis may fit: ``name`` (``group.key``), nominal value,
    a physical bound on its *change* (same unit), and the regimes it is calibrated in."""

    name: str
    nominal: float
    bound: float
    regimes: tuple[str, ...] = ("HOVER",)
    unit: str = ""


@dataclass(frozen=True)
class Switch:
    """An effect the model implements behind a switch (THOR's ModelOptions), offered as a
    candidate when off: the options it changes and the parameters it brings."""

    name: str
    changes: tuple[tuple[str, Any], ...]
    new_free: tuple[str, ...] = ()


class Predictor(Protocol):
    """What the diagnosis needs of a model (THOR's model is one implementation)."""

    vehicle: MonocopterDescription
    label: str

    def calibration(self, regime: str) -> tuple[ParamSpec, ...]:
        """Parameters recalibrated before anything is named, in that regime."""
        ...

    def linearise(self, flight: Flight, u: np.ndarray, free: Sequence[str], theta: np.ndarray,
                  command_jacobians: bool = True) -> Linearisation:
        ...

    def switches(self) -> tuple[Switch, ...]:
        """Model parts that are off and could be switched on (candidates)."""
        ...

    def with_switch(self, switch: Switch) -> "Predictor":
        ...

    def states(self, flight: Flight, u: np.ndarray) -> np.ndarray:
        """The model state at the grid samples, from the measurements."""
        ...


# ----------------------------------------------------------------------------- THOR

class ThorPredictor:
    """THOR's full model with ``ModelOptions`` ``opts`` (CasADi wrench and Jacobians)."""

    def __init__(self, vehicle: MonocopterDescription, opts: Any) -> None:
        assert vehicle.thor is not None, "ThorPredictor needs a THOR vehicle"
        self.vehicle = vehicle
        self.p = vehicle.thor
        self.opts = opts
        self._fun: dict[Any, Any] = {}
        off = [k for k, v in opts.__dict__.items() if v is False]
        self.label = f"THOR model (ground_effect={opts.ground_effect}; off: {', '.join(off) or 'none'})"

    # -- parameters
    def calibration(self, regime: str) -> tuple[ParamSpec, ...]:
        h, s = self.p.hover_aero, self.p.section
        if regime == "CRUISE":
            return (ParamSpec("section.cl_alpha_per_rad", s.cl_alpha_per_rad, 0.5 * s.cl_alpha_per_rad, ("CRUISE",), "1/rad"),
                    ParamSpec("section.cd0", s.cd0, 3.0 * max(s.cd0, 0.01), ("CRUISE",)),
                    ParamSpec("section.cm_delta", s.cm_delta, 0.5 * abs(s.cm_delta), ("CRUISE",)),
                    ParamSpec("section.cl_delta", s.cl_delta, 0.5 * abs(s.cl_delta), ("CRUISE",)))
        if regime == "TRANSITION":
            return ()
        out = [ParamSpec("hover_aero.k_wd", h.k_wd, 0.6 * h.k_wd, unit="N m s^2"),
               ParamSpec("hover_aero.k_wl", h.k_wl, 0.6 * h.k_wl, unit="N s^2")]
        if self.opts.disc_drag:
            out.append(ParamSpec("hover_aero.k_dd", h.k_dd, 0.6 * h.k_dd, unit="N s^2/m^2"))
        if self.opts.ground_effect == "printed":
            out.append(ParamSpec("hover_aero.c_ge", h.c_ge, 2.0, unit="-"))
        if self.opts.flaps:
            out += [ParamSpec("hover_aero.k_fl", h.k_fl, 0.6 * h.k_fl), ParamSpec("hover_aero.k_fd", h.k_fd, 0.6 * h.k_fd)]
        return tuple(out)

    def switches(self) -> tuple[Switch, ...]:
        o = self.opts
        out = []
        if o.ground_effect == "off":
            out += [Switch("ground_effect_cheeseman_bennett", (("ground_effect", "cheeseman_bennett"),)),
                    Switch("ground_effect_printed", (("ground_effect", "printed"),), ("hover_aero.c_ge",))]
        if not o.disc_drag:
            out.append(Switch("disc_drag", (("disc_drag", True),), ("hover_aero.k_dd",)))
        if not o.blade_inflow:
            out.append(Switch("climb_inflow", (("blade_inflow", True),)))
        if not o.freestream_effect:
            out.append(Switch("freestream_thrust_loss", (("freestream_effect", True),)))
        if not o.precession:
            out.append(Switch("precession", (("precession", True),)))
        if not o.flaps:
            out.append(Switch("flaps", (("flaps", True),), ("hover_aero.k_fl", "hover_aero.k_fd")))
        return tuple(out)

    def with_switch(self, switch: Switch) -> "ThorPredictor":
        return ThorPredictor(self.vehicle, replace(self.opts, **dict(switch.changes)))

    # -- states
    def wing_angles(self, t: np.ndarray, command: np.ndarray) -> np.ndarray:
        a = self.p.actuators
        if not a.has_collective_servo:
            return np.full((t.size, 2), a.hover_wing_angle_rad)
        th = np.empty((t.size, 2))
        th[0] = np.clip(command[0, 4:6], a.wing_angle_min_rad, a.wing_angle_max_rad)
        for i in range(1, t.size):
            dt = t[i] - t[i - 1]
            cmd = np.clip(command[i - 1, 4:6], a.wing_angle_min_rad, a.wing_angle_max_rad)
            rate = np.clip((cmd - th[i - 1]) / a.wing_time_constant_s, -a.wing_rate_limit_rad_s, a.wing_rate_limit_rad_s)
            th[i] = th[i - 1] + rate * dt
        return th

    def states(self, flight: Flight, u: np.ndarray) -> np.ndarray:
        q = flight.quaternion if flight.quaternion is not None else heading_attitude(flight)
        rates = np.nan_to_num(flight.rates)
        return np.hstack([flight.position, flight.velocity, q, rates, self.wing_angles(flight.t, flight.command)])

    def clamp_commands(self, u: np.ndarray) -> np.ndarray:
        a = self.p.actuators
        out = np.array(u, dtype=float, copy=True)
        out[..., 0:2] = np.clip(out[..., 0:2], 0.0, 1.0)
        out[..., 2:4] = np.clip(out[..., 2:4], -a.flap_limit_rad, a.flap_limit_rad)
        out[..., 4:6] = np.clip(out[..., 4:6], a.wing_angle_min_rad, a.wing_angle_max_rad)
        return out

    # -- wrench
    def _function(self, free: tuple[str, ...], command_jacobians: bool) -> Any:
        import casadi as ca

        from ..model import NU, NX, wrench
        from ..symbolic import CASADI, substitute_parameters

        key = (free, command_jacobians)
        if key not in self._fun:
            ps, theta = substitute_parameters(self.p, free) if free else (self.p, ca.SX.sym("theta", 0))
            x = ca.SX.sym("x", NX)
            u = ca.SX.sym("u", NU)
            wind = ca.SX.sym("wind", 3)
            wr = wrench([x[i] for i in range(NX)], [u[i] for i in range(NU)], ps, self.opts, CASADI,
                        [wind[i] for i in range(3)])
            w = ca.vertcat(*wr.force_body, *wr.torque_body)
            outs = [w, ca.jacobian(w, u), ca.jacobian(w, wind)] if command_jacobians else [w, ca.SX.zeros(6, 6),
                                                                                          ca.SX.zeros(6, 3)]
            outs.append(ca.jacobian(w, theta) if free else ca.SX.zeros(6, 0))
            outs.append(ca.jacobian(w, x[10:13]) if command_jacobians else ca.SX.zeros(6, 3))
            self._fun[key] = ca.Function("diag_wrench", [x, u, wind, theta], outs)
        return self._fun[key]

    def linearise(self, flight: Flight, u: np.ndarray, free: Sequence[str], theta: np.ndarray,
                  command_jacobians: bool = True, x: np.ndarray | None = None) -> Linearisation:
        free = tuple(free)
        x = self.states(flight, u) if x is None else x
        n = x.shape[0]
        f = self._function(free, command_jacobians).map(n, "thread", 2)
        th = np.asarray(theta, dtype=float).reshape(-1, 1)
        w, ju, jw, jt, jr = f(x.T, u.T, np.zeros((3, n)), np.tile(th, (1, n)))
        k = len(free)
        w = np.array(w).T
        ju = np.array(ju).T.reshape(n, 6, 6).transpose(0, 2, 1)
        jw = np.array(jw).T.reshape(n, 3, 6).transpose(0, 2, 1)
        jt = np.array(jt).T.reshape(n, k, 6).transpose(0, 2, 1) if k else np.zeros((n, 6, 0))
        jr = np.array(jr).T.reshape(n, 3, 6).transpose(0, 2, 1)
        return Linearisation(w, jt, ju, jw, jr if command_jacobians else None)

    def nominal(self, name: str) -> float:
        g, _, k = name.partition(".")
        return float(getattr(getattr(self.p, g), k))

    def wind_response(self, x: np.ndarray, u: np.ndarray, wind: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """The model's body wrench (N, 6) at states ``x`` (N, 15) and commands ``u`` (N, 6) in a
        steady world wind ``wind`` (3,), m/s, every aerodynamic term at the airspeed v - w, and
        its Jacobian by the wind there (N, 6, 3). At zero wind the Jacobian is
        :meth:`linearise`'s ``d_wind``; away from it, it is the tangent where the wind puts the
        angle of attack (the section table is piecewise linear: across one of its nodes the
        slope changes, at 12 deg the drag's by a factor of three)."""
        import casadi as ca

        from ..model import NU, NX, wrench
        from ..symbolic import CASADI

        if "wind_response" not in self._fun:
            xs = ca.SX.sym("x", NX)
            us = ca.SX.sym("u", NU)
            ws = ca.SX.sym("wind", 3)
            wr = wrench([xs[i] for i in range(NX)], [us[i] for i in range(NU)], self.p, self.opts, CASADI,
                        [ws[i] for i in range(3)])
            w = ca.vertcat(*wr.force_body, *wr.torque_body)
            self._fun["wind_response"] = ca.Function("wind_response", [xs, us, ws], [w, ca.jacobian(w, ws)])
        n = x.shape[0]
        f = self._fun["wind_response"].map(n, "thread", 2)
        wv = np.tile(np.asarray(wind, dtype=float).reshape(3, 1), (1, n))
        w, jw = f(x.T, u.T, wv)
        return np.array(w).T, np.array(jw).T.reshape(n, 3, 6).transpose(0, 2, 1)

    # -- the cruise wings' section data (Eqs. 30-40)
    def cruise_section(self, x: np.ndarray, u: np.ndarray) -> "CruiseSection":
        """Per cruise wing (port, starboard): its angle of attack (Eq. 31) and the body wrench
        per unit change of its section C_l and C_d (Eqs. 33-34, 39-40, handover weight
        included), at states ``x`` (N, 15) and commands ``u`` (N, 6).

        From the model itself, not a second copy of Eqs. (30)-(40): C_l(alpha, delta) =
        c_l(alpha) + cl_delta delta (Eq. 36), so d^2 W / (d cl_delta d delta_k) is wing k's
        wrench per unit C_l, exactly (nothing else in the model depends on both), and likewise
        cd_delta for C_d. Wing k's unit lift direction is cos(alpha) n + sin(alpha) c (normal,
        chord), which gives its alpha. Zero where the transition model has no weight (hover),
        and everywhere when the model under test has no flaps (then delta is not an input)."""
        import casadi as ca

        from ..model import NU, NX, _wing_axes, wrench
        from ..symbolic import CASADI, substitute_parameters

        if "cruise_section" not in self._fun:
            ps, theta = substitute_parameters(self.p, ("section.cl_delta", "section.cd_delta"))
            xs = ca.SX.sym("x", NX)
            us = ca.SX.sym("u", NU)
            wr = wrench([xs[i] for i in range(NX)], [us[i] for i in range(NU)], ps, self.opts, CASADI)
            j = ca.jacobian(ca.vertcat(*wr.force_body, *wr.torque_body), theta)  # (6, 2)
            per_wing = [ca.jacobian(j[:, i], us[2:4]) for i in range(2)]  # (6, 2) each: C_l, C_d by wing
            f = ca.Function("cruise_section", [xs, us, theta], per_wing)
            self._fun["cruise_section"] = f
        n = x.shape[0]
        f = self._fun["cruise_section"].map(n, "thread", 2)
        th = np.tile(np.array([[self.p.section.cl_delta], [self.p.section.cd_delta]]), (1, n))
        lift, drag = (np.array(m).T.reshape(n, 2, 6).transpose(0, 2, 1) for m in f(x.T, u.T, th))
        alpha = np.zeros((n, 2))
        sigma = float(self.p.geometry.spin_direction)
        for k, side in enumerate((-1.0, 1.0)):
            chord, normal = _wing_axes(x[:, 13 + k], side, sigma, np)
            fl = lift[:, 0:3, k]
            alpha[:, k] = np.arctan2(fl[:, 1] * chord[1] + fl[:, 2] * chord[2], fl[:, 1] * normal[1] + fl[:, 2] * normal[2])
        return CruiseSection(alpha, lift, drag)


@dataclass(frozen=True)
class CruiseSection:
    """The cruise wings' section sensitivity (:meth:`ThorPredictor.cruise_section`):
    ``alpha_rad`` (N, 2) per wing (port, starboard; Eq. 31), ``lift`` and ``drag`` (N, 6, 2):
    the body wrench [F, tau] per unit C_l and per unit C_d of each wing."""

    alpha_rad: np.ndarray
    lift: np.ndarray
    drag: np.ndarray


def heading_attitude(flight: Flight) -> np.ndarray:
    """A level attitude turning at the measured spin rate (for flights without attitude: the
    vertical channel does not depend on the heading)."""
    wz = np.nan_to_num(flight.rates[:, 2])
    psi = np.concatenate([[0.0], np.cumsum(0.5 * (wz[1:] + wz[:-1]) * np.diff(flight.t))])
    return np.column_stack([np.cos(psi / 2), np.zeros_like(psi), np.zeros_like(psi), np.sin(psi / 2)])


# ----------------------------------------------------------------------------- lumped, any vehicle

LUMPED_PARAMS = ("lumped.lift_scale", "lumped.drag_scale", "lumped.thrust_scale", "lumped.thrust_offset_n",
                 "lumped.flap_scale")


class LumpedPredictor:
    """The lumped hover model of Sec. 2.4 for any :class:`MonocopterDescription`.

    Per wing i at signed radius r_i (body x): lift L_i = s_L k_wl,i g(theta) omega_z^2 along
    body z (g = collective pitch / nominal pitch, 1 without a collective), drag torque
    Q_i = s_D k_wd,i omega_z^2 opposing the spin (a force Q_i / |r_i| along -sigma sgn(r_i) y).
    Per motor: thrust T = s_T (K u + c) + c_0 along its axis at its radius, reaction torque
    -spin (K_tau u + c_tau) along the axis. Per flap: lift s_F k_fl delta omega_z^2.
    Free parameters are scales (nominal 1) and one thrust offset (N), so every vehicle
    recalibrates the same way. ``omega_z``: the measured spin rate where the flight has one,
    else integrated from the commands: I_zz omega_z' = tau_z(u, omega_z) (Eq. 3 about z).
    """

    def __init__(self, vehicle: MonocopterDescription) -> None:
        self.vehicle = vehicle
        self.label = f"lumped hover model of {vehicle.name} (Sec. 2.4, any monocopter)"
        self._spin_cache: dict[Any, np.ndarray] = {}

    def calibration(self, regime: str) -> tuple[ParamSpec, ...]:
        v = self.vehicle
        out = [ParamSpec("lumped.lift_scale", 1.0, 0.6, unit="x k_wl"),
               ParamSpec("lumped.drag_scale", 1.0, 0.6, unit="x k_wd"),
               ParamSpec("lumped.thrust_scale", 1.0, 0.6, unit="x K, c"),
               ParamSpec("lumped.thrust_offset_n", 0.0, 0.3 * v.mass_kg * v.gravity_m_s2, unit="N")]
        if v.flaps:
            out.append(ParamSpec("lumped.flap_scale", 1.0, 0.6, unit="x k_fl"))
        return tuple(out) if regime == "HOVER" else ()

    def switches(self) -> tuple[Switch, ...]:
        return ()

    def with_switch(self, switch: Switch) -> "LumpedPredictor":
        raise KeyError(switch.name)

    def states(self, flight: Flight, u: np.ndarray) -> np.ndarray:
        q = flight.quaternion if flight.quaternion is not None else heading_attitude(flight)
        return np.hstack([flight.position, flight.velocity, q, np.nan_to_num(flight.rates)])

    def _index(self, name: str) -> int:
        return self.vehicle.actuator_names.index(name)

    def _parts(self, u: np.ndarray, wz: np.ndarray, th: dict[str, float]) -> dict[str, np.ndarray]:
        """Body wrench parts (N, 6) of each parameter group at spin rate ``wz`` (N,)."""
        v = self.vehicle
        n = u.shape[0]
        sig = float(v.spin_direction)
        lift = np.zeros((n, 6))
        drag = np.zeros((n, 6))
        thrust = np.zeros((n, 6))
        offset = np.zeros((n, 6))
        flap = np.zeros((n, 6))
        fixed = np.zeros((n, 6))
        w2 = wz * wz
        pitch_gain = np.ones(n)
        if v.collective:
            pc = u[:, [self._index(c) for c in v.collective]].mean(axis=1)
            p0 = float(np.mean([w.pitch_rad for w in v.wings])) or 1.0
            pitch_gain = pc / p0
        for w in v.wings:
            L = w.k_wl * pitch_gain * w2
            lift[:, 2] += L
            lift[:, 4] += -w.radius_m * L
            q = w.k_wd * w2
            fy = -sig * math.copysign(1.0, w.radius_m) * q / max(abs(w.radius_m), 1e-6)
            drag[:, 1] += fy
            drag[:, 5] += w.radius_m * fy
        for m in v.motors:
            um = u[:, self._index(m.actuator)]
            a = np.array(m.axis_body)
            r = np.array([m.radius_m, 0.0, 0.0])
            tt = np.maximum(m.thrust_gain_n * um + m.thrust_offset_n, 0.0)
            f = tt[:, None] * a
            thrust[:, 0:3] += f
            thrust[:, 3:6] += np.cross(r, f)
            offset[:, 0:3] += a
            offset[:, 3:6] += np.cross(r, a)
            tq = np.maximum(m.torque_gain_nm * um + m.torque_offset_nm, 0.0)
            fixed[:, 3:6] += -m.spin * tq[:, None] * a
        for fl in v.flaps:
            d = u[:, self._index(fl.actuator)]
            L = fl.k_fl * d * w2
            flap[:, 2] += L
            flap[:, 4] += -fl.radius_m * L
        return {"lumped.lift_scale": lift, "lumped.drag_scale": drag, "lumped.thrust_scale": thrust,
                "lumped.thrust_offset_n": offset, "lumped.flap_scale": flap, "_fixed": fixed}

    def _wrench(self, u: np.ndarray, wz: np.ndarray, th: dict[str, float]) -> np.ndarray:
        parts = self._parts(u, wz, th)
        out = parts["_fixed"].copy()
        for k in LUMPED_PARAMS:
            out += th.get(k, 1.0 if k != "lumped.thrust_offset_n" else 0.0) * parts[k]
        return out

    def spin(self, flight: Flight, u: np.ndarray, th: dict[str, float]) -> np.ndarray:
        """omega_z (N,): measured, or integrated from the commands (I_zz omega' = tau_z)."""
        if np.isfinite(flight.rates[:, 2]).all():
            return flight.rates[:, 2]
        key = (id(flight), tuple(sorted(th.items())))
        if key in self._spin_cache:
            return self._spin_cache[key]
        v = self.vehicle
        izz = v.inertia[2, 2]
        sig = float(v.spin_direction)
        n = u.shape[0]
        w = np.empty(n)
        # start at the torque balance of the first command
        w0 = sig * abs(v.hover_spin_rad_s)
        for _ in range(50):
            tz = self._wrench(u[:1], np.array([w0]), th)[0, 5]
            dtz = (self._wrench(u[:1], np.array([w0 * 1.001]), th)[0, 5] - tz) / (0.001 * w0)
            if dtz == 0:
                break
            w0 = w0 - tz / dtz
        w[0] = w0
        sub = max(1, int(math.ceil(flight.dt / 0.002)))
        h = flight.dt / sub
        cur = w0
        for i in range(1, n):
            ui = u[i - 1:i]
            for _ in range(sub):
                k1 = self._wrench(ui, np.array([cur]), th)[0, 5] / izz
                k2 = self._wrench(ui, np.array([cur + h * k1]), th)[0, 5] / izz
                cur = cur + 0.5 * h * (k1 + k2)
            w[i] = cur
        if len(self._spin_cache) > 16:
            self._spin_cache.clear()
        self._spin_cache[key] = w
        return w

    def linearise(self, flight: Flight, u: np.ndarray, free: Sequence[str], theta: np.ndarray,
                  command_jacobians: bool = True, x: np.ndarray | None = None) -> Linearisation:
        free = tuple(free)
        th = {k: float(v) for k, v in zip(free, theta)}
        wz = self.spin(flight, u, th)
        parts = self._parts(u, wz, th)
        w = self._wrench(u, wz, th)
        n = u.shape[0]
        jt = np.zeros((n, 6, len(free)))
        measured_spin = np.isfinite(flight.rates[:, 2]).all()
        for j, k in enumerate(free):
            if k not in LUMPED_PARAMS:
                raise KeyError(f"unknown parameter {k!r} of the lumped model (known: {', '.join(LUMPED_PARAMS)})")
            if measured_spin:
                jt[:, :, j] = parts[k]
            else:
                # through the integrated spin as well: a central difference of the whole wrench
                step = 1e-3 * max(abs(th.get(k, 1.0)), 1e-3 if k != "lumped.thrust_offset_n" else 1e-3)
                hi = dict(th)
                lo = dict(th)
                hi[k] = th.get(k, 1.0 if k != "lumped.thrust_offset_n" else 0.0) + step
                lo[k] = th.get(k, 1.0 if k != "lumped.thrust_offset_n" else 0.0) - step
                jt[:, :, j] = (self._wrench(u, self.spin(flight, u, hi), hi)
                               - self._wrench(u, self.spin(flight, u, lo), lo)) / (2 * step)
        ju = np.zeros((n, 6, u.shape[1]))
        if command_jacobians:
            for c in range(u.shape[1]):
                du = np.zeros_like(u)
                du[:, c] = 1e-4
                ju[:, :, c] = (self._wrench(u + du, wz, th) - self._wrench(u - du, wz, th)) / 2e-4
        return Linearisation(w, jt, ju, np.zeros((n, 6, 3)))

    def nominal(self, name: str) -> float:
        return 0.0 if name == "lumped.thrust_offset_n" else 1.0


def predictor_for(vehicle: MonocopterDescription, model: Any = None) -> Any:
    """The predictor of a vehicle: THOR's model (``model``: ModelOptions) for a THOR,
    the lumped hover model otherwise."""
    if vehicle.is_thor:
        from ..model import ModelOptions

        return ThorPredictor(vehicle, model if model is not None else ModelOptions())
    return LumpedPredictor(vehicle)


def body_to_world(flight: Flight) -> np.ndarray:
    """Rotation matrices (N, 3, 3); identity tilt at the measured heading without attitude."""
    q = flight.quaternion if flight.quaternion is not None else heading_attitude(flight)
    return rotations(q)
