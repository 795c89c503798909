"""The registration's loops compiled (numba): :mod:`~teachingbot_cli.characters.register`'s
affine ICP, stroke shift and chamfer score, each as one native loop.

The point sets are small (the reference's 200 waypoints, a few hundred skeleton pixels). Each
nearest neighbour is searched in a grid of square cells: the cells around the point's own, ring
by ring, until no cell further out can hold a nearer one (or one as near: ties go to the lowest
index). The pairs and their squared distances are, bit for bit, those of one exhaustive pass
over all point–pixel pairs (the distance of a pair is computed the same way whichever way it is
found; tested on the pairs of a simulated session's registrations), in about 60 % of its time;
points or pixels that are not finite, or lie absurdly far out, take the exhaustive pass. The
arithmetic is that of ``register``'s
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
def _nearest_all(x, y, targets):
    """Squared distance and index of the target nearest (x, y), first index on ties: every
    target."""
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
def _nearest_both_all(mp, targets, d1, j1, d2, i2):
    """Squared distance and index of each point's nearest target (d1, j1) and of each target's
    nearest point (d2, i2), first index on ties: every pair, in one pass."""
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


GRID_CELLS = 24
"""Cells per side, at most, of the grid a point set is searched in."""
GRID_MIN_CELL = 3.0
"""The grid cells' least side (the points' unit, pixels): about the nearest distances of a
registration that has settled, so that most searches end after the 3 × 3 cells around."""
GRID_MAX_COORD = 1e7
"""Coordinates beyond this take the exhaustive pass (the grid's cell numbers stay small)."""


@njit(cache=True, error_model="numpy")
def _searchable(x, y):
    """Whether (x, y) can be searched in a grid: finite and within GRID_MAX_COORD."""
    return abs(x) <= GRID_MAX_COORD and abs(y) <= GRID_MAX_COORD  # False for NaN too


@njit(cache=True, error_model="numpy")
def _grid(b, geo, start, items):
    """Bucket the rows of ``b`` in a grid of square cells: ``geo`` = [x0, y0, cell, nx, ny];
    the rows in cell c = gy·nx + gx are ``items[start[c]:start[c + 1]]``, in index order
    (``start``: GRID_CELLS² + 1 entries, ``items``: len(b)). False (nothing bucketed) if a
    coordinate is not finite or beyond GRID_MAX_COORD."""
    n = b.shape[0]
    x0, y0, x1, y1 = np.inf, np.inf, -np.inf, -np.inf
    for k in range(n):
        x, y = b[k, 0], b[k, 1]
        if not _searchable(x, y):
            return False
        x0, x1 = min(x0, x), max(x1, x)
        y0, y1 = min(y0, y), max(y1, y)
    if n == 0:
        return False
    cell = max(GRID_MIN_CELL, max(x1 - x0, y1 - y0) / (GRID_CELLS - 1))
    nx = min(GRID_CELLS, int((x1 - x0) / cell) + 1)
    ny = min(GRID_CELLS, int((y1 - y0) / cell) + 1)
    geo[0], geo[1], geo[2], geo[3], geo[4] = x0, y0, cell, nx, ny
    cells = nx * ny
    start[:cells + 1] = 0
    for k in range(n):
        gx = min(nx - 1, int((b[k, 0] - x0) / cell))
        gy = min(ny - 1, int((b[k, 1] - y0) / cell))
        start[gy * nx + gx + 1] += 1
    for c in range(cells):
        start[c + 1] += start[c]
    fill = start[:cells].copy()
    for k in range(n):
        gx = min(nx - 1, int((b[k, 0] - x0) / cell))
        gy = min(ny - 1, int((b[k, 1] - y0) / cell))
        c = gy * nx + gx
        items[fill[c]] = k
        fill[c] += 1
    return True


@njit(cache=True, error_model="numpy")
def _grid_of(b):
    """``b``'s rows bucketed by :func:`_grid` as (geo, start, items); a cell side of 0 in geo
    if they could not be."""
    geo = np.zeros(5)
    start = np.zeros(GRID_CELLS * GRID_CELLS + 1, np.int64)
    items = np.zeros(b.shape[0], np.int64)
    if not _grid(b, geo, start, items):
        geo[2] = 0.0
    return geo, start, items


@njit(cache=True, error_model="numpy")
def _nearest(x, y, b, geo, start, items):
    """Squared distance and index of the row of ``b`` nearest (x, y), first index on ties,
    ``b`` bucketed in (geo, start, items) (a finite grid; |x|, |y| ≤ GRID_MAX_COORD).

    The cells are searched in square rings around (x, y)'s cell, from the first ring that
    meets the grid, until the distance from (x, y) to the rings searched so far exceeds the
    best distance found (less a margin far above rounding): a row further out can be neither
    nearer nor as near. Δ = (x, y) − row, as in the exhaustive pass: the same squares."""
    x0, y0, cell = geo[0], geo[1], geo[2]
    nx, ny = int(geo[3]), int(geo[4])
    cx = int(math.floor((x - x0) / cell))
    cy = int(math.floor((y - y0) / cell))
    margin = 1e-9 * (1.0 + abs(x) + abs(y) + abs(x0) + abs(y0) + cell)
    best = np.inf
    bj = b.shape[0]
    r = max(0, -cx, cx - (nx - 1), -cy, cy - (ny - 1))
    while True:
        for gy in range(max(cy - r, 0), min(cy + r, ny - 1) + 1):
            whole_row = gy == cy - r or gy == cy + r
            gx, gx_end = max(cx - r, 0), min(cx + r, nx - 1)
            while gx <= gx_end:
                c = gy * nx + gx
                for s in range(start[c], start[c + 1]):
                    k = items[s]
                    dx = x - b[k, 0]
                    dy = y - b[k, 1]
                    dd = dx * dx + dy * dy
                    if dd < best or (dd == best and k < bj):
                        best = dd
                        bj = k
                if whole_row or gx >= cx + r:
                    gx += 1
                else:
                    gx = cx + r  # a ring's inner rows: only its two side cells
        if cx - r <= 0 and cy - r <= 0 and cx + r >= nx - 1 and cy + r >= ny - 1:
            break  # every cell searched
        gap = min(x - (x0 + (cx - r) * cell), x0 + (cx + r + 1) * cell - x,
                  y - (y0 + (cy - r) * cell), y0 + (cy + r + 1) * cell - y) - margin
        if gap > 0.0 and gap * gap > best:
            break
        r += 1
    return best, bj


@njit(cache=True, error_model="numpy")
def _nearest_rows(a, b, grid, d, j):
    """:func:`_nearest` of each row of ``a`` among the rows of ``b`` (bucketed in ``grid``)."""
    geo, start, items = grid
    for i in range(a.shape[0]):
        d[i], j[i] = _nearest(a[i, 0], a[i, 1], b, geo, start, items)


@njit(cache=True, error_model="numpy")
def _nearest_both(mp, targets, d1, j1, d2, i2, tgrid, pgrid):
    """Squared distance and index of each point's nearest target (d1, j1) and of each target's
    nearest point (d2, i2), first index on ties. ``tgrid``: the targets' grid
    (:func:`_grid_of`); ``pgrid``: the same arrays for the points', bucketed here."""
    geo_p, start_p, items_p = pgrid
    if tgrid[0][2] <= 0.0 or not _grid(mp, geo_p, start_p, items_p):
        _nearest_both_all(mp, targets, d1, j1, d2, i2)
        return
    _nearest_rows(mp, targets, tgrid, d1, j1)
    _nearest_rows(targets, mp, pgrid, d2, i2)  # Δ = target − point: the same squares


@njit(cache=True, error_model="numpy")
def nearest_squared(points, targets):
    """(True, each point's squared distance to its nearest target), by the grid search; (False,
    nothing) if the points or targets cannot be searched so (not finite, absurdly far out, or
    none): the caller then takes every pair (``skeleton.nearest_distances``)."""
    tgrid = _grid_of(targets)
    geo, start, items = tgrid
    out = np.empty(points.shape[0])
    if geo[2] <= 0.0:
        return False, out
    for i in range(points.shape[0]):
        x, y = points[i, 0], points[i, 1]
        if not _searchable(x, y):
            return False, out
        out[i] = _nearest(x, y, targets, geo, start, items)[0]
    return True, out


@njit(cache=True, error_model="numpy")
def nearest_squared_both(points, targets):
    """(True, :func:`nearest_squared` of points to targets, and of targets to points); (False,
    …) as there."""
    ok, d1 = nearest_squared(points, targets)
    if not ok:
        return False, d1, d1
    ok, d2 = nearest_squared(targets, points)
    return ok, d1, d2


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
    _nearest_both(points, targets, d1, j1, d2, i2, _grid_of(targets), _grid_of(points))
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
    tgrid, pgrid = _grid_of(targets), _grid_of(points)
    m = start.copy()
    made = 0
    for _ in range(iterations):
        made += 1
        _apply(m, points, mp)
        _nearest_both(mp, targets, d1, j1, d2, i2, tgrid, pgrid)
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
    geo, start, items = _grid_of(targets)
    tx = 0.0
    ty = 0.0
    for _ in range(iterations):
        sw = sx = sy = 0.0
        for i in range(n1):
            x = points[i, 0] + tx
            y = points[i, 1] + ty
            if geo[2] > 0.0 and _searchable(x, y):
                best, bj = _nearest(x, y, targets, geo, start, items)
            else:
                best, bj = _nearest_all(x, y, targets)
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
