"""``CubicSpline.derivatives`` — several orders from one lookup of the pieces, as the
references' grids and corner warps take them — gives each order as SciPy's ``CubicSpline``
does, bit for bit (and so as ``CubicSpline.__call__``)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline as ScipySpline

from teachingbot_cli.splines import CubicSpline


@pytest.mark.parametrize("n", [2, 3, 5, 40, 1201])
@pytest.mark.parametrize("columns", [0, 2])
def test_several_orders_at_once_are_scipys_bit_for_bit(n, columns):
    rng = np.random.default_rng(7 * n + columns)
    x = np.cumsum(rng.uniform(1e-3, 1.0, n))
    x = (x - x[0]) / (x[-1] - x[0])
    y = rng.normal(size=(n, columns) if columns else n) * 0.05
    want, got = ScipySpline(x, y, axis=0), CubicSpline(x, y)
    q = np.concatenate([rng.uniform(-0.3, 1.3, 700), x])
    for orders in [(0, 1, 2, 3), (1, 2, 3), (1, 2), (3,), (2, 0, 5)]:
        out = got.derivatives(q, orders)
        assert len(out) == len(orders)
        for nu, g in zip(orders, out, strict=True):
            w = want(q, nu)
            assert g.shape == w.shape and g.dtype == w.dtype
            assert np.array_equal(g, w), (n, columns, nu)
            assert np.array_equal(g, got(q, nu))
    grid = got.derivatives(q[:700].reshape(-1, 4), (1, 2))
    assert np.array_equal(grid[0], want(q[:700].reshape(-1, 4), 1))


def test_a_negative_order_among_several_is_refused():
    s = CubicSpline(np.array([0.0, 1.0, 2.0]), np.array([0.0, 1.0, 0.0]))
    with pytest.raises(ValueError, match="nu = -1"):
        s.derivatives(np.array([0.5]), (1, -1))
