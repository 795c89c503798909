"""The simulated learner's curvature differentiates along the arc with its own gradient, which
must be numpy's ``np.gradient(f, s, axis=0)`` bit for bit (the simulated writings rest on it)."""

import numpy as np
import pytest

from teachingbot_cli.learner.geometry import _Gradient, arc_length, curvature


@pytest.mark.parametrize("seed", range(12))
def test_along_uneven_spacing_as_numpy(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 400))
    curve = np.cumsum(rng.normal(scale=1e-3, size=(n, 2)), axis=0)
    s = arc_length(curve)
    along = _Gradient(s)
    d1 = along(curve)
    assert np.array_equal(d1, np.gradient(curve, s, axis=0))
    assert np.array_equal(along(d1), np.gradient(d1, s, axis=0))
    assert np.array_equal(along(curve[:, 0]), np.gradient(curve[:, 0], s, axis=0))


def test_along_even_spacing_and_integers_as_numpy():
    x = np.linspace(0.0, 2.0, 9)
    f = np.arange(18).reshape(9, 2) ** 2
    for g in (f, f.astype(float)):
        got, want = _Gradient(x)(g), np.gradient(g, x, axis=0)
        assert got.dtype == want.dtype and np.array_equal(got, want)


def test_curvature_of_a_circle():
    phi = np.linspace(0.0, np.pi, 200)
    circle = 0.02 * np.stack([np.cos(phi), np.sin(phi)], axis=1)
    assert np.allclose(curvature(circle)[5:-5], 50.0, rtol=1e-3)
    assert np.array_equal(curvature(circle), curvature(circle, arc_length(circle)))
