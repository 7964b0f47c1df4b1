"""Rigid-body checks of the THOR dynamics against closed forms and between implementations.

* torque-free asymmetric top (Euler-Poinsot) against the Jacobi elliptic solution of
  Landau & Lifshitz, Mechanics, Sec. 37;
* the intermediate-axis (Dzhanibekov) flip period 4 K(k) / rate;
* the stability of spin about the principal axes and the linearised nutation frequency
  K_x = K_y of the paper's Eqs. (5)-(11);
* conservation of energy, world angular momentum and the quaternion norm, free fall;
* the NumPy reference, the CasADi function and the compiled C agree on random states.

The rigid-body cases use ``RIGID``: every force and torque switched off, so only Eq. (3),
I omega_dot = -omega x I omega, and the kinematics remain.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.special import ellipj, ellipk

from thor_dynamics import model
from thor_dynamics.compiled import compiled_model
from thor_dynamics.model import IP, IQ, IV, IW, NU, NX, ModelOptions, derivative_numpy
from thor_dynamics.params import load_vehicle
from thor_dynamics.symbolic import build_dynamics

RIGID = ModelOptions(gravity=False, motor_thrust=False, motor_torque=False, precession=False, wing_lift=False,
                     wing_drag=False, disc_drag=False, ground_effect="off", flaps=False, transition_model=False,
                     ground_contact=False)
FREE_FALL = dataclasses.replace(RIGID, gravity=True)

SPARTAN_I = (0.0030, 0.0290, 0.0315)  # the Spartan's principal moments (Ixx < Iyy < Izz)
MILD_I = (0.0100, 0.0150, 0.0200)     # a less extreme asymmetric body
DT = 1e-3
U0 = np.zeros(NU)


# --------------------------------------------------------------------------- helpers

def with_inertia(inertia) -> "model.VehicleParams":
    """The Spartan with its inertia tensor replaced (3 principal moments or a full 3x3)."""
    p = load_vehicle("spartan")
    m = np.diag(inertia) if np.ndim(inertia) == 1 else np.asarray(inertia, dtype=float)
    tensor = tuple(tuple(float(v) for v in row) for row in m)
    return dataclasses.replace(p, rigid_body=dataclasses.replace(p.rigid_body, inertia_kg_m2=tensor))


def state(omega, q=(1.0, 0.0, 0.0, 0.0), pos=(0.0, 0.0, 1.0), vel=(0.0, 0.0, 0.0), wings=(0.262, 0.262)) -> np.ndarray:
    x = np.zeros(NX)
    x[IP], x[IV], x[IQ], x[IW], x[13:15] = pos, vel, q, omega, wings
    return x


def simulate(p, x0, seconds: float, opts: ModelOptions = RIGID) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """RK4 rollout at DT: times (n+1,), states (n+1, 15) including x0, specific force (n, 3)."""
    n = int(round(seconds / DT))
    xs, sf, rc = compiled_model(p, opts).rollout(x0, U0, DT, n=n, integrator="rk4")
    assert rc == 0
    return np.arange(n + 1) * DT, np.vstack([x0, xs]), sf


def invariants(inertia, omega) -> tuple[float, float]:
    """2E = sum I_i w_i^2 and M^2 = sum I_i^2 w_i^2 (principal axes)."""
    i = np.asarray(inertia, dtype=float)
    w = np.asarray(omega, dtype=float)
    return float(np.sum(i * w * w)), float(np.sum(i * i * w * w))


def elliptic_parameters(inertia, omega) -> tuple[float, float, bool]:
    """(k^2, rate, about_z) of the Euler-Poinsot solution (Landau & Lifshitz Sec. 37, I1 < I2 < I3).

    M^2 > 2E I2 (the apex circles the largest axis z): rate^2 = (I3-I2)(M^2-2E I1)/(I1 I2 I3),
    k^2 = (I2-I1)(2E I3-M^2)/((I3-I2)(M^2-2E I1)). M^2 < 2E I2 (circles the smallest axis x):
    the same with the indices 1 and 3 exchanged.
    """
    i1, i2, i3 = inertia
    e2, m2 = invariants(inertia, omega)
    if m2 > e2 * i2:
        rate2 = (i3 - i2) * (m2 - e2 * i1) / (i1 * i2 * i3)
        k2 = (i2 - i1) * (e2 * i3 - m2) / ((i3 - i2) * (m2 - e2 * i1))
        return k2, math.sqrt(rate2), True
    rate2 = (i2 - i1) * (e2 * i3 - m2) / (i1 * i2 * i3)
    k2 = (i3 - i2) * (m2 - e2 * i1) / ((i2 - i1) * (e2 * i3 - m2))
    return k2, math.sqrt(rate2), False


def euler_poinsot(inertia, omega0, t: np.ndarray) -> np.ndarray:
    """Closed-form body rates omega(t) (n, 3) for omega0 = (a, 0, c), i.e. omega_y(0) = 0 (zero phase).

    M^2 > 2E I2: w1 = a cn(tau), w2 = s A2 sn(tau), w3 = c dn(tau), A2^2 = (2E I3 - M^2)/(I2 (I3-I2));
    M^2 < 2E I2: w1 = a dn(tau), w2 = s A2 sn(tau), w3 = c cn(tau), A2^2 = (M^2 - 2E I1)/(I2 (I2-I1));
    tau = rate t, s = sign(a c) (so that I2 w2_dot(0) = (I3 - I1) a c). At t = 0 this is omega0.
    """
    i1, i2, i3 = inertia
    a, b, c = omega0
    assert b == 0.0, "the phase-zero form needs omega_y(0) = 0"
    e2, m2 = invariants(inertia, omega0)
    k2, rate, about_z = elliptic_parameters(inertia, omega0)
    sn, cn, dn, _ = ellipj(rate * np.asarray(t), k2)
    s = math.copysign(1.0, a * c)
    if about_z:
        a2 = math.sqrt((e2 * i3 - m2) / (i2 * (i3 - i2)))
        return np.stack([a * cn, s * a2 * sn, c * dn], axis=1)
    a2 = math.sqrt((m2 - e2 * i1) / (i2 * (i2 - i1)))
    return np.stack([a * dn, s * a2 * sn, c * cn], axis=1)


def euler_rhs(inertia, w: np.ndarray) -> np.ndarray:
    """Torque-free Euler equations in principal axes, row-wise."""
    i1, i2, i3 = inertia
    return np.stack([(i2 - i3) / i1 * w[:, 1] * w[:, 2], (i3 - i1) / i2 * w[:, 2] * w[:, 0],
                     (i1 - i2) / i3 * w[:, 0] * w[:, 1]], axis=1)


def omega_for_k2(inertia, c: float, k2: float, about_z: bool) -> tuple[float, float, float]:
    """(a, 0, c) with the given modulus k^2 (for omega_y = 0, k^2 reduces to a ratio of a^2 and c^2)."""
    i1, i2, i3 = inertia
    ratio = (i3 - i2) * i3 / ((i2 - i1) * i1)  # a^2 / c^2 = ratio * k^2 (about z) or ratio / k^2 (about x)
    a = c * math.sqrt(ratio * k2 if about_z else ratio / k2)
    return (a, 0.0, c)


def crossings(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Times of the sign changes of y, by linear interpolation between samples."""
    idx = np.nonzero(np.signbit(y[:-1]) != np.signbit(y[1:]))[0]
    return t[idx] - y[idx] * (t[idx + 1] - t[idx]) / (y[idx + 1] - y[idx])


