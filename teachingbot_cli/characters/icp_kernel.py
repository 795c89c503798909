"""The registration's loops compiled (numba): :mod:`~teachingbot_cli.characters.register`'s
affine ICP, stroke shift and chamfer score, each as one native loop.

The point sets are small (the reference's 200 waypoints, a few hundred skeleton pixels), so
each nearest neighbour is found by brute force: one pass over all point–pixel pairs gives both
pairing directions, ties going to the lowest index. The arithmetic is that of ``register``'s
numpy functions, written out per scalar (the 2×2 fit in closed form); the two differ by float
rounding only (tested), and ``register`` uses this module only when numba is loaded already —
the study's process loads it for the 1 kHz kernels, ``tb characters extract`` does not, and
would pay more for importing numba than the compiled loop saves on one photo.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def _nearest(x, y, targets):
    """Squared distance and index of the target nearest (x, y), first index on ties."""
    best = np.inf
    bj = 0
    for k in range(targets.shape[0]):
        dx = x - targets[k, 0]
        dy = y - targets[k, 1]
        dd = dx * dx + dy * dy
        if dd < best:
            best = dd
            bj = k
    return best, bj


@njit(cache=True, error_model="numpy")
def _nearest_both(mp, targets, d1, j1, d2, i2):
    """Squared distance and index of each point's nearest target (d1, j1) and of each target's
    nearest point (d2, i2), first index on ties."""
    n1, n2 = mp.shape[0], targets.shape[0]
    for k in range(n2):
        d2[k] = np.inf
        i2[k] = 0
    for i in range(n1):
        x, y = mp[i, 0], mp[i, 1]
        best = np.inf
        bj = 0
        for k in range(n2):
            dx = x - targets[k, 0]
            dy = y - targets[k, 1]
            dd = dx * dx + dy * dy
            if dd < best:
                best = dd
                bj = k
            if dd < d2[k]:
                d2[k] = dd
                i2[k] = i
        d1[i] = best
        j1[i] = bj


@njit(cache=True, error_model="numpy")
def _apply(m, points, out):
    for i in range(points.shape[0]):
        x, y = points[i, 0], points[i, 1]
        out[i, 0] = m[0, 0] * x + m[0, 1] * y + m[0, 2]
        out[i, 1] = m[1, 0] * x + m[1, 1] * y + m[1, 2]


@njit(cache=True, error_model="numpy")
def chamfer(points, targets, cap):
    """Symmetric mean nearest distance, each capped at ``cap`` (``register.chamfer``)."""
    n1, n2 = points.shape[0], targets.shape[0]
    d1 = np.empty(n1)
    j1 = np.empty(n1, np.int64)
    d2 = np.empty(n2)
    i2 = np.empty(n2, np.int64)
    _nearest_both(points, targets, d1, j1, d2, i2)
    s1 = 0.0
    for i in range(n1):
        s1 += min(math.sqrt(d1[i]), cap)
    s2 = 0.0
    for k in range(n2):
        s2 += min(math.sqrt(d2[k]), cap)
    return 0.5 * (s1 / n1 + s2 / n2)


@njit(cache=True, error_model="numpy")
def icp(points, targets, start, iterations, cauchy, ridge, tol):
    """``register.icp``'s loop: returns the 2×3 map and the number of iterations made."""
    n1, n2 = points.shape[0], targets.shape[0]
    d1 = np.empty(n1)
    j1 = np.empty(n1, np.int64)
    d2 = np.empty(n2)
    i2 = np.empty(n2, np.int64)
    w1 = np.empty(n1)
    w2 = np.empty(n2)
    mp = np.empty((n1, 2))
    m = start.copy()
    made = 0
    for _ in range(iterations):
        made += 1
        _apply(m, points, mp)
        _nearest_both(mp, targets, d1, j1, d2, i2)
        # Cauchy weights, both directions the same total weight; then normalised
        sw = 0.0
        for i in range(n1):
            r = math.sqrt(d1[i]) / cauchy
            w1[i] = 1.0 / (1.0 + r * r) / n1
            sw += w1[i]
        for k in range(n2):
            r = math.sqrt(d2[k]) / cauchy
            w2[k] = 1.0 / (1.0 + r * r) / n2
            sw += w2[k]
        # weighted means of the pairs (p → q): points with their nearest targets, and each
        # target's nearest point with the target
        pmx = pmy = qmx = qmy = 0.0
        for i in range(n1):
            w = w1[i] / sw
            pmx += w * points[i, 0]
            pmy += w * points[i, 1]
            qmx += w * targets[j1[i], 0]
            qmy += w * targets[j1[i], 1]
        for k in range(n2):
            w = w2[k] / sw
            pmx += w * points[i2[k], 0]
            pmy += w * points[i2[k], 1]
            qmx += w * targets[k, 0]
            qmy += w * targets[k, 1]
        # Σ w Q Pᵀ (c) and Σ w P Pᵀ (s) of the centred pairs
        c00 = c01 = c10 = c11 = s00 = s01 = s11 = 0.0
        for h in range(n1 + n2):
            if h < n1:
                w = w1[h] / sw
                px = points[h, 0] - pmx
                py = points[h, 1] - pmy
                qx = targets[j1[h], 0] - qmx
                qy = targets[j1[h], 1] - qmy
            else:
                k = h - n1
                w = w2[k] / sw
                px = points[i2[k], 0] - pmx
                py = points[i2[k], 1] - pmy
                qx = targets[k, 0] - qmx
                qy = targets[k, 1] - qmy
            c00 += w * qx * px
            c01 += w * qx * py
            c10 += w * qy * px
            c11 += w * qy * py
            s00 += w * px * px
            s01 += w * px * py
            s11 += w * py * py
        tr = s00 + s11
        # the best similarity s·R in closed form: s·R = [[a, -b], [b, a]] / tr(Σ w P Pᵀ)
        k_ = 1.0 / max(tr, 1e-12)
        sa = (c00 + c11) * k_
        sb = (c10 - c01) * k_
        lam = ridge * tr / 2
        n00 = c00 + lam * sa
        n01 = c01 - lam * sb
        n10 = c10 + lam * sb
        n11 = c11 + lam * sa
        b00 = s00 + lam
        b11 = s11 + lam
        det = b00 * b11 - s01 * s01
        a00 = (n00 * b11 - n01 * s01) / det
        a01 = (n01 * b00 - n00 * s01) / det
        a10 = (n10 * b11 - n11 * s01) / det
        a11 = (n11 * b00 - n10 * s01) / det
        t0 = qmx - (a00 * pmx + a01 * pmy)
        t1 = qmy - (a10 * pmx + a11 * pmy)
        delta = max(abs(a00 - m[0, 0]), abs(a01 - m[0, 1]), abs(t0 - m[0, 2]),
                    abs(a10 - m[1, 0]), abs(a11 - m[1, 1]), abs(t1 - m[1, 2]))
        m[0, 0], m[0, 1], m[0, 2] = a00, a01, t0
        m[1, 0], m[1, 1], m[1, 2] = a10, a11, t1
        if not np.isfinite(m).all():  # the fit broke down: it stays so (register's loop too)
            break
        if delta < tol:
            break
    return m, made


@njit(cache=True, error_model="numpy")
def shift(points, targets, max_shift, cauchy, iterations, tol):
    """``register.shift_stroke``'s loop: the translation of ``points`` onto ``targets``."""
    n1 = points.shape[0]
    tx = 0.0
    ty = 0.0
    for _ in range(iterations):
        sw = sx = sy = 0.0
        for i in range(n1):
            x = points[i, 0] + tx
            y = points[i, 1] + ty
            best, bj = _nearest(x, y, targets)
            r = math.sqrt(best) / cauchy
            w = 1.0 / (1.0 + r * r)
            sw += w
            sx += w * (targets[bj, 0] - x)
            sy += w * (targets[bj, 1] - y)
        stx = sx / sw
        sty = sy / sw
        tx += stx
        ty += sty
        n = math.sqrt(tx * tx + ty * ty)
        if n > max_shift:
            tx *= max_shift / n
            ty *= max_shift / n
        if math.sqrt(stx * stx + sty * sty) < tol:
            break
    return tx, ty
