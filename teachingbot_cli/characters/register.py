"""Registering the reference waypoints onto a learner's skeleton (2-D affine ICP).

A learner writes the character somewhat rotated, scaled, sheared and shifted; the stroke search
of :mod:`~teachingbot_cli.characters.segment` needs the reference strokes laid over the writing
first. The registration is an iterative closest point fit of an affine map ``x ↦ A x + t``:

- start from the identity and from the map of the reference's ink box onto the writing's ink
  box, keep whichever ends with the smaller residual;
- each iteration pairs every mapped reference waypoint with its nearest skeleton pixel *and*
  every skeleton pixel with its nearest mapped waypoint (symmetric, so neither a missing nor an
  extra stroke can pull the map alone), weights the pairs robustly (:func:`icp`) and solves the
  weighted least squares for (A, t) (:func:`_fit`);
- the fit is scored by the capped symmetric chamfer distance (:func:`chamfer`), which, unlike
  a trimmed residual, still sees a reference stroke that overhangs the ink.

Nearest neighbours are found by brute force over all point–pixel pairs (the sets are a few
hundred points), ties going to the lowest index. In a process that has numba loaded (the
study's) the loops run compiled (:mod:`~teachingbot_cli.characters.icp_kernel`), elsewhere (a
single photo) as the numpy functions here; the two differ by float rounding only.

The fitted map is "implausible" when it scales by less than ½ or more than 2, stretches one
axis against the other by more than ``MAX_ANISOTROPY`` or rotates by more than
``MAX_ROTATION_DEG``: then the strokes found under it are all doubtful.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from teachingbot_cli.characters.types import Waypoints
from teachingbot_cli.jit_cache import optional_kernels

ITERATIONS = 40
CAUCHY_PX = 3.0
CHAMFER_CAP_PX = 8.0
MAX_ANISOTROPY = 1.6
MAX_ROTATION_DEG = 25.0
RIDGE = 0.05
PRUNE_RATIO = 1.5
TOLERANCE = 1e-4  # ICP stops when no entry of the map moves by more
SHIFT_TOLERANCE = 1e-3  # px: a stroke's shift stops when its step is shorter


@dataclass(frozen=True)
class Registration:
    matrix: np.ndarray  # 2×3 affine, reference px → writing px
    residual_px: float  # capped symmetric chamfer distance after the fit
    implausible: str  # why the map is not believable, or ""


def apply(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Map (…, 2) points by a 2×3 affine."""
    p = np.asarray(points, float)
    return p @ matrix[:, :2].T + matrix[:, 2]


def box_map(src: tuple[float, float, float, float],
            dst: tuple[float, float, float, float]) -> np.ndarray:
    """The axis-aligned affine that maps box ``src`` onto box ``dst`` (u0, v0, u1, v1).

    A box thinner than 1/8 of its other side (一, 丨) is scaled by the other side's factor,
    so that a flat character is not squashed or blown up along its thin axis.
    """
    sw, sh = src[2] - src[0], src[3] - src[1]
    dw, dh = dst[2] - dst[0], dst[3] - dst[1]
    kx = dw / sw if sw > 0 else 1.0
    ky = dh / sh if sh > 0 else 1.0
    if sh < sw / 8:
        ky = kx
    if sw < sh / 8:
        kx = ky
    sc = np.array([(src[0] + src[2]) / 2, (src[1] + src[3]) / 2])
    dc = np.array([(dst[0] + dst[2]) / 2, (dst[1] + dst[3]) / 2])
    a = np.diag([kx, ky])
    return np.hstack([a, (dc - a @ sc)[:, None]])