def mean_half_period(t: np.ndarray, y: np.ndarray) -> float:
    tc = crossings(t, y)
    assert len(tc) >= 4, f"only {len(tc)} sign changes"
    return float((tc[-1] - tc[0]) / (len(tc) - 1))


def quat_mul(a, b) -> np.ndarray:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


def random_quaternion(rng) -> np.ndarray:
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


# --------------------------------------------------------------------------- 1. Euler-Poinsot

EP_CASES = {
    "spartan-spin-z": (SPARTAN_I, (0.5, 0.0, 31.0)),
    "spartan-wobbly-z": (SPARTAN_I, (-2.0, 0.0, 12.0)),
    "spartan-near-intermediate-from-z": (SPARTAN_I, omega_for_k2(SPARTAN_I, 8.0, 0.97, True)),
    "spartan-near-intermediate-from-x": (SPARTAN_I, omega_for_k2(SPARTAN_I, -8.0, 0.97, False)),
    "spartan-spin-x": (SPARTAN_I, (25.0, 0.0, 1.0)),
    "mild-spin-z": (MILD_I, (0.5, 0.0, 31.0)),
    "mild-near-intermediate-from-z": (MILD_I, omega_for_k2(MILD_I, 10.0, 0.95, True)),
    "mild-near-intermediate-from-x": (MILD_I, omega_for_k2(MILD_I, 10.0, 0.95, False)),
}


