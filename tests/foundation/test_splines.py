"""The references' cubic spline against SciPy's ``CubicSpline``, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline as ScipySpline

from teachingbot_cli.splines import CubicSpline

# two points (a line), three (one parabola: SciPy's dense solve), a stroke's few waypoints, and
# the corner warp's dense table (its knots near-uniform, the values one column)
SIZES = [2, 3, 4, 5, 12, 40, 401, 1201]


def _knots(rng, n, unit):
    x = np.cumsum(rng.uniform(1e-3, 1.0, n))
    return (x - x[0]) / (x[-1] - x[0]) if unit else x * 0.37 - 2.0


@pytest.mark.parametrize("n", SIZES)
@pytest.mark.parametrize("columns", [0, 1, 2])
def test_the_spline_and_its_derivatives_are_scipys_bit_for_bit(n, columns):
    rng = np.random.default_rng(n * 3 + columns)
    for trial in range(6):
        x = _knots(rng, n, unit=trial % 2 == 0)
        y = rng.normal(size=(n, columns) if columns else n) * 0.05
        want, got = ScipySpline(x, y, axis=0), CubicSpline(x, y)
        # inside, on every knot, at both ends and beyond them (extrapolated by the end pieces)
        q = np.concatenate([rng.uniform(x[0] - 0.3, x[-1] + 0.3, 500), x, x[[0, -1]]])
        for nu in range(5):
            w, g = want(q, nu), got(q, nu)
            assert g.shape == w.shape and g.dtype == w.dtype, (n, columns, nu)
            assert np.array_equal(g, w), (n, columns, nu, float(np.max(np.abs(g - w))))
        assert np.array_equal(got(float(x[1]) * 0.5), want(float(x[1]) * 0.5))
        assert np.array_equal(got(q[:500].reshape(125, 4)), want(q[:500].reshape(125, 4)))


def test_a_signed_zero_comes_out_as_scipys():
    x, y = np.array([0.0, 1.0, 2.0, 3.0]), np.array([-0.0, -0.0, -0.0, -0.0])
    for nu in range(4):
        want, got = ScipySpline(x, y)(x, nu), CubicSpline(x, y)(x, nu)
        assert np.array_equal(np.signbit(got), np.signbit(want)), nu


@pytest.mark.parametrize("x, y, words", [
    ([0.0], [1.0], "at least 2"),
    ([0.0, 1.0, 1.0], [1.0, 2.0, 3.0], "strictly increasing"),
    ([0.0, 2.0, 1.0], [1.0, 2.0, 3.0], "strictly increasing"),
    ([0.0, np.nan], [1.0, 2.0], "finite"),
    ([0.0, 1.0], [1.0, np.inf], "finite"),
    ([0.0, 1.0, 2.0], [1.0, 2.0], "length"),
])
def test_what_scipy_refuses_is_refused(x, y, words):
    with pytest.raises(ValueError, match=words):
        ScipySpline(x, y)
    with pytest.raises(ValueError, match=words):
        CubicSpline(x, y)


def test_a_negative_derivative_order_is_refused():
    with pytest.raises(ValueError, match="nu"):
        CubicSpline([0.0, 1.0, 2.0], [0.0, 1.0, 0.0])([0.5], -1)
