"""The project's Gaussian along a curve against SciPy's, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d

from teachingbot_cli.filters import gaussian_1d

# short and long curves, narrow and wide kernels (wider than the curve too), and the sizes the
# callers use: the skeleton's centre lines, the via-points' curvature (σ = smoothing·(N − 1)),
# the reference's curvature table and the simulated learner's fine curves (σ ≈ 4)
CASES = [(1, 0.5), (3, 4.0), (5, 0.1), (40, 2.3), (200, 3.98), (257, 7.9), (600, 12.0),
         (4001, 37.3)]


@pytest.mark.parametrize("n, sigma", CASES)
@pytest.mark.parametrize("shape", ["curve", "samples"])
def test_gaussian_1d_is_scipys_nearest_mode_filter_bit_for_bit(n, sigma, shape):
    rng = np.random.default_rng(n)
    x = rng.normal(size=(n, 2) if shape == "curve" else n) * 50.0
    want = gaussian_filter1d(x, sigma, axis=0, mode="nearest")
    got = gaussian_1d(x, sigma)
    assert got.shape == want.shape
    assert np.array_equal(got, want), (n, sigma, shape)


def test_gaussian_1d_leaves_its_input_alone():
    x = np.linspace(0.0, 1.0, 50) ** 2
    before = x.copy()
    gaussian_1d(x, 3.0)
    assert np.array_equal(x, before)