def _fit(p: np.ndarray, q: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted least-squares affine q ≈ A p + t, held towards the best similarity map.

    With centred points P, Q and the weighted Procrustes similarity S = s·R (Umeyama),
    ``A = (Σ w Q Pᵀ + λ S)(Σ w P Pᵀ + λ I)⁻¹`` minimises Σ w‖A P − Q‖² + λ‖A − S‖²; with
    λ = ``RIDGE`` × the mean per-axis spread this leaves a well-spread character free to shear
    and stretch, and stops a one-dimensional one (一, 丨) from collapsing along its thin axis,
    where the data say nothing.

    In the plane S has a closed form: with C = Σ w Q Pᵀ, the rotation R maximising tr(Rᵀ C)
    (Umeyama's, a reflection excluded) has cos, sin ∝ (C₀₀ + C₁₁, C₁₀ − C₀₁) and the maximum
    s·tr(Σ w P Pᵀ) is their norm, so ``S = [[a, −b], [b, a]] / tr(Σ w P Pᵀ)`` with
    a = C₀₀ + C₁₁, b = C₁₀ − C₀₁ — no SVD (the same S as the SVD's U·diag(1, ±1)·Vᵀ scaled).
    """
    w = w / w.sum()
    pm, qm = w @ p, w @ q
    pc, qc = p - pm, q - qm
    wp = pc * w[:, None]
    cross = qc.T @ wp  # Σ w Q Pᵀ
    spread = pc.T @ wp  # Σ w P Pᵀ
    tr = spread[0, 0] + spread[1, 1]
    k = 1.0 / max(tr, 1e-12)
    a_, b_ = (cross[0, 0] + cross[1, 1]) * k, (cross[1, 0] - cross[0, 1]) * k
    lam = RIDGE * tr / 2
    num = cross + lam * np.array([[a_, -b_], [b_, a_]])
    s01 = spread[0, 1]
    b00, b11 = spread[0, 0] + lam, spread[1, 1] + lam
    inv = np.array([[b11, -s01], [-s01, b00]]) / (b00 * b11 - s01 * s01)
    a = num @ inv
    out = np.empty((2, 3))
    out[:, :2] = a
    out[:, 2] = qm - a @ pm
    return out


def _pair_buffers(n_points: int, n_targets: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Work arrays for :func:`_nearest` between ``n_points`` and ``n_targets`` points, for a
    loop that pairs sets of these sizes again and again (fresh arrays of this size cost the
    memory's first touch every time)."""
    return (np.empty((n_points, n_targets)), np.empty((n_points, n_targets)),
            np.empty((n_targets, n_points)))


def _nearest(points: np.ndarray, targets: np.ndarray,
             buffers: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Brute-force nearest neighbours both ways: the distance and index of each point's nearest
    target, and of each target's nearest point (first index on ties). The sets here are a few
    hundred points, where one pass over all pairs is quicker than building a k-d tree.
    ``buffers`` (:func:`_pair_buffers` of these sizes) are used as work arrays."""
    if buffers is None:
        buffers = _pair_buffers(len(points), len(targets))
    dd, dy, dd_t = buffers
    # the differences points − targets, each row filled with its point first (the same
    # numbers as np.subtract.outer, in less time)
    dd[...] = points[:, 0:1]
    dy[...] = points[:, 1:2]
    dd -= np.ascontiguousarray(targets[:, 0])
    dy -= np.ascontiguousarray(targets[:, 1])
    dd *= dd
    dy *= dy
    dd += dy
    j = dd.argmin(axis=1)
    np.copyto(dd_t, dd.T)
    i = dd_t.argmin(axis=1)
    return (np.sqrt(dd[np.arange(len(points)), j]), j,
            np.sqrt(dd[i, np.arange(len(targets))]), i)


def _compiled():
    """:mod:`.icp_kernel` if numba is loaded already (and compiling), else None.

    The study's process has numba loaded for its 1 kHz kernels, and there the compiled loops
    make the 270 registrations of a session cheap; a single photo (``tb characters extract``)
    would spend more on importing numba than it saves, so it runs the numpy functions here.
    The two differ by float rounding only (tests/characters/test_register.py)."""
    return optional_kernels("teachingbot_cli.characters.icp_kernel")


def _points(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float).reshape(-1, 2)


def chamfer(points: np.ndarray, targets: np.ndarray, cap: float = CHAMFER_CAP_PX) -> float:
    """Symmetric mean nearest distance, each distance capped at ``cap`` px (the fit score)."""
    points, targets = _points(points), _points(targets)
    kernel = _compiled()
    if kernel is not None:
        return float(kernel.chamfer(points, targets, float(cap)))
    d1, _, d2, _ = _nearest(points, targets)
    return float(0.5 * (np.minimum(d1, cap).mean() + np.minimum(d2, cap).mean()))


def icp(points: np.ndarray, targets: np.ndarray, start: np.ndarray,
        iterations: int = ITERATIONS) -> Registration:
    """Robust symmetric affine ICP of ``points`` onto ``targets`` from the map ``start``.

    Pairs are weighted by the Cauchy weight 1/(1 + (d/c)²), c = ``CAUCHY_PX``: near pairs
    count fully, far ones (a missing or an extra stroke) little but not nothing, so that an
    overhanging stroke end is still drawn in. Both pairing directions get the same total
    weight. It stops after ``iterations`` or when no entry of the map moves by ``TOLERANCE``.
    """
    points, targets = _points(points), _points(targets)
    m = np.array(start, dtype=float).reshape(2, 3)
    kernel = _compiled()
    if kernel is not None:
        m, _ = kernel.icp(points, targets, m, iterations, CAUCHY_PX, RIDGE, TOLERANCE)
        return _registration(m, points, targets)
    cat = np.concatenate
    buffers = _pair_buffers(len(points), len(targets))
    for _ in range(iterations):
        d1, j1, d2, i2 = _nearest(apply(m, points), targets, buffers)
        w1 = 1.0 / (1.0 + (d1 / CAUCHY_PX) ** 2) / len(points)
        w2 = 1.0 / (1.0 + (d2 / CAUCHY_PX) ** 2) / len(targets)
        new = _fit(cat((points, points[i2])), cat((targets[j1], targets)), cat((w1, w2)))
        delta = np.abs(new - m).max()
        m = new
        if not np.isfinite(m).all() or delta < TOLERANCE:  # broken down (it stays so), or done
            break
    return _registration(m, points, targets)


def _registration(m: np.ndarray, points: np.ndarray, targets: np.ndarray) -> Registration:
    residual = chamfer(apply(m, points), targets) if np.isfinite(m).all() else np.inf
    return Registration(m, residual, _implausible(m))


def _implausible(m: np.ndarray) -> str:
    a = m[:, :2]
    if not np.isfinite(m).all():
        return "the reference could not be registered to the writing"
    u, s, vt = np.linalg.svd(a)
    rot = u @ vt
    angle = float(np.degrees(np.arctan2(rot[1, 0], rot[0, 0])))
    if np.linalg.det(a) <= 0:
        return "the registration mirrors the reference (is the writing mirrored?)"
    if s.min() < 0.5 or s.max() > 2.0:
        return f"the registration scales the reference by {s.min():.2f}–{s.max():.2f}"
    if s.max() / s.min() > MAX_ANISOTROPY:
        return f"the registration stretches the reference {s.max() / s.min():.1f}-fold"
    if abs(angle) > MAX_ROTATION_DEG:
        return f"the registration rotates the reference by {angle:.0f}°"
    return ""


def register_to_skeleton(reference: Waypoints, skeleton_uv: np.ndarray,
                         reference_box: tuple[float, float, float, float],
                         writing_box: tuple[float, float, float, float],
                         prune_starts: bool = False) -> Registration:
    """Best of identity- and box-started ICP of the reference waypoints onto the skeleton.

    With ``prune_starts`` a start whose capped chamfer is more than ``PRUNE_RATIO`` times the
    other's is not iterated (the photo pipeline: it halves the cost; the simulated study keeps
    both)."""
    points = reference.concatenated()
    if len(skeleton_uv) < 3:
        return Registration(np.hstack([np.eye(2), np.zeros((2, 1))]), np.inf,
                            "the writing has too little ink to register the reference")
    starts = [np.hstack([np.eye(2), np.zeros((2, 1))]), box_map(reference_box, writing_box)]
    if prune_starts:
        score = [chamfer(apply(s, points), skeleton_uv) for s in starts]
        lo = int(np.argmin(score))
        if score[1 - lo] > PRUNE_RATIO * score[lo]:
            starts = [starts[lo]]
    fits = [icp(points, skeleton_uv, s) for s in starts]
    return min(fits, key=lambda r: (bool(r.implausible), r.residual_px))


def shift_stroke(stroke: np.ndarray, targets: np.ndarray, max_shift_px: float,
                 cauchy_px: float = CAUCHY_PX, iterations: int = 15) -> np.ndarray:
    """One registered stroke moved by the translation that best lays it on ``targets``.

    A learner misplaces single strokes (a 撇 started too far left, a middle 横 too high) in
    ways one affine map of the whole character cannot follow. Each stroke is therefore shifted
    on its own — robust (Cauchy-weighted) nearest-point translation, at most ``max_shift_px``,
    so that it cannot jump onto a parallel stroke further away than that.
    """
    pts, targets = _points(stroke), _points(targets)
    kernel = _compiled()
    if kernel is not None:
        tx, ty = kernel.shift(pts, targets, float(max_shift_px), float(cauchy_px), iterations,
                              SHIFT_TOLERANCE)
        return pts + np.array([tx, ty])
    t = np.zeros(2)
    buffers = _pair_buffers(len(pts), len(targets))
    for _ in range(iterations):
        d, j, _, _ = _nearest(pts + t, targets, buffers)
        w = 1.0 / (1.0 + (d / cauchy_px) ** 2)
        step = (w[:, None] * (targets[j] - (pts + t))).sum(axis=0) / w.sum()
        t = t + step
        n = float(np.linalg.norm(t))
        if n > max_shift_px:
            t *= max_shift_px / n
        if float(np.linalg.norm(step)) < SHIFT_TOLERANCE:
            break
    return pts + t
