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

The fitted map is "implausible" when it scales by less than ½ or more than 2, stretches one
axis against the other by more than ``MAX_ANISOTROPY`` or rotates by more than
``MAX_ROTATION_DEG``: then the strokes found under it are all doubtful.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from teachingbot_cli.characters.types import Waypoints

ITERATIONS = 40
CAUCHY_PX = 3.0
CHAMFER_CAP_PX = 8.0
MAX_ANISOTROPY = 1.6
MAX_ROTATION_DEG = 25.0
RIDGE = 0.05
PRUNE_RATIO = 1.5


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
    """
    w = w / w.sum()
    pm, qm = w @ p, w @ q
    pc, qc = p - pm, q - qm
    cross = (qc * w[:, None]).T @ pc  # Σ w Q Pᵀ
    spread = (pc * w[:, None]).T @ pc  # Σ w P Pᵀ
    u, sig, vt = np.linalg.svd(cross)
    r = u @ vt  # orthogonal: det = ±1, so the sign of the 2×2 formula is exact
    flip = -1.0 if r[0, 0] * r[1, 1] - r[0, 1] * r[1, 0] < 0 else 1.0
    d = np.diag([1.0, flip])
    rot = u @ d @ vt
    scale = float((sig[0] + sig[1] * flip) / max(np.trace(spread), 1e-12))
    sim = scale * rot
    lam = RIDGE * np.trace(spread) / 2
    a = (cross + lam * sim) @ np.linalg.inv(spread + lam * np.eye(2))
    return np.hstack([a, (qm - a @ pm)[:, None]])


def chamfer(points: np.ndarray, targets: np.ndarray, cap: float = CHAMFER_CAP_PX) -> float:
    """Symmetric mean nearest distance, each distance capped at ``cap`` px (the fit score)."""
    from scipy.spatial import cKDTree

    d1, _ = cKDTree(targets).query(points)
    d2, _ = cKDTree(points).query(targets)
    return float(0.5 * (np.minimum(d1, cap).mean() + np.minimum(d2, cap).mean()))


def icp(points: np.ndarray, targets: np.ndarray, start: np.ndarray,
        iterations: int = ITERATIONS) -> Registration:
    """Robust symmetric affine ICP of ``points`` onto ``targets`` from the map ``start``.

    Pairs are weighted by the Cauchy weight 1/(1 + (d/c)²), c = ``CAUCHY_PX``: near pairs
    count fully, far ones (a missing or an extra stroke) little but not nothing, so that an
    overhanging stroke end is still drawn in. Both pairing directions get the same total
    weight.
    """
    from scipy.spatial import cKDTree

    tree_q = cKDTree(targets)
    m = np.asarray(start, float).copy()
    cat = np.concatenate
    for _ in range(iterations):
        mp = apply(m, points)
        d1, j1 = tree_q.query(mp)
        d2, i2 = cKDTree(mp).query(targets)
        w1 = 1.0 / (1.0 + (d1 / CAUCHY_PX) ** 2) / len(points)
        w2 = 1.0 / (1.0 + (d2 / CAUCHY_PX) ** 2) / len(targets)
        new = _fit(cat((points, points[i2])), cat((targets[j1], targets)), cat((w1, w2)))
        done = np.abs(new - m).max() < 1e-4
        m = new
        if done:
            break
    return Registration(m, chamfer(apply(m, points), targets), _implausible(m))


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
    from scipy.spatial import cKDTree

    pts = np.asarray(stroke, float)
    dense = pts
    tree = cKDTree(targets)
    t = np.zeros(2)
    for _ in range(iterations):
        d, j = tree.query(dense + t)
        w = 1.0 / (1.0 + (d / cauchy_px) ** 2)
        step = (w[:, None] * (targets[j] - (dense + t))).sum(axis=0) / w.sum()
        t = t + step
        n = float(np.linalg.norm(t))
        if n > max_shift_px:
            t *= max_shift_px / n
        if float(np.linalg.norm(step)) < 1e-3:
            break
    return pts + t
