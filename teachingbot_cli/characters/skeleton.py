"""From a binary ink image to centre lines: thinning, the skeleton graph, paths, resampling.

``cv2.ximgproc.thinning`` is not part of ``opencv-python-headless`` and scikit-image is not a
dependency, so the two classic parallel thinning algorithms are written here with a lookup
table over the 8-neighbourhood (each sub-iteration is a handful of whole-array numpy
operations):

- **Guo–Hall** (Guo & Hall 1989, "Parallel thinning with two-subiteration algorithms"),
  the default: it keeps diagonal strokes one pixel thin without the staircase bias of
- **Zhang–Suen** (Zhang & Suen 1984), which is what OpenCV's ``ximgproc`` implements.

Neighbours are numbered clockwise from north as in both papers::

    p9 p2 p3
    p8 p1 p4
    p7 p6 p5

The skeleton becomes a graph (8-neighbour adjacency, edge length 1 or √2) whose nodes are the
skeleton pixels; a path through it is a pixel chain, which is turned into a smooth curve
sampled uniformly in arc length.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache, cached_property
from typing import Literal

import numpy as np

from teachingbot_cli.characters.graph import Graph, walk_back
from teachingbot_cli.filters import gaussian_1d

Thinning = Literal["guo_hall", "zhang_suen"]

# (row, col) offsets of p2..p9
_OFFSETS = ((-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1))


def _bits(code: int) -> list[int]:
    """p2..p9 of an 8-bit neighbourhood code (bit k ↔ p(k+2))."""
    return [(code >> k) & 1 for k in range(8)]


@cache
def _lut(method: Thinning, sub: int) -> np.ndarray:
    """Deletion table of one sub-iteration: ``lut[code]`` is True if p1 is removed."""
    table = np.zeros(256, dtype=bool)
    for code in range(256):
        p2, p3, p4, p5, p6, p7, p8, p9 = _bits(code)
        if method == "guo_hall":
            c = ((not p2) and (p3 or p4)) + ((not p4) and (p5 or p6)) \
                + ((not p6) and (p7 or p8)) + ((not p8) and (p9 or p2))
            n1 = (p9 or p2) + (p3 or p4) + (p5 or p6) + (p7 or p8)
            n2 = (p2 or p3) + (p4 or p5) + (p6 or p7) + (p8 or p9)
            n = min(n1, n2)
            m = ((p2 or p3 or not p5) and p4) if sub == 0 else ((p6 or p7 or not p9) and p8)
            table[code] = c == 1 and 2 <= n <= 3 and not m
        else:
            seq = [p2, p3, p4, p5, p6, p7, p8, p9, p2]
            a = sum(1 for x, y in zip(seq, seq[1:], strict=False) if x == 0 and y == 1)
            b = p2 + p3 + p4 + p5 + p6 + p7 + p8 + p9
            if sub == 0:
                m = p2 * p4 * p6 == 0 and p4 * p6 * p8 == 0
            else:
                m = p2 * p4 * p8 == 0 and p2 * p6 * p8 == 0
            table[code] = 2 <= b <= 6 and a == 1 and m
    return table


def _codes(img: np.ndarray) -> np.ndarray:
    p = np.pad(img, 1)
    h, w = img.shape
    code = np.zeros((h, w), dtype=np.uint8)
    for k, (dr, dc) in enumerate(_OFFSETS):
        code |= p[1 + dr:1 + dr + h, 1 + dc:1 + dc + w] << k
    return code


def thin(mask: np.ndarray, method: Thinning = "guo_hall", max_iter: int = 1000) -> np.ndarray:
    """One-pixel-wide skeleton of a boolean mask, same topology (Guo–Hall or Zhang–Suen).

    Each sub-iteration reads every pixel's neighbourhood code (:func:`_codes`) through a
    3×3 filter of the code's bit weights and the deletion table through a lookup, on the
    mask's bounding box only: a pixel's fate depends on its neighbours alone, and outside
    the box there is nothing, so the skeleton is the same, pixel for pixel."""
    import cv2

    if method not in ("guo_hall", "zhang_suen"):
        raise ValueError(f"unknown thinning method {method!r}")
    full = np.ascontiguousarray(mask, dtype=np.uint8) & 1
    x, y, w, h = cv2.boundingRect(full)
    out = np.zeros(full.shape, bool)
    if w == 0:
        return out
    img = full[y:y + h, x:x + w].copy()
    weights = np.zeros((3, 3), np.float32)  # bit k ↔ p(k+2), as in _codes
    for k, (dr, dc) in enumerate(_OFFSETS):
        weights[1 + dr, 1 + dc] = 1 << k
    luts = tuple(_lut(method, sub).astype(np.uint8) for sub in (0, 1))
    for _ in range(max_iter):
        changed = False
        for lut in luts:
            code = cv2.filter2D(img, -1, weights, borderType=cv2.BORDER_CONSTANT)
            delete = cv2.LUT(code, lut)
            delete &= img
            if delete.any():
                img -= delete
                changed = True
        if not changed:
            break
    out[y:y + h, x:x + w] = img > 0
    return out


def binarise(image: np.ndarray, threshold: int = 128) -> np.ndarray:
    """Ink mask of a paper-255/ink-0 uint8 image: ink where darker than ``threshold``."""
    return np.asarray(image) < threshold


@dataclass(frozen=True)
class SkeletonGraph:
    """Skeleton pixels as graph nodes. ``rc[i]`` is node i's (row, col); ``uv`` its pixel
    centre in the page frame, ``(col + ½, row + ½)``; ``adjacency`` the undirected graph of
    edge lengths (1 or √2), each edge held both ways."""

    rc: np.ndarray
    adjacency: Graph
    shape: tuple[int, int]

    @cached_property
    def uv(self) -> np.ndarray:
        """Made once (read-only: every user shares it)."""
        uv = self.rc[:, ::-1].astype(float) + 0.5
        uv.setflags(write=False)
        return uv

    @property
    def n(self) -> int:
        return len(self.rc)

    def degrees(self) -> np.ndarray:
        return self.adjacency.degrees()


def skeleton_graph(skeleton: np.ndarray) -> SkeletonGraph:
    """The 8-neighbour graph of a skeleton image."""
    skel = np.asarray(skeleton, dtype=bool)
    h, w = skel.shape
    index = -np.ones((h, w), dtype=np.int64)
    rc = np.argwhere(skel)
    index[rc[:, 0], rc[:, 1]] = np.arange(len(rc))
    rows, cols, lens = [], [], []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        r0, r1 = 0, h - dr
        c0, c1 = max(0, -dc), w - max(0, dc)
        a = index[r0:r1, c0:c1]
        b = index[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
        both = (a >= 0) & (b >= 0)
        rows.append(a[both])
        cols.append(b[both])
        lens.append(np.full(int(both.sum()), np.hypot(dr, dc)))
    r = np.concatenate(rows) if rows else np.zeros(0, np.int64)
    c = np.concatenate(cols) if cols else np.zeros(0, np.int64)
    d = np.concatenate(lens) if lens else np.zeros(0)
    adj = Graph.from_edges(np.r_[r, c], np.r_[c, r], np.r_[d, d], len(rc))
    return SkeletonGraph(rc, adj, (h, w))


def path_between(graph: SkeletonGraph, start: int, end: int) -> np.ndarray:
    """Node indices of a shortest path from ``start`` to ``end`` (empty if unconnected)."""
    _, pred = graph.adjacency.dijkstra(start)
    return walk_back(pred, start, end)


def longest_path(graph: SkeletonGraph) -> np.ndarray:
    """Node indices of the skeleton's longest geodesic (its "diameter"), on the largest
    connected piece, by a double sweep: the node farthest from any node is one end of the
    diameter of a tree; the node farthest from it is the other. Spurs (short side branches left
    by thinning at stroke ends and corners) are thereby dropped. On a skeleton with small loops
    the sweep still returns a long simple path, which is what a stroke's centre line is."""
    if graph.n == 0:
        return np.zeros(0, dtype=np.int64)
    if graph.n == 1:
        return np.zeros(1, dtype=np.int64)
    _, labels = graph.adjacency.components()
    biggest = np.bincount(labels).argmax()
    seed = int(np.flatnonzero(labels == biggest)[0])
    d0, _ = graph.adjacency.dijkstra(seed)
    a = int(np.argmax(np.where(np.isfinite(d0), d0, -1)))
    d1, pred = graph.adjacency.dijkstra(a)
    b = int(np.argmax(np.where(np.isfinite(d1), d1, -1)))
    return walk_back(pred, a, b)


