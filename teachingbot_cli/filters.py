"""Numerical filters shared by the character, style, control and learner code (numpy only).

``scipy.ndimage`` costs a tenth of a second to import (it pulls in SciPy's array-API layer);
every user of a Gaussian along a curve — the skeleton's centre lines, the via-points'
curvature, the reference's corner warp, the simulated learner's curves — needs only the one
filter below, which reproduces SciPy's bit for bit (tests/foundation/test_filters.py).
"""

from __future__ import annotations

import numpy as np


def gaussian_1d(x: np.ndarray, sigma: float, truncate: float = 4.0) -> np.ndarray:
    """Gaussian smoothing along the first axis, the ends continued by their edge values.

    The same kernel (radius ``int(truncate·σ + ½)``, normalised samples) and the same order of
    floating-point operations as ``scipy.ndimage.gaussian_filter1d(x, σ, axis=0,
    mode="nearest")``, whose results it reproduces bit for bit, for 1-D and (n, d) arrays.
    """
    x = np.asarray(x, float)
    radius = int(truncate * float(sigma) + 0.5)
    k = np.arange(-radius, radius + 1)
    weights = np.exp(-0.5 / (sigma * sigma) * k ** 2)
    weights = weights / weights.sum()
    n = len(x)
    padded = np.concatenate([np.repeat(x[:1], radius, axis=0), x,
                             np.repeat(x[-1:], radius, axis=0)])
    out = padded[radius:radius + n] * weights[radius]
    pair = np.empty_like(out)  # each pair's terms are summed and weighted here, in place
    for j in range(radius, 0, -1):  # outermost pair first, as scipy's symmetric correlation
        np.add(padded[radius - j:radius - j + n], padded[radius + j:radius + j + n], out=pair)
        pair *= weights[radius + j]
        out += pair
    return out
