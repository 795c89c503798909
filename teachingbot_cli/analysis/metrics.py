"""The paper's writing metrics (§IV-D "Writing Performance") and interaction force.

All distances use the project's one DTW (:func:`teachingbot_cli.dtw.distance`, dtaidistance's
``DTW(a, b) = min_P √(Σ_{(i,j)∈P} ‖a_i − b_j‖²)``). Waypoints are :class:`Waypoints` (per stroke,
in stroke order); a metric is in the waypoints' unit — pixels of the 128×128 images for the
study's pre-test and evaluation writings (the unit is checked: written and reference must
share it). The improvement is a ratio and unit-free.

**M1 — global structure.** Translate the written character so that its centre coincides with
the reference's, then DTW between the whole characters, strokes concatenated in order::

    M1 = DTW( concat(w) − c(w) + c(r),  concat(r) )

The centre ``c`` is, by default, the **mean of all waypoints** (``centre="mean"``). Waypoints
are spaced uniformly in arc length and shared between strokes by length, so this is the
length-weighted centroid of the ink: every part of the character pulls in proportion to how
much is written there, and one over-long stroke end moves it little. ``centre="bbox"`` (the
centre of the bounding box) is the alternative; it is decided by the four extreme points.

**M2 — stroke by stroke.** Translate each written stroke so that its start coincides with the
reference stroke's start, take DTW per stroke, and combine::

    d_s = DTW( w_s − w_s[0] + r_s[0],  r_s ),   M2 = Σ_s λ_s d_s / Σ_s λ_s

with λ_s the **arc length of reference stroke s** by default (``weight="length"``: a long stroke
counts for more of the character than a dot, as it does on paper); ``"points"`` weighs by the
reference stroke's number of waypoints (≈ length when waypoints are shared by length),
``"equal"`` by 1. M2 needs one written stroke per reference stroke.

**D and improvement.** ``D`` is the mean of a metric over the L writings of one phase; the
improvement is ``(D_pre − D_eval) / D_pre × 100`` (%): positive when the evaluation writings are
closer to the reference than the pre-test ones, 100 when they match it, negative when worse.
It is undefined for ``D_pre = 0`` (a perfect pre-test): that raises rather than guess.

**Interaction force per waypoint** (over one guided writing): ``|F̂_h|`` per control tick while
the pen is down (the reference's stroke index ≥ 0; optionally also requiring pen contact); the
ticks of stroke s are spread over its n_s waypoints by phase — tick j of the stroke's T_s
ticks has phase τ_j = j/(T_s − 1) and belongs to the nearest waypoint phase i/(n_s − 1) (ties to
the later one); ``|F̂_h|`` is averaged within each waypoint's ticks, then over all waypoints of
the writing. Each waypoint counts once, however long the learner lingered there. Waypoints
without ticks (fewer ticks than waypoints) are left out of the mean.

The metrics follow the paper's definitions; the DTW and its definition come from ``dtaidistance``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np

from teachingbot_cli import dtw
from teachingbot_cli.analysis.config import Centre, MetricsConfig, StrokeWeight
from teachingbot_cli.characters.types import Waypoints
from teachingbot_cli.errors import DataError

Metric = Literal["m1", "m2"]


# ---------------------------------------------------------------------------------------------
# Shapes


def _check_pair(written: Waypoints, reference: Waypoints) -> None:
    if written.unit != reference.unit:
        raise DataError(f"written waypoints are in {written.unit}, the reference in "
                        f"{reference.unit}: convert one so both use the same unit")
    for name, wp in (("written", written), ("reference", reference)):
        if len(wp) == 0:
            raise DataError(f"{name} character has no strokes")
        for i, s in enumerate(wp.strokes):
            if len(s) == 0:
                raise DataError(f"{name} stroke {i} has no waypoints")
            if not np.all(np.isfinite(s)):
                raise DataError(f"{name} stroke {i} has non-finite waypoints")


def centre(wp: Waypoints, how: Centre = "mean") -> np.ndarray:
    """The centre of a character: the mean of all its waypoints, or its bounding-box centre."""
    pts = wp.concatenated()
    if how == "mean":
        return pts.mean(axis=0)
    if how == "bbox":
        return 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    raise ValueError(f"centre {how!r}: use 'mean' or 'bbox'")


def stroke_lengths(wp: Waypoints) -> np.ndarray:
    """Arc length of each stroke (sum of its segment lengths), in the waypoints' unit."""
    return np.array([float(np.sum(np.linalg.norm(np.diff(s, axis=0), axis=1))) for s in wp])


# ---------------------------------------------------------------------------------------------
# M1, M2


def m1(written: Waypoints, reference: Waypoints, *, centre_by: Centre = "mean") -> float:
    """M1: DTW of the whole characters after moving the written centre onto the reference's."""
    _check_pair(written, reference)
    # DTW is unchanged when both sequences move together: compare both about their centres,
    # which is the written character moved onto the reference's centre (and exact for w = r)
    return dtw.distance(written.concatenated() - centre(written, centre_by),
                        reference.concatenated() - centre(reference, centre_by))


def m2_per_stroke(written: Waypoints, reference: Waypoints) -> np.ndarray:
    """d_s: DTW of each written stroke, moved to start at the reference stroke's start."""
    _check_pair(written, reference)
    if len(written) != len(reference):
        raise DataError(f"M2 needs one written stroke per reference stroke: got "
                        f"{len(written)} written for {len(reference)} reference strokes")
    # the same as DTW(w − w_0 + r_0, r): both strokes taken relative to their start points
    return np.array([dtw.distance(w - w[0], r - r[0])
                     for w, r in zip(written.strokes, reference.strokes, strict=True)])