def arc_length(points: np.ndarray) -> np.ndarray:
    """Cumulative arc length along a polyline, starting at 0."""
    p = np.asarray(points, float)
    if len(p) < 2:
        return np.zeros(len(p))
    # the segments' lengths as np.linalg.norm(np.diff(p, axis=0), axis=1) makes them (the
    # squares summed along the row, then the root), summed up into the array's tail
    d = p[1:] - p[:-1]
    d *= d
    out = np.empty(len(p))
    out[0] = 0.0
    np.cumsum(np.sqrt(np.add.reduce(d, axis=1)), out=out[1:])
    return out


def resample(points: np.ndarray, n: int) -> np.ndarray:
    """``n`` points uniformly spaced in arc length along a polyline, ends kept."""
    p = np.asarray(points, float).reshape(-1, 2)
    if n < 1:
        raise ValueError("resample needs n >= 1")
    s = arc_length(p)
    if len(p) == 1 or s[-1] <= 0:
        return np.repeat(p[:1], n, axis=0)
    keep = np.empty(len(s), bool)
    keep[0] = True
    np.greater(s[1:] - s[:-1], 1e-12, out=keep[1:])
    if not keep.all():
        p, s = p[keep], s[keep]
    t = np.linspace(0.0, s[-1], n)
    out = np.empty((n, 2))
    out[:, 0] = np.interp(t, s, p[:, 0])
    out[:, 1] = np.interp(t, s, p[:, 1])
    return out


