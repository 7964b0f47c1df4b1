"""The equation-error / output-error / filter-error study (diagnosis.method_study): the
known-answer channel's bounds and estimators checked against closed forms and Monte Carlo."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from thor_dynamics.diagnosis import method_study as ms

SHORT = ms.Channel(duration_s=5.0)


def _tol(k: int, z: float = 4.0) -> float:
    """z standard errors of a sample sd's ratio to the true sd over k samples."""
    return z / math.sqrt(2 * (k - 1))


def test_crlb_sensitivity_matches_closed_form() -> None:
    ch = ms.Channel()
    assert ms.crlb_oe(ch) == pytest.approx(ms.crlb_oe_asymptotic(ch), rel=0.01)
    # the bound scales as sigma / T^2
    ch2 = replace(ch, sigma_m=2 * ch.sigma_m, duration_s=2 * ch.duration_s)
    assert ms.crlb_oe(ch2) == pytest.approx(ms.crlb_oe(ch) * 2 / 4 / math.sqrt(2), rel=0.01)


def test_gauss_newton_is_linear_least_squares_in_one_step() -> None:
    y = ms.measurements(SHORT, np.random.default_rng(3), 5)
    oe = ms.output_error(SHORT, y)
    lls = ms.linear_least_squares(SHORT, y)
    crlb = ms.crlb_oe(SHORT)
    assert oe.iterations == 2 and oe.steps[0] > 1.0 and oe.steps[1] < 1e-3
    assert np.max(np.abs(oe.theta[:, 2] - lls[:, 2])) < 1e-3 * crlb
    assert np.allclose(oe.theta[:, :2], lls[:, :2], rtol=0, atol=1e-8)


def test_output_error_reaches_the_bound_with_measurement_noise() -> None:
    k = 300
    y = ms.measurements(SHORT, np.random.default_rng(11), k)
    oe = ms.output_error(SHORT, y)
    crlb = ms.crlb_oe(SHORT)
    f = oe.theta[:, 2]
    assert abs(np.std(f, ddof=1) / crlb - 1.0) < _tol(k)
    assert abs(np.mean(f) - SHORT.force_n) < 4 * crlb / math.sqrt(k)
    # its reported se is the bound (the residual's variance estimates sigma^2)
    assert np.mean(oe.se[:, 2]) == pytest.approx(crlb, rel=0.05)


def test_kalman_whitening_is_the_exact_gls() -> None:
    ch = replace(SHORT, duration_s=2.0, q_m2_s3=3e-6)
    t = ch.t()
    tm, tx = np.minimum.outer(t, t), np.maximum.outer(t, t)
    cov = ch.sigma_m**2 * np.eye(ch.n) + ch.q_m2_s3 * (tm**2 * tx / 2.0 - tm**3 / 6.0)
    s = ms.sensitivity(ch, t)
    gls = np.linalg.inv(s.T @ np.linalg.solve(cov, s))
    assert ms.crlb_fem(ch) == pytest.approx(math.sqrt(gls[2, 2]), rel=1e-6)
    y = ms.measurements(ch, np.random.default_rng(5), 3)
    r = y - ms.excitation_response(ch, t)[:, None]
    th_gls = (gls @ s.T @ np.linalg.solve(cov, r)).T
    th_kf, _sd = ms.filter_error(ch, y)
    assert np.allclose(th_kf, th_gls, rtol=1e-6, atol=1e-10)


def test_filter_error_reaches_its_bound_and_output_error_misreports() -> None:
    ch = replace(SHORT, q_m2_s3=3e-6)
    k = 300
    y = ms.measurements(ch, np.random.default_rng(17), k)
    th, sd = ms.filter_error(ch, y)
    assert abs(np.std(th[:, 2], ddof=1) / sd[2] - 1.0) < _tol(k)
    oe = ms.output_error(ch, y)
    # output error ignores the process noise: less efficient, and its se far too small
    assert np.std(oe.theta[:, 2], ddof=1) > np.std(th[:, 2], ddof=1)
    assert np.mean(oe.se[:, 2]) < 0.2 * np.std(oe.theta[:, 2], ddof=1)


def test_equation_error_unbiased_within_its_se() -> None:
    k = 30
    y = ms.measurements(SHORT, np.random.default_rng(23), k)
    es = ms.ee_setup(SHORT)
    rr = [ms.equation_error(SHORT, y[:, i], es) for i in range(k)]
    est = np.array([r.value for r in rr])
    se = np.array([r.se_reported for r in rr])
    assert abs(est.mean() - SHORT.force_n) < 4 * est.std(ddof=1) / math.sqrt(k)
    assert np.all(np.abs(est - SHORT.force_n) < 5 * se)
    # it cannot beat the bound of the measurement-noise problem
    assert est.std(ddof=1) > (1 - _tol(k)) * ms.crlb_oe(SHORT)


def test_exact_equation_error_gls_lies_between_the_bound_and_the_ar_estimator() -> None:
    ch = replace(SHORT, duration_s=3.0)
    exact = ms.ee_exact_gls_sd(ch)
    assert exact >= ms.crlb_oe(ch) * (1 - 1e-9)
    assert exact < 2 * ms.crlb_oe(ch)


def test_runs_bound_matches_single_channel_and_segments_cost_information() -> None:
    ch = ms.Channel(duration_s=4.0)
    one = ms.crlb_fem_runs([ch.n], ch.dt, ch.mass_kg, ch.sigma_m, 0.0)
    assert one == pytest.approx(ms.crlb_oe(ch), rel=1e-6)
    seg = ms.crlb_fem_runs([ch.n], ch.dt, ch.mass_kg, ch.sigma_m, 0.0, segment_s=1.0)
    assert seg > 3 * one


def test_cli_bad_seeds_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert ms.main(["--seeds", "1", "--no-flights"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--seeds" in err[0]
    assert ms.main(["--force-mn", "nan", "--no-flights"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--force-mn" in err[0]


def test_held_force_is_the_mean_over_a_step_of_the_body_held_force() -> None:
    f, spin, step = (0.04, 0.03), 31.0, 1e-3
    s = (np.arange(2000) + 0.5) / 2000 * step
    mean = np.mean([[math.cos(spin * x) * f[0] - math.sin(spin * x) * f[1],
                     math.sin(spin * x) * f[0] + math.cos(spin * x) * f[1]] for x in s], axis=0)
    assert np.allclose(ms.held_force(f, spin, step), mean, rtol=0, atol=1e-9)
    assert math.degrees(math.atan2(*ms.held_force((0.0, 1.0), spin, step)[::-1]) - math.pi / 2) == pytest.approx(
        math.degrees(spin * step / 2), rel=1e-9)