def stroke_weights(reference: Waypoints, weight: StrokeWeight = "length") -> np.ndarray:
    """λ_s of M2 (not normalised). Zero-length references fall back to equal weights."""
    if weight == "length":
        lam = stroke_lengths(reference)
        return lam if lam.sum() > 0 else np.ones(len(reference))
    if weight == "points":
        return np.array(reference.counts, dtype=float)
    if weight == "equal":
        return np.ones(len(reference))
    raise ValueError(f"stroke weight {weight!r}: use 'length', 'points' or 'equal'")


def m2(written: Waypoints, reference: Waypoints, *, weight: StrokeWeight = "length") -> float:
    """M2: the λ-weighted mean of the per-stroke DTW distances d_s."""
    d = m2_per_stroke(written, reference)
    lam = stroke_weights(reference, weight)
    return float(np.sum(lam * d) / np.sum(lam))


def metric(name: Metric, written: Waypoints, reference: Waypoints,
           config: MetricsConfig | None = None) -> float:
    """M1 or M2 by name, with the protocol's choices (``config``) or the documented defaults."""
    cfg = config or MetricsConfig(centre="mean", stroke_weight="length")
    if name == "m1":
        return m1(written, reference, centre_by=cfg.centre)
    if name == "m2":
        return m2(written, reference, weight=cfg.stroke_weight)
    raise ValueError(f"metric {name!r}: use 'm1' or 'm2'")


# ---------------------------------------------------------------------------------------------
# D and improvement


def phase_distance(name: Metric, writings: Sequence[Waypoints], reference: Waypoints,
                   config: MetricsConfig | None = None) -> float:
    """D: the mean of metric ``name`` over the L writings of one phase of one character."""
    if len(writings) == 0:
        raise DataError("no writings to average: D needs at least one writing")
    return float(np.mean([metric(name, w, reference, config) for w in writings]))


def improvement(d_pre: float, d_eval: float) -> float:
    """(D_pre − D_eval) / D_pre × 100, in %."""
    d_pre, d_eval = float(d_pre), float(d_eval)
    if not (np.isfinite(d_pre) and np.isfinite(d_eval)) or d_pre < 0 or d_eval < 0:
        raise DataError(f"distances must be finite and ≥ 0, got D_pre = {d_pre}, "
                        f"D_eval = {d_eval}")
    if d_pre == 0:
        raise DataError("improvement is undefined when D_pre = 0 (the pre-test matched the "
                        "reference exactly): report D_eval instead")
    return (d_pre - d_eval) / d_pre * 100.0


# ---------------------------------------------------------------------------------------------
# Interaction force


def force_per_waypoint(f_h: np.ndarray, stroke: np.ndarray, counts: Sequence[int],
                       pen_down: np.ndarray | None = None) -> list[np.ndarray]:
    """Mean ``|F̂_h|`` over each waypoint's ticks, per stroke (NaN where a waypoint got none).

    ``f_h``: ``(T, d)`` force per tick (N); ``stroke``: ``(T,)`` the reference's stroke index
    per tick (−1 in pen-up transfers); ``counts``: waypoints per stroke; ``pen_down``: optional
    ``(T,)`` mask of ticks to keep (e.g. pen contact). Ticks are assigned to waypoints by phase
    over the stroke's whole tick window (see the module docstring).
    """
    f = np.asarray(f_h, dtype=float)
    s = np.asarray(stroke)
    if f.ndim != 2 or s.shape != (len(f),):
        raise DataError(f"force per waypoint needs f_h (T, d) and stroke (T,), got "
                        f"{f.shape} and {s.shape}")
    keep = np.ones(len(f), bool) if pen_down is None else np.asarray(pen_down, bool)
    if keep.shape != s.shape:
        raise DataError(f"pen_down has shape {keep.shape}, expected {s.shape}")
    n_strokes = len(counts)
    if np.any(s >= n_strokes) or np.any(s < -1):
        raise DataError(f"stroke index per tick must be −1..{n_strokes - 1} for "
                        f"{n_strokes} strokes, got {int(s.min())}..{int(s.max())}")
    magnitude = np.linalg.norm(f, axis=1)
    out = []
    for k, n_k in enumerate(counts):
        if n_k < 1:
            raise DataError(f"stroke {k} has {n_k} waypoints")
        ticks = np.flatnonzero(s == k)
        means = np.full(n_k, np.nan)
        if len(ticks):
            # nearest waypoint phase i/(n − 1) to the tick phase j/(T − 1), ties to the later:
            # i = floor(j (n − 1)/(T − 1) + ½), in integers (floating point would round some
            # exact halves down)
            span = max(len(ticks) - 1, 1)
            j = np.arange(len(ticks), dtype=np.int64)
            wp = np.minimum((2 * j * (n_k - 1) + span) // (2 * span), n_k - 1)
            sel = keep[ticks]
            sums = np.bincount(wp[sel], weights=magnitude[ticks][sel], minlength=n_k)
            hits = np.bincount(wp[sel], minlength=n_k)
            np.divide(sums, hits, out=means, where=hits > 0)
        out.append(means)
    return out


def mean_interaction_force(f_h: np.ndarray, stroke: np.ndarray, counts: Sequence[int],
                           pen_down: np.ndarray | None = None) -> float:
    """The mean over waypoints of the per-waypoint mean ``|F̂_h|`` (N) of one guided writing."""
    per = np.concatenate(force_per_waypoint(f_h, stroke, counts, pen_down))
    if not np.any(np.isfinite(per)):
        raise DataError("no pen-down ticks in this writing: interaction force is undefined")
    return float(np.nanmean(per))
