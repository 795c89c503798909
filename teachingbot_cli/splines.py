"""The cubic spline of the control references (numpy and ``scipy.linalg`` only).

Importing ``scipy.interpolate`` costs a fifth of a second of a session (it pulls in
``scipy.optimize``, ``scipy.sparse`` and ``scipy.spatial``, which nothing else in a session
needs); the reference builder's strokes and corner warps need only the not-a-knot cubic
spline below. It makes the same linear system as ``scipy.interpolate.CubicSpline(x, y,
axis=0)`` and solves it with the same ``scipy.linalg`` call, forms the same piecewise
polynomial, and evaluates it and its derivatives with the same floating-point operations in
the same order as SciPy's ``PPoly``, so that its values are SciPy's bit for bit
(tests/foundation/test_splines.py).
"""

from __future__ import annotations

import numpy as np


class CubicSpline:
    """``scipy.interpolate.CubicSpline(x, y, axis=0)`` (not-a-knot ends, extrapolating): ``x``
    (n,) strictly increasing, ``y`` (n, ...) with n ≥ 2; ``spline(x, nu)`` the ``nu``-th
    derivative at ``x``, of shape ``x.shape + y.shape[1:]``."""

    __slots__ = ("x", "c")

    def __init__(self, x, y):
        from scipy.linalg import solve, solve_banded

        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        if x.ndim != 1:
            raise ValueError("`x` must be 1-dimensional.")
        if x.shape[0] < 2:
            raise ValueError("`x` must contain at least 2 elements.")
        if y.ndim < 1 or x.shape[0] != y.shape[0]:
            raise ValueError("The length of `y` along `axis`=0 doesn't match the length of `x`")
        if not np.all(np.isfinite(x)):
            raise ValueError("`x` must contain only finite values.")
        if not np.all(np.isfinite(y)):
            raise ValueError("`y` must contain only finite values.")
        dx = np.diff(x)
        if np.any(dx <= 0):
            raise ValueError("`x` must be strictly increasing sequence.")
        n = len(x)
        dxr = dx.reshape([dx.shape[0]] + [1] * (y.ndim - 1))
        slope = np.diff(y, axis=0) / dxr
        if y.size == 0:
            s = np.zeros_like(y)
        elif n == 3:  # not-a-knot at both ends of three points: one parabola
            a = np.zeros((3, 3))
            b = np.empty((3,) + y.shape[1:])
            a[0, 0] = 1
            a[0, 1] = 1
            a[1, 0] = dx[1]
            a[1, 1] = 2 * (dx[0] + dx[1])
            a[1, 2] = dx[0]
            a[2, 1] = 1
            a[2, 2] = 1
            b[0] = 2 * slope[0]
            b[1] = 3 * (dxr[0] * slope[1] + dxr[1] * slope[0])
            b[2] = 2 * slope[1]
            s = solve(a, b.reshape(3, -1), overwrite_a=True, overwrite_b=True,
                      check_finite=False).reshape(b.shape)
        else:  # the tridiagonal system in banded form
            a = np.zeros((3, n))
            b = np.empty((n,) + y.shape[1:])
            a[1, 1:-1] = 2 * (dx[:-1] + dx[1:])
            a[0, 2:] = dx[:-1]
            a[-1, :-2] = dx[1:]
            b[1:-1] = 3 * (dxr[1:] * slope[:-1] + dxr[:-1] * slope[1:])
            if n == 2:  # a straight line: the chord's slope at both ends
                a[1, 0] = 1
                a[0, 1] = 0
                b[0] = slope[0]
                a[1, -1] = 1
                a[-1, -2] = 0
                b[-1] = slope[0]
            else:
                d = x[2] - x[0]
                a[1, 0] = dx[1]
                a[0, 1] = d
                b[0] = ((dxr[0] + 2 * d) * dxr[1] * slope[0] + dxr[0] ** 2 * slope[1]) / d
                d = x[-1] - x[-3]
                a[1, -1] = dx[-2]
                a[-1, -2] = d
                b[-1] = (dxr[-1] ** 2 * slope[-2] + (2 * d + dxr[-1]) * dxr[-2] * slope[-1]) / d
            s = solve_banded((1, 1), a, b.reshape(n, -1), overwrite_ab=True, overwrite_b=True,
                             check_finite=False).reshape(b.shape)
        # the cubic Hermite pieces, highest power first (SciPy's CubicHermiteSpline)
        t = (s[:-1] + s[1:] - 2 * slope) / dxr
        self.x = x
        self.c = np.stack((t / dxr, (slope - s[:-1]) / dxr - t, s[:-1], y[:-1]))

    def __call__(self, x, nu: int = 0) -> np.ndarray:
        """The ``nu``-th derivative at ``x``: each point's piece (the last whose breakpoint is
        ≤ x, the end pieces continued outside), its local coordinate s = x − xᵢ, and the sum
        over the powers term by term from the constant up, as ``PPoly``'s compiled loop."""
        return self.derivatives(x, (nu,))[0]

    def derivatives(self, x, orders: tuple[int, ...]) -> tuple[np.ndarray, ...]:
        """``tuple(self(x, nu) for nu in orders)``, bit for bit, with the pieces looked up and
        their coefficients gathered once for all orders (a stroke's grid takes three)."""
        for nu in orders:
            if nu < 0:
                raise ValueError(f"spline derivative order nu = {nu!r}: must be >= 0")
        x = np.asarray(x)
        shape = x.shape
        xs = np.ascontiguousarray(x.ravel(), dtype=np.float64)
        i = np.searchsorted(self.x, xs, side="right") - 1
        np.clip(i, 0, len(self.x) - 2, out=i)
        tail = self.c.shape[2:]
        s = (xs - self.x[i]).reshape((-1,) + (1,) * len(tail))
        c0, c1, c2, c3 = self.c[:, i]
        return tuple(_power_sum(c0, c1, c2, c3, s, nu).reshape(shape + tail) for nu in orders)


def _power_sum(c0, c1, c2, c3, s, nu: int) -> np.ndarray:
    """The ``nu``-th derivative of c0·s³ + c1·s² + c2·s + c3, term by term from the constant
    up (``PPoly``'s order of operations)."""
    if nu == 0:
        out = 0.0 + c3
        out = out + c2 * s
        ss = s * s
        out = out + c1 * ss
        return out + c0 * (ss * s)
    if nu == 1:
        out = 0.0 + c2
        out = out + c1 * s * 2.0
        return out + c0 * (s * s) * 3.0
    if nu == 2:
        out = 0.0 + c1 * 2.0
        return out + c0 * s * 6.0
    if nu == 3:
        return 0.0 + c0 * 6.0
    return np.zeros_like(c0)