@pytest.mark.parametrize("inertia, omega0", EP_CASES.values(), ids=EP_CASES.keys())
def test_torque_free_matches_jacobi_elliptic_solution(inertia, omega0):
    """Torque-free asymmetric body, Eq. (3) with tau = 0: omega(t) from the RK4 rollout matches the
    Euler-Poinsot closed form (Landau & Lifshitz Sec. 37: cn, sn, dn of tau = rate t, modulus k^2)
    to 0.5 % of |omega| over 10 s. omega_y(0) = 0 puts the elliptic phase at zero."""
    t_ref = np.linspace(0.0, 0.5, 501)
    w_ref = euler_poinsot(inertia, omega0, t_ref)
    # The reference itself: starts at omega0 and satisfies the Euler equations (sn' = cn dn,
    # cn' = -sn dn, dn' = -k^2 sn cn, checked here by central differences).
    np.testing.assert_allclose(w_ref[0], omega0, atol=1e-12)
    h = t_ref[1] - t_ref[0]
    dw = (w_ref[2:] - w_ref[:-2]) / (2 * h)
    scale = np.abs(euler_rhs(inertia, w_ref)).max()
    assert np.abs(dw - euler_rhs(inertia, w_ref[1:-1])).max() < 1e-3 * scale
    k2, _, about_z = elliptic_parameters(inertia, omega0)
    assert 0.0 < k2 < 1.0

    t, xs, _ = simulate(with_inertia(inertia), state(omega0), 10.0)
    w_exact = euler_poinsot(inertia, omega0, t)
    err = np.abs(xs[:, IW] - w_exact).max()
    assert err < 5e-3 * np.linalg.norm(omega0), f"max |omega error| {err:.3g} rad/s (k^2 = {k2:.4f})"
    # The motion is genuinely non-trivial: omega_y reaches its elliptic amplitude.
    assert np.abs(xs[:, 11]).max() > 0.9 * np.abs(w_exact[:, 1]).max() > 0.0


# --------------------------------------------------------------------------- 2. Dzhanibekov flip

FLIP_CASES = {
    "spartan-z-side": (SPARTAN_I, (0.3, 20.0, 0.5)),
    "spartan-x-side": (SPARTAN_I, (1.0, 20.0, 0.2)),
    "mild": (MILD_I, (1.0, 20.0, 1.0)),
}


@pytest.mark.parametrize("inertia, omega0", FLIP_CASES.values(), ids=FLIP_CASES.keys())
def test_intermediate_axis_flip_period(inertia, omega0):
    """Dzhanibekov effect: a spin mostly about the intermediate axis y flips over and over; the
    time between sign changes of omega_y is half the elliptic period T = 4 K(k) / rate (Landau &
    Lifshitz Sec. 37, omega_y ~ sn), to 1 %."""
    k2, rate, _ = elliptic_parameters(inertia, omega0)
    assert k2 > 0.99  # close to the separatrix: long dwell near +-y, quick flips
    period = 4.0 * ellipk(k2) / rate
    t, xs, _ = simulate(with_inertia(inertia), state(omega0), 20.0)
    wy = xs[:, 11]
    assert wy.min() < -0.9 * omega0[1] and wy.max() > 0.9 * omega0[1]  # full flips
    half = mean_half_period(t, wy)
    assert half == pytest.approx(period / 2, rel=1e-2)
    # omega_x (cn or dn) and omega_z (dn or cn): one has period T, the other 2K / rate = T/2.
    zero_crossing = [mean_half_period(t, xs[:, j]) for j in (10, 12) if np.signbit(xs[:, j]).any()
                     and not np.signbit(xs[:, j]).all()]
    assert len(zero_crossing) == 1 and zero_crossing[0] == pytest.approx(period / 2, rel=1e-2)