def smooth(points: np.ndarray, sigma_px: float, step_px: float = 0.25) -> np.ndarray:
    """Gaussian smoothing along arc length (σ in pixels of arc), ends kept in place.

    A pixel chain is a staircase; the smoothing removes the ½-px steps. The ends are padded by
    point reflection (2·p₀ − p_k), which keeps the curve's position and tangent at its ends
    instead of pulling them inwards as plain reflection would.
    """
    p = np.asarray(points, float).reshape(-1, 2)
    length = arc_length(p)[-1] if len(p) > 1 else 0.0
    if sigma_px <= 0 or length <= 0:
        return p
    n = max(int(np.ceil(length / step_px)) + 1, 3)
    dense = resample(p, n)
    sigma = sigma_px / (length / (n - 1))
    pad = min(int(np.ceil(4 * sigma)), n - 1)
    head = 2 * dense[0] - dense[pad:0:-1]
    tail = 2 * dense[-1] - dense[-2:-pad - 2:-1]
    ext = np.concatenate([head, dense, tail], axis=0)
    return gaussian_1d(ext, sigma)[pad:pad + n]


def polyline_length(points: np.ndarray) -> float:
    return float(arc_length(points)[-1]) if len(points) > 1 else 0.0


def pairwise_distances(points: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Euclidean distances, ``(len(points), len(targets))``, of 2-D points.

    ``√(Δx² + Δy²)`` in that order, bit for bit what ``scipy.spatial.distance.cdist`` and
    ``cKDTree.query`` return (a test compares them); numpy alone, so that reading a photo does
    not import ``scipy.spatial`` (a tenth of a second of the command's start-up).
    """
    p = np.asarray(points, float).reshape(-1, 2)
    t = np.asarray(targets, float).reshape(-1, 2)
    return np.sqrt(_squared_distances(p, t))


def _squared_distances(p: np.ndarray, t: np.ndarray) -> np.ndarray:
    dx = p[:, 0, None] - t[None, :, 0]
    dy = p[:, 1, None] - t[None, :, 1]
    dx *= dx
    dy *= dy
    dx += dy
    return dx


_NEAREST_BLOCK = 1 << 18  # point-target pairs per block: bounded memory, cache-sized work


def _compiled():
    """The registration's compiled loops where numba is loaded already (the study's process),
    else None: ``register._compiled``. Their grid search gives the exhaustive search's least
    squared distances bit for bit (the same differences squared and summed)."""
    from teachingbot_cli.characters import register

    return register._compiled()


def nearest_distances(points: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Distance from each point to the nearest of ``targets`` (2-D; exhaustive, in blocks).

    The skeletons and strokes compared here have hundreds of points, so the exhaustive search
    costs what a KD-tree's construction and query do; the result is bit for bit
    ``cKDTree(targets).query(points)[0]``. Where numba is loaded, the registration's compiled
    grid search finds the same distances in about a fifth of the time (:func:`_compiled`).
    """
    p = np.asarray(points, float).reshape(-1, 2)
    t = np.asarray(targets, float).reshape(-1, 2)
    if len(t) == 0:
        return np.full(len(p), np.inf)
    kernel = _compiled()
    if kernel is not None and len(p):
        ok, sq = kernel.nearest_squared(np.ascontiguousarray(p), np.ascontiguousarray(t))
        if ok:
            return np.sqrt(sq, out=sq)
    out = np.empty(len(p))
    step = max(1, _NEAREST_BLOCK // len(t))
    for i in range(0, len(p), step):
        out[i:i + step] = _squared_distances(p[i:i + step], t).min(axis=1)
    return np.sqrt(out, out=out)


def nearest_both(points: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(nearest_distances(points, targets), nearest_distances(targets, points))`` from one
    matrix of squared distances (its rows' and its columns' least; Δ² is the same whichever
    way the difference is taken), when that matrix fits in one of ``nearest_distances``'
    blocks."""
    p = np.asarray(points, float).reshape(-1, 2)
    t = np.asarray(targets, float).reshape(-1, 2)
    kernel = _compiled() if len(p) and len(t) else None
    if kernel is not None:
        ok, d1, d2 = kernel.nearest_squared_both(np.ascontiguousarray(p),
                                                 np.ascontiguousarray(t))
        if ok:
            return np.sqrt(d1, out=d1), np.sqrt(d2, out=d2)
    if len(p) == 0 or len(t) == 0 or len(p) * len(t) > _NEAREST_BLOCK:
        return nearest_distances(p, t), nearest_distances(t, p)
    sq = _squared_distances(p, t)
    return np.sqrt(sq.min(axis=1)), np.sqrt(sq.min(axis=0))


def concat(strokes: Sequence[np.ndarray]) -> np.ndarray:
    return np.concatenate([np.asarray(s, float).reshape(-1, 2) for s in strokes], axis=0)


def heading(points: np.ndarray, length: float) -> np.ndarray:
    """Unit vector from ``points[0]`` to the point ``length`` px along the polyline."""
    s = arc_length(points)
    k = min(int(np.searchsorted(s, length)), len(points) - 1)
    v = points[k] - points[0]
    n = float(np.linalg.norm(v))
    return v / n if n > 0 else v


def _turn_deg(incoming: np.ndarray, outgoing: np.ndarray) -> float:
    """0° when ``outgoing`` continues straight on from the interior direction ``incoming``."""
    return float(np.degrees(np.arccos(np.clip(-np.dot(incoming, outgoing), -1.0, 1.0))))


def straighten_ends(graph: SkeletonGraph, path: np.ndarray, radius: np.ndarray,
                    foot_ratio: float = 2.0, min_turn_deg: float = 30.0,
                    sibling_ratio: float = 0.6) -> np.ndarray:
    """Replace a short sharp end turn of the longest path by the straight branch beside it.

    At a blunt stroke end the brush leaves a small "foot" (e.g. the bottom of 横折 in 日):
    thinning turns it into a fork of two short branches, and the longest path takes whichever
    is longer — often the foot, which bends away by ~90°. A real hook (钩) is longer than twice
    the local half-width ``r_J`` at the fork, a foot is not. So an end branch of length
    ``ℓ_a ≤ foot_ratio·r_J`` that turns at least ``min_turn_deg`` more than a sibling branch of
    length ``≥ sibling_ratio·ℓ_a`` is swapped for that sibling. ``radius`` is the distance
    transform of the stroke mask (px).
    """
    path = np.asarray(path, dtype=np.int64)
    if len(path) < 3:
        return path
    ends = np.flatnonzero(graph.degrees() == 1)
    uv = graph.uv
    for _side in (0, 1):
        a, b = int(path[0]), int(path[-1])
        _, pred = graph.adjacency.dijkstra(b)
        position = {int(n): k for k, n in enumerate(path)}
        best: tuple[float, np.ndarray] | None = None
        for e in ends:
            if e in (a, b) or (pred[e] < 0):
                continue
            q = walk_back(pred, b, int(e))  # b … J … e
            on_path = [k for k, nd in enumerate(q) if int(nd) in position]
            jq = on_path[-1]
            jp = position[int(q[jq])]
            r_j = float(radius[tuple(graph.rc[q[jq]])])
            tip = uv[path[:jp + 1]][::-1]  # J → a
            sibling = uv[q[jq:]]  # J → e
            la, le = polyline_length(tip), polyline_length(sibling)
            if la <= 0 or la > foot_ratio * r_j or le < sibling_ratio * la:
                continue
            inward = heading(uv[path[jp:]], 2 * r_j)
            turn_a = _turn_deg(inward, heading(tip, min(la, 2 * r_j)))
            turn_e = _turn_deg(inward, heading(sibling, min(le, 2 * r_j)))
            if turn_a - turn_e >= min_turn_deg and (best is None or turn_e < best[0]):
                best = (turn_e, q[::-1])
        if best is not None:
            path = best[1]
        path = path[::-1]
    return path


def extend_to_ink_edge(points: np.ndarray, mask: np.ndarray, margin_px: float,
                       tangent_px: float = 3.0, step_px: float = 0.25,
                       max_px: float | tuple[float, float] = 12.0) -> np.ndarray:
    """Prolong both ends along their tangent to ``margin_px`` short of the ink's edge.

    Thinning eats into stroke ends (a blunt end of half-width r loses about r); the data's
    medians end ~1.5 px inside the outline at S = 128 (measured on 100 random characters), so
    the centre line is marched outwards along its end tangent until it leaves the ink, then
    pulled back by ``margin_px``. ``max_px`` caps the march, for both ends or per end
    (head, tail); 0 leaves that end alone.
    """
    p = np.asarray(points, float)
    if len(p) < 2:
        return p
    h, w = mask.shape

    def inside(x: np.ndarray) -> bool:
        c, r = int(np.floor(x[0])), int(np.floor(x[1]))
        return 0 <= r < h and 0 <= c < w and bool(mask[r, c])

    def reach(end: np.ndarray, direction: np.ndarray, limit: float) -> np.ndarray:
        k = 0
        while (k + 1) * step_px <= limit and inside(end + direction * (k + 1) * step_px):
            k += 1
        length = k * step_px - margin_px
        if length <= 0:
            return np.zeros((0, 2))
        n = max(int(np.ceil(length / 0.5)), 1)
        return end + direction * np.linspace(0, length, n + 1)[1:, None]

    head_dir = -heading(p, tangent_px)
    tail_dir = -heading(p[::-1], tangent_px)
    head_max, tail_max = (max_px, max_px) if np.isscalar(max_px) else max_px
    head = reach(p[0], head_dir, float(head_max))[::-1]
    tail = reach(p[-1], tail_dir, float(tail_max))
    return np.concatenate([head, p, tail], axis=0)
