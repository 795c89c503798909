"""Training via-points: the reference waypoints where the stroke turns most (§III-D).

Curvature. The paper writes κ_n = ẍ / (1 + ẋ²)^1.5, the curvature of a graph y = f(x) (ẋ, ẍ
being dy/dx and d²y/dx²). A stroke is a planar curve that need not be a graph of x (丨 is
vertical, 乙 turns back), so the same quantity is computed for the curve parameterised by its
phase t:

    κ(t) = |x′y″ − y′x″| / (x′² + y′²)^1.5      (1/m; x′ = dx/dt, …)

which equals the paper's formula whenever the stroke is a graph of x, and, since the waypoints
are uniform in arc length, equals the arc-length curvature 1/R. Derivatives are central
differences in t (second order at the ends), optionally on a Gaussian-smoothed stroke
(``smoothing``: σ in phase units) so that pixel noise of an extracted reference does not rank.

Selection. Only interior waypoints are ranked, by κ or — ``curvature_x_deviation`` — by κ times
the learner's current deviation from the reference at that phase (normalised to its maximum),
so that later iterations target what is still wrong. Waypoints with κ below ``min_curvature``
are straight and never ranked. The H via-points are then taken greedily, best first, at least
``min_spacing`` apart in phase, so that they do not cluster on one corner. With
``include_endpoints`` the stroke's first and last waypoints are always via-points and count in
H (they fix where the stroke starts and ends). If fewer than H waypoints qualify — a straight
stroke has none — the rest are filled in evenly: a stroke with no ranked via-point gets
exactly even spacing (endpoints and linspace, or (k + ½)/H without endpoints); otherwise each
fill point is the waypoint farthest in phase from those already chosen.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from teachingbot_cli.errors import DataError, TBError
from teachingbot_cli.filters import gaussian_1d
from teachingbot_cli.style.checks import stroke_array
from teachingbot_cli.style.config import ViapointsConfig


@dataclass(frozen=True)
class ViaPoints:
    """The via-points D_V of one stroke at one iteration."""

    indices: np.ndarray  #: (H,) waypoint indices, increasing
    t: np.ndarray  #: (H,) their phases t_h
    values: np.ndarray  #: (H, 2) the reference waypoints χ_c^h there, metres
    kinds: tuple[str, ...]  #: per via-point: "endpoint", "curvature" or "fill"
    curvature: np.ndarray  #: (n,) κ of the reference at every waypoint, 1/m
    score: np.ndarray  #: (n,) the ranking score (0 at the endpoints and straight waypoints)

    def __len__(self) -> int:
        return len(self.indices)


def curvature(points: np.ndarray, smoothing: float = 0.0) -> np.ndarray:
    """κ = |x′y″ − y′x″| / (x′² + y′²)^1.5 of a stroke in its phase t = linspace(0, 1, n).

    ``smoothing`` is the σ (phase units) of a Gaussian applied to the stroke before
    differentiating; 0 differentiates the waypoints as they are. Returns (n,) in 1/m; a
    waypoint where the stroke does not move has κ = 0.
    """
    p = stroke_array(points, "curvature")
    n = len(p)
    if n < 3:
        return np.zeros(n)
    dt = 1.0 / (n - 1)
    if smoothing > 0:
        p = gaussian_1d(p, smoothing * (n - 1))
    d1 = np.gradient(p, dt, axis=0, edge_order=2)
    d2 = np.gradient(d1, dt, axis=0, edge_order=2)
    cross = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    speed = np.hypot(d1[:, 0], d1[:, 1])
    out = np.zeros(n)
    moving = speed > 1e-12 * max(float(speed.max()), 1e-300)
    out[moving] = cross[moving] / speed[moving] ** 3
    return out


def _even(n: int, h: int, endpoints: bool) -> list[int]:
    """h indices of an n-point stroke, evenly spaced in phase."""
    ts = np.linspace(0.0, 1.0, h) if endpoints else (np.arange(h) + 0.5) / h
    idx = list(dict.fromkeys(np.rint(ts * (n - 1)).astype(int).tolist()))
    spare = [i for i in range(n) if i not in idx]
    while len(idx) < h:  # rounding collided on a very short stroke
        idx.append(spare.pop(len(spare) // 2))
    return idx


def _farthest_fill(n: int, chosen: list[int], h: int, endpoints: bool) -> list[int]:
    """Add waypoints one by one, each farthest in phase from the chosen ones.

    Without endpoints the stroke's ends count as if chosen at half the distance, so that the
    fill leaves a half gap at each end, as (k + ½)/H does."""
    t = np.linspace(0.0, 1.0, n)
    out = list(chosen)
    while len(out) < h:
        gap = np.full(n, np.inf)
        if out:
            gap = np.min(np.abs(t[:, None] - t[out][None, :]), axis=1)
        if not endpoints:
            gap = np.minimum(gap, 2.0 * np.minimum(t, 1.0 - t))
        gap[out] = -1.0
        out.append(int(np.argmax(gap)))
    return out


def select_viapoints(
    reference: np.ndarray,
    h: int,
    cfg: ViapointsConfig,
    deviation: np.ndarray | None = None,
) -> ViaPoints:
    """The H via-points of one reference stroke (n, 2) in metres.

    ``deviation`` (n,), metres: the learner's current distance from the reference at each
    waypoint, used when ``cfg.ranking == "curvature_x_deviation"`` (required then).
    """
    ref = stroke_array(reference, "via-points: reference stroke")
    n = len(ref)
    if not isinstance(h, int | np.integer) or h < 1:
        raise TBError(f"via-points: H = {h!r}: at least one via-point is needed")
    if h > n:
        raise DataError(f"via-points: H = {h} via-points asked of a stroke with {n} waypoints")
    if cfg.include_endpoints and h < 2:
        raise TBError("via-points: include_endpoints needs H >= 2 (both ends count)")
    kappa = curvature(ref, cfg.smoothing)
    score = kappa.copy()
    if cfg.ranking == "curvature_x_deviation":
        if deviation is None:
            raise TBError("via-points: ranking 'curvature_x_deviation' needs the learner's "
                          "deviation from the reference")
        dev = np.asarray(deviation, dtype=float).reshape(-1)
        if len(dev) != n or not np.all(np.isfinite(dev)) or np.any(dev < 0):
            raise DataError(f"via-points: deviation must be {n} finite non-negative distances")
        if dev.max() > 0:
            score = kappa * dev / dev.max()
    straight = kappa < cfg.min_curvature
    score[straight] = 0.0
    score[[0, -1]] = 0.0

    t = np.linspace(0.0, 1.0, n)
    chosen: list[int] = [0, n - 1] if cfg.include_endpoints else []
    kinds: dict[int, str] = dict.fromkeys(chosen, "endpoint")
    candidates = np.flatnonzero(~straight)
    candidates = candidates[(candidates > 0) & (candidates < n - 1)]
    # best score first; ties by curvature, then by phase
    order = candidates[np.lexsort((candidates, -kappa[candidates], -score[candidates]))]
    phases = t.tolist()  # the same doubles: |t_i − t_c| and its minimum are exact either way
    spacing = cfg.min_spacing - 1e-12
    for i in order.tolist():
        if len(chosen) >= h:
            break
        ti = phases[i]
        if not chosen or min(abs(ti - phases[c]) for c in chosen) >= spacing:
            chosen.append(i)
            kinds[i] = "curvature"
    if len(chosen) < h:
        if not any(k == "curvature" for k in kinds.values()):
            chosen = _even(n, h, cfg.include_endpoints)
            kinds = {i: ("endpoint" if cfg.include_endpoints and i in (0, n - 1) else "fill")
                     for i in chosen}
        else:
            chosen = _farthest_fill(n, chosen, h, cfg.include_endpoints)
    idx = np.array(sorted(chosen), dtype=np.intp)
    return ViaPoints(
        indices=idx,
        t=t[idx],
        values=ref[idx].copy(),
        kinds=tuple(kinds.get(int(i), "fill") for i in idx),
        curvature=kappa,
        score=score,
    )
