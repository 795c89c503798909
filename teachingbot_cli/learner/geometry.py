"""Curves the learner works with: arc-length sampling, the seen model, layout vs shape.

A stroke is an ``(n, 2)`` array in workspace metres sampled uniformly in arc length, so that
its phase is ``φ = linspace(0, 1, n)`` (as everywhere in the project). Any change of a stroke
splits into a **layout** part — the best affine map of the stroke (translation, size,
proportion, direction, shear) — and a **shape** part, the rest. Font copy acts mostly on the
first, guidance on both (see :mod:`teachingbot_cli.learner.learning`).
"""

from __future__ import annotations

import numpy as np

from teachingbot_cli.characters.page import Page
from teachingbot_cli.characters.source import CharacterData
from teachingbot_cli.filters import gaussian_1d


def arc_length(curve: np.ndarray) -> np.ndarray:
    """Cumulative arc length along an ``(n, 2)`` polyline, starting at 0."""
    seg = np.linalg.norm(np.diff(curve, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def resample(curve: np.ndarray, n: int) -> np.ndarray:
    """``n`` points uniform in arc length along ``curve`` (its ends kept)."""
    curve = np.asarray(curve, dtype=float).reshape(-1, 2)
    s = arc_length(curve)
    if len(curve) == 1 or s[-1] <= 0.0:
        return np.repeat(curve[:1], n, axis=0)
    keep = np.concatenate([[True], np.diff(s) > 0])
    s, curve = s[keep], curve[keep]
    q = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(q, s, curve[:, 0]), np.interp(q, s, curve[:, 1])], axis=1)


def smooth(curve: np.ndarray, sigma_m: float, n: int) -> np.ndarray:
    """Gaussian smoothing along the arc (σ in metres), ends held, resampled to ``n`` points.

    The data's medians are polylines with a few vertices; a hand does not draw their corners
    as kinks, so the learner's model of a stroke is the median rounded over ~σ.
    """
    length = arc_length(curve)[-1]
    if sigma_m <= 0 or length <= 0:
        return resample(curve, n)
    fine_n = max(16, int(np.ceil(length / (sigma_m / 4))) + 1)
    fine = resample(curve, fine_n)
    sig = sigma_m / (length / (fine_n - 1))
    out = gaussian_1d(fine, sig)
    out[0], out[-1] = fine[0], fine[-1]
    return resample(out, n)


def seen_model(data: CharacterData, page: Page, n: int, smoothing_m: float) -> list[np.ndarray]:
    """The character as the learner sees it: each stroke's median, in workspace metres.

    Data frame → pixels ``(x·S/1024, (900 − y)·S/1024)`` (``characters.source``) → metres
    (``characters.page``); then rounded by :func:`smooth` and sampled at ``n`` points.
    """
    s = page.image_size / 1024.0
    out = []
    for med in data.medians:
        px = np.stack([med[:, 0] * s, (900.0 - med[:, 1]) * s], axis=1)
        out.append(smooth(page.to_metres(px), smoothing_m, n))
    return out


def layout_fit(base: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """The layout (affine) part of a displacement field ``delta`` on the stroke ``base``.

    Least squares ``delta ≈ t + (base − base̅)·Lᵀ`` (6 parameters: translation t and the 2×2
    linear part L — size, proportion, direction, shear); returns the fitted field. A straight
    stroke only determines L along itself; ``lstsq``'s minimum-norm solution leaves the rest 0.
    """
    centred = base - base.mean(axis=0)
    design = np.concatenate([np.ones((len(base), 1)), centred], axis=1)
    coef, *_ = np.linalg.lstsq(design, delta, rcond=1e-9)
    return design @ coef


def split_layout_shape(base: np.ndarray, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``delta`` = layout part + shape part (the remainder after the affine fit)."""
    layout = layout_fit(base, delta)
    return layout, delta - layout


def sine_basis(n: int, terms: int) -> np.ndarray:
    """``(terms, n)`` smooth deformation shapes ψ_j(φ) = sin(jπφ): zero at both ends, so a
    deformation bends a stroke without moving its ends (placement is the layout's business)."""
    phi = np.linspace(0.0, 1.0, n)
    j = np.arange(1, terms + 1)[:, None]
    return np.sin(np.pi * j * phi[None, :])


def curvature(curve: np.ndarray, s: np.ndarray | None = None) -> np.ndarray:
    """Unsigned curvature |x′y″ − y′x″| / |r′|³ at each point (1/m), by finite differences in
    arc length (``s``: :func:`arc_length` of ``curve``, if made already)."""
    s = arc_length(curve) if s is None else s
    if s[-1] <= 0 or len(curve) < 3:
        return np.zeros(len(curve))
    d1 = np.gradient(curve, s, axis=0)
    d2 = np.gradient(d1, s, axis=0)
    num = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    den = np.maximum(np.linalg.norm(d1, axis=1), 1e-9) ** 3
    return num / den


def rotation(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])