# --------------------------------------------------------------------------- 3. stability, Eqs. (5)-(11)

@pytest.mark.parametrize("axis, expect_stable", [(2, True), (0, True), (1, False)],
                         ids=["max-z", "min-x", "intermediate-y"])
@pytest.mark.parametrize("inertia", [SPARTAN_I, MILD_I], ids=["spartan", "mild"])
def test_spin_stability_about_principal_axes(inertia, axis, expect_stable):
    """Eqs. (5)-(9): for Izz > Iyy > Ixx a small transverse perturbation of a spin about the largest
    (z) or smallest (x) axis stays bounded (< 2x its initial size over 10 s); about the intermediate
    axis (y) it grows by orders of magnitude (> 100x)."""
    spin = 30.0
    eps = 1e-3
    w0 = np.full(3, eps)
    w0[axis] = spin
    t, xs, _ = simulate(with_inertia(inertia), state(w0), 10.0)
    others = [j for j in range(3) if j != axis]
    transverse = np.linalg.norm(xs[:, 10:13][:, others], axis=1)
    growth = transverse.max() / transverse[0]
    if expect_stable:
        assert growth < 2.0
        assert np.abs(xs[:, 10 + axis] - spin).max() < 1e-4 * spin
    else:
        assert growth > 100.0


@pytest.mark.parametrize("inertia, spin", [(SPARTAN_I, 31.0), (MILD_I, 25.0), (SPARTAN_I, -20.0)],
                         ids=["spartan", "mild", "spartan-negative-spin"])
def test_linearised_nutation_frequency_kx_equals_ky(inertia, spin):
    """Eqs. (10)-(11): about a z spin the linearised omega_x and omega_y oscillate at the same
    frequency K_x = K_y = omega_z sqrt((Izz-Iyy)(Izz-Ixx)/(Ixx Iyy)); the simulated frequencies
    (zero crossings) agree with each other and with this value to 1 %."""
    ixx, iyy, izz = inertia
    w0 = (0.02, -0.03, spin)
    t, xs, _ = simulate(with_inertia(inertia), state(w0), 10.0)
    freq_x = math.pi / mean_half_period(t, xs[:, 10])
    freq_y = math.pi / mean_half_period(t, xs[:, 11])
    k_lin = abs(spin) * math.sqrt((izz - iyy) * (izz - ixx) / (ixx * iyy))
    assert freq_x == pytest.approx(freq_y, rel=1e-2)
    assert freq_x == pytest.approx(k_lin, rel=1e-2)
    assert freq_y == pytest.approx(k_lin, rel=1e-2)


# --------------------------------------------------------------------------- 4. conservation, free fall

def test_energy_momentum_and_quaternion_norm_conserved_full_inertia():
    """Without forces, Eq. (3) conserves T = 1/2 w.I w and the world angular momentum R(q) I w
    (to 1e-6 relative over 10 s of RK4 at 1 ms) for a full, non-diagonal inertia tensor; the
    quaternion stays unit (1e-12)."""
    rng = np.random.default_rng(20240601)
    r = np.array(model.rotation_matrix(random_quaternion(rng)))
    inertia = r @ np.diag([0.004, 0.022, 0.024]) @ r.T
    inertia = 0.5 * (inertia + inertia.T)
    assert np.abs(inertia - np.diag(np.diag(inertia))).max() > 1e-3  # genuinely non-diagonal
    assert np.linalg.eigvalsh(inertia).min() > 0
    p = with_inertia(inertia)
    inertia = np.array(p.rigid_body.inertia_kg_m2)
    x0 = state(omega=(4.0, -3.0, 25.0), q=random_quaternion(rng))
    _, xs, _ = simulate(p, x0, 10.0)

    w = xs[:, IW]
    energy = 0.5 * np.einsum("ni,ij,nj->n", w, inertia, w)
    h_world = np.array([np.array(model.rotation_matrix(q)) @ inertia @ wi for q, wi in zip(xs[:, IQ], w)])
    assert np.abs(energy / energy[0] - 1).max() < 1e-6
    assert np.linalg.norm(h_world - h_world[0], axis=1).max() < 1e-6 * np.linalg.norm(h_world[0])
    assert np.abs(np.linalg.norm(xs[:, IQ], axis=1) - 1).max() < 1e-12
    # Non-trivial motion: the body-frame momentum turns a lot while the world one stays put.
    h_body = w @ inertia.T
    assert np.linalg.norm(h_body - h_body[0], axis=1).max() > 0.1 * np.linalg.norm(h_body[0])


