"""Response fits of a sweep and their inversion at the measured value: the rebound of a
350 mm drop over the restitution sweep 0.684 to 0.726, inverted at 175 mm."""

from __future__ import annotations

import math

import numpy as np
import pytest
from potatodem.errors import PotatodemError
from potatodem.fitting.regression import PolynomialFit

SWEEP = np.array([0.684, 0.705, 0.726])


def rebound_mm(e):
    """An ideal drop: the rebound of a 350 mm release is e^2 of it."""
    return 350.0 * np.asarray(e) ** 2


def test_a_quadratic_is_recovered_with_r2_of_1():
    x = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    fit = PolynomialFit(degree=2).fit(x, 2.0 - 3.0 * x + 0.5 * x**2)
    np.testing.assert_allclose(fit.coef_, [2.0, -3.0, 0.5], atol=1e-10)
    assert fit.r2_ == pytest.approx(1.0, abs=1e-12)
    assert fit.rmse_ == pytest.approx(0.0, abs=1e-10)
    assert fit.x_range_ == (0.0, 4.0)
    assert fit.predict(5.0) == pytest.approx(2.0 - 15.0 + 12.5)


def test_three_sweep_points_fit_the_ideal_rebound_exactly():
    fit = PolynomialFit(2).fit(SWEEP, rebound_mm(SWEEP))
    np.testing.assert_allclose(fit.coef_, [0.0, 0.0, 350.0], atol=1e-6)
    assert fit.r2_ == pytest.approx(1.0, abs=1e-12)


def test_a_175_mm_rebound_inverts_to_e_0_707():
    fit = PolynomialFit(2).fit(SWEEP, rebound_mm(SWEEP))
    assert fit.invert(175.0) == pytest.approx(math.sqrt(0.5), rel=1e-9)


def test_a_rebound_the_sweep_cannot_reach_inverts_to_none():
    fit = PolynomialFit(2).fit(SWEEP, rebound_mm(SWEEP))
    # e = 1.07 (and -1.07) lie far outside 0.684-0.726 widened by half its width
    assert fit.invert(400.0) is None
    assert fit.invert(-10.0) is None  # no real root at all


def test_the_default_range_is_the_sweep_widened_by_half_its_width_each_side():
    fit = PolynomialFit(2).fit(SWEEP, rebound_mm(SWEEP))
    inside = 0.726 + 0.5 * 0.042 - 0.001
    outside = 0.726 + 0.5 * 0.042 + 0.001
    assert fit.invert(float(rebound_mm(inside))) == pytest.approx(inside, rel=1e-9)
    assert fit.invert(float(rebound_mm(outside))) is None
    assert fit.invert(float(rebound_mm(outside)), x_range=(0.6, 0.8)) == pytest.approx(outside)


def test_of_two_roots_in_range_the_one_nearest_the_sweep_centre_is_returned():
    x = np.linspace(0.0, 4.0, 9)  # centre 2
    fit = PolynomialFit(2).fit(x, (x - 1.0) * (x - 3.5))
    assert fit.invert(0.0) == pytest.approx(1.0)
    assert fit.invert(0.0, x_range=(2.5, 4.0)) == pytest.approx(3.5)


def test_noisy_data_gives_r2_below_1_and_a_positive_rmse():
    x = np.linspace(0.6, 0.8, 7)
    noise = np.array([1.0, -1.0, 0.5, -0.5, 1.0, -1.0, 0.0])
    fit = PolynomialFit(2).fit(x, rebound_mm(x) + noise)
    assert 0.9 < fit.r2_ < 1.0
    assert fit.rmse_ > 0


def test_a_degree_2_fit_through_2_points_is_refused():
    with pytest.raises(PotatodemError, match="at least 3 points, got 2"):
        PolynomialFit(degree=2).fit([0.684, 0.726], [163.7, 184.5])


def test_a_straight_line_through_2_points_is_fine():
    fit = PolynomialFit(degree=1).fit([0.684, 0.726], [163.7, 184.5])
    assert fit.invert(174.1) == pytest.approx(0.705, rel=1e-9)


def test_the_fit_reports_its_equation_and_stores_as_plain_numbers():
    x = np.array([0.0, 1.0, 2.0])
    fit = PolynomialFit(2).fit(x, 2.0 - 3.0 * x + 0.5 * x**2)
    assert fit.equation("e", "h") == "h = 2 -3·e +0.5·e^2"
    stored = fit.to_dict()
    assert stored["degree"] == 2 and stored["x_range"] == [0.0, 2.0]
    assert all(type(c) is float for c in stored["coefficients_ascending"])
    np.testing.assert_allclose(stored["coefficients_ascending"], [2.0, -3.0, 0.5], atol=1e-10)