def test_free_fall_parabola_and_zero_specific_force():
    """Gravity only, no contact: p(t) = p0 + v0 t - g t^2/2 e_z (RK4 is exact on this quadratic)
    to 1e-9 m while the body tumbles, and the accelerometer's specific force (second output of
    the rollout) reads zero."""
    p = load_vehicle("spartan")
    g = p.environment.gravity_m_s2
    p0, v0 = np.array([1.0, -2.0, 50.0]), np.array([0.3, -0.2, 1.5])
    x0 = state(omega=(1.0, 2.0, 20.0), q=random_quaternion(np.random.default_rng(7)), pos=p0, vel=v0)
    t, xs, sf = simulate(p, x0, 3.0, FREE_FALL)
    expect = p0 + v0 * t[:, None]
    expect[:, 2] -= 0.5 * g * t * t
    assert np.abs(xs[:, IP] - expect).max() < 1e-9
    vz = v0[2] - g * t
    assert np.abs(xs[:, 5] - vz).max() < 1e-9
    assert np.abs(xs[:, 3:5] - v0[:2]).max() < 1e-12
    assert np.abs(sf).max() < 1e-12
    xd, sf_np = derivative_numpy(x0, U0, p, FREE_FALL)
    assert xd[5] == pytest.approx(-g, abs=1e-15)
    assert np.abs(sf_np).max() < 1e-15


# --------------------------------------------------------------------------- 5. frames, implementations agree

def test_constant_body_rate_gives_right_multiplied_quaternion():
    """Frames: q is body -> world and omega is in the body frame, so a spin about a principal axis
    gives q(t) = q0 (x) (cos(|w| t/2), sin(|w| t/2) w/|w|) (body rates multiply on the right), and
    v_world = R(q) v_body."""
    rng = np.random.default_rng(11)
    q0 = random_quaternion(rng)
    for axis in range(3):
        w = np.zeros(3)
        w[axis] = 7.0
        t, xs, _ = simulate(with_inertia(SPARTAN_I), state(w, q=q0), 1.0)
        half = 0.5 * 7.0 * t
        dq = np.zeros((len(t), 4))
        dq[:, 0], dq[:, 1 + axis] = np.cos(half), np.sin(half)
        expect = np.array([quat_mul(q0, d) for d in dq])
        assert np.abs(xs[:, IQ] - expect).max() < 1e-9
        np.testing.assert_allclose(xs[:, IW], np.tile(w, (len(t), 1)), atol=1e-12)
    # rotation_matrix: a quarter turn about z maps body x to world y; sign of q does not matter.
    qz = np.array([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)])
    np.testing.assert_allclose(np.array(model.rotation_matrix(qz)) @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(model.rotation_matrix(-q0), model.rotation_matrix(q0), atol=1e-15)
    r1, r2 = np.array(model.rotation_matrix(q0)), np.array(model.rotation_matrix(qz))
    np.testing.assert_allclose(np.array(model.rotation_matrix(quat_mul(q0, qz))), r1 @ r2, atol=1e-14)


def random_case(rng, p, on_ground: bool = False):
    """A valid random state, command, extra wrench and wind (all effects exercised); with
    ``on_ground`` the height lies between 0.05 m and the rest height, so the skids touch."""
    x = np.zeros(NX)
    x[0:2] = rng.uniform(-2.0, 2.0, 2)
    x[2] = rng.uniform(0.05, p.geometry.rest_height_m if on_ground else 3.0)
    x[IV] = rng.uniform(-3.0, 3.0, 3)
    if on_ground:  # pressing into the skids (the spring-damper pulls only while compressing)
        x[5] = rng.uniform(-0.5, 0.0)
    x[IQ] = random_quaternion(rng)
    x[10:12] = rng.uniform(-3.0, 3.0, 2)
    x[12] = p.geometry.spin_direction * rng.uniform(5.0, 40.0)
    x[13:15] = rng.uniform(0.2, 1.6, 2)
    u = np.concatenate([rng.uniform(0.0, 1.0, 2), rng.uniform(-0.39, 0.39, 2), rng.uniform(0.0, 1.6, 2)])
    extra = rng.uniform(-0.5, 0.5, 6) * np.array([1, 1, 1, 0.05, 0.05, 0.05])
    wind = rng.uniform(-2.0, 2.0, 3)
    return x, u, extra, wind


VEHICLES = ["spartan", "mini"]



@pytest.mark.parametrize("vehicle", VEHICLES)
def test_symbolic_and_numpy_derivatives_agree(vehicle):
    """The CasADi function built from model.derivative (symbolic.build_dynamics) and the NumPy
    reference (derivative_numpy) agree to 1e-9 (relative + absolute) on 10 random valid states
    (three of them on the skids), all effects on (ModelOptions()), with wind and an extra
    wrench; the Mini has the collective servo, so its wing-angle rates are exercised too."""
    p = load_vehicle(vehicle)
    f = build_dynamics(p, ModelOptions())
    rng = np.random.default_rng(12345 if vehicle == "spartan" else 54321)
    theta_moving = 0
    no_contact = dataclasses.replace(ModelOptions(), ground_contact=False)
    for i in range(10):
        x, u, extra, wind = random_case(rng, p, on_ground=i < 3)
        xd_np, sf_np = derivative_numpy(x, u, p, ModelOptions(), extra=extra, wind_world=wind)
        if i < 3:  # the contact model is really exercised on these
            assert np.abs(derivative_numpy(x, u, p, no_contact, extra, wind)[0] - xd_np).max() > 1e-3
        xd_ca, sf_ca = (np.array(v).ravel() for v in f(x, u, extra, wind))
        assert np.all(np.isfinite(xd_np))
        np.testing.assert_allclose(xd_ca, xd_np, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(sf_ca, sf_np, rtol=1e-9, atol=1e-9)
        theta_moving += int(np.abs(xd_np[13:15]).max() > 0)
    if p.actuators.has_collective_servo:
        assert theta_moving > 0
    else:
        assert theta_moving == 0


def rk4_numpy(x, u, p, opts, extra, wind, dt):
    """The compiled driver's step written out: classic RK4, then the quaternion renormalised."""
    def f(y):
        return derivative_numpy(y, u, p, opts, extra=extra, wind_world=wind)[0]
    k1 = f(x)
    k2 = f(x + 0.5 * dt * k1)
    k3 = f(x + 0.5 * dt * k2)
    k4 = f(x + dt * k3)
    xn = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    xn[IQ] /= np.linalg.norm(xn[IQ])
    return xn


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_compiled_rk4_step_matches_numpy_rk4(vehicle):
    """One compiled RK4 step (C generated from the same model) equals a hand-written RK4 step of
    derivative_numpy to 1e-9 on 10 random valid states, all effects on; the specific force it
    reports is that of derivative_numpy at the start of the step."""
    p = load_vehicle(vehicle)
    opts = ModelOptions()
    cm = compiled_model(p, opts)
    rng = np.random.default_rng(777 if vehicle == "spartan" else 778)
    for i in range(10):
        x, u, extra, wind = random_case(rng, p, on_ground=i < 3)
        xs, sf, rc = cm.rollout(x, u, DT, n=1, extra=extra, wind=wind, integrator="rk4")
        assert rc == 0
        expect = rk4_numpy(x, u, p, opts, extra, wind, DT)
        np.testing.assert_allclose(xs[0], expect, rtol=1e-9, atol=1e-9)
        _, sf_np = derivative_numpy(x, u, p, opts, extra=extra, wind_world=wind)
        np.testing.assert_allclose(sf[0], sf_np, rtol=1e-9, atol=1e-9)
        assert np.abs(xs[0] - x).max() > 0  # the step moved the state
