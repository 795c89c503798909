"""The 1 kHz reference of one guided writing, and how it is built from training waypoints.

Everything the controller needs per tick is precomputed here between writings, so the 1 kHz
loop only indexes arrays.

Construction (:func:`build_reference`, ``docs/impedance.md``): the writing is a chain of
rest-to-rest segments — approach, then per stroke lower → settle → stroke → lift, with a
pen-up travel between strokes, and a final retreat. Every segment follows the minimum-jerk
time scaling s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ (τ = t/T), so position, velocity and acceleration are
continuous everywhere and velocity and acceleration are zero at every junction; jerk is
bounded. A stroke is a cubic spline P(u) through its training waypoints in the normalised
chord-length parameter u ∈ [0, 1] (for waypoints uniform in arc length, u is the stroke phase),
traversed as u = U(s(τ)), where U maps a curvature-weighted arc length λ to u so that corners
take longer (:func:`corner_warp`; U = identity gives plain minimum-jerk in arc length);
x_d, ẋ_d and ẍ_d are analytic (chain rule through P, U and s). The learner's writing time
Δt_c is shared over strokes by polyline length.

The share is a lower bound, not a promise: a stroke whose share would ask for a peak tip
speed, acceleration or jerk above the protocol's limits (``[trajectory] max_stroke_*``) is
stretched in time — the same path and the same s(τ)/corner-warp profile, only a longer T — until
its sampled peaks are within them (:func:`stroke_duration`). The writing then takes longer than
Δt_c; :attr:`Reference.timing` records each stroke's share, its duration and what set it.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Literal

import numpy as np

from teachingbot_cli.characters.types import PenPath, Waypoints
from teachingbot_cli.errors import DataError
from teachingbot_cli.filters import gaussian_1d
from teachingbot_cli.splines import CubicSpline

if TYPE_CHECKING:
    from teachingbot_cli.control.config import ImpedanceConfig, TrajectoryConfig
    from teachingbot_cli.control.impedance import StrokeGains

SegmentKind = Literal["approach", "lower", "settle", "stroke", "lift", "travel", "retreat"]

PEAK_SPEED_FACTOR = 1.875
"""max s′(τ) of the minimum-jerk profile: a move of length D in time T peaks at 1.875 D/T."""

_TINY_M = 1e-9


@dataclass(frozen=True)
class StrokeWindow:
    """When stroke ``stroke`` is written (pen down) within a guided writing, seconds."""

    stroke: int
    t_start: float
    t_end: float


@dataclass(frozen=True)
class Segment:
    """One rest-to-rest piece of the reference, spanning ticks ``start`` .. ``stop``.

    ``stroke`` is the stroke the piece belongs to (the one being approached, written or left);
    it is −1 for a retreat.
    """

    kind: SegmentKind
    stroke: int
    start: int
    stop: int


@dataclass(frozen=True)
class StrokeTiming:
    """How long stroke ``stroke`` is written, and why.

    ``share_s`` is its share of the learner's Δt_c (at least ``min_stroke_s``); ``duration_s``
    the duration the reference gives it (never less than the share; placed on the tick grid by
    cumulative rounding, ±1 tick). The peaks (m/s, m/s², m/s³) are those of the reference's own
    ticks. ``limited_by`` is ``"share"`` when the share was within every limit and otherwise the
    limit that set the duration: ``"speed"``, ``"acceleration"`` or ``"jerk"``.
    """

    stroke: int
    share_s: float
    duration_s: float
    peak_speed_m_s: float
    peak_accel_m_s2: float
    peak_jerk_m_s3: float
    limited_by: Literal["share", "speed", "acceleration", "jerk"]

    @property
    def stretch(self) -> float:
        """duration / share: 1 when the learner's share was kept."""
        return self.duration_s / self.share_s


@dataclass(frozen=True)
class Reference:
    """Desired tip motion and impedance for one guided writing, sampled every ``dt`` seconds.

    Positions are in the workspace frame (``characters.page``): ``x, y`` on the page, ``z``
    above the paper surface (negative while the pen presses into it). ``stiffness`` and
    ``damping`` are the diagonals of K_d and B_d per tick (N/m, N·s/m); ``stroke`` is the stroke
    index while the pen is down and −1 during pen-up transfers and holds.

    Built references also carry ``a`` (ẍ_d, m/s²), ``phase`` (the stroke parameter u ∈ [0, 1]
    while a stroke is written, NaN elsewhere), the ``segments`` they were built from, the
    learner's writing time they were asked for (``requested_s`` = Δt_c) and each stroke's
    ``timing`` (share, duration, peaks; see :attr:`stretch`).
    """

    dt: float
    x: np.ndarray
    v: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    stroke: np.ndarray
    a: np.ndarray | None = None
    phase: np.ndarray | None = None
    segments: tuple[Segment, ...] = ()
    requested_s: float | None = None
    timing: tuple[StrokeTiming, ...] = ()

    @property
    def pen_down_s(self) -> float:
        """Planned pen-down time, the sum of the strokes' durations (≥ Δt_c when stretched;
        0 for a reference not made by :func:`build_reference`)."""
        return float(sum(t.duration_s for t in self.timing))

    @property
    def stretch(self) -> float:
        """Σ duration / Σ share over strokes: how much longer the limits made the writing than
        the learner's shares (1 when no limit acted; ``min_stroke_s`` is part of the share)."""
        if not self.timing:
            return 1.0
        return self.pen_down_s / float(sum(t.share_s for t in self.timing))

    def timing_summary(self) -> dict:
        """JSON-able record of the timing: Δt_c, pen-down time, stretch and per-stroke figures."""
        return {
            "requested_s": self.requested_s,
            "pen_down_s": round(self.pen_down_s, 6),
            "stretch": round(self.stretch, 6),
            "strokes": [
                {"stroke": t.stroke, "share_s": round(t.share_s, 6),
                 "duration_s": round(t.duration_s, 6), "stretch": round(t.stretch, 6),
                 "peak_speed_m_s": round(t.peak_speed_m_s, 6),
                 "peak_accel_m_s2": round(t.peak_accel_m_s2, 6),
                 "peak_jerk_m_s3": round(t.peak_jerk_m_s3, 6), "limited_by": t.limited_by}
                for t in self.timing
            ],
        }

    @property
    def n(self) -> int:
        return len(self.x)

    @property
    def duration(self) -> float:
        return self.n * self.dt

    @property
    def t(self) -> np.ndarray:
        return np.arange(self.n) * self.dt

    def windows(self) -> list[StrokeWindow]:
        """The pen-down interval of each stroke, in stroke order."""
        out = []
        s = self.stroke
        for k in np.unique(s[s >= 0]):
            idx = np.flatnonzero(s == k)
            out.append(StrokeWindow(int(k), float(idx[0] * self.dt), float(idx[-1] * self.dt)))
        return out


# ----------------------------------------------------------------------------- time scaling
def minimum_jerk(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ and its derivatives s′ = 30τ²(1−τ)², s″ = 60τ(1−τ)(1−2τ).

    s(0) = 0, s(1) = 1 with s′ = s″ = 0 at both ends: the rest-to-rest profile of least
    integrated squared jerk (Flash & Hogan), the classic model of a handwriting stroke.
    """
    tau = np.asarray(tau, dtype=float)
    u = 1.0 - tau
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2), 30.0 * tau**2 * u**2, (
        60.0 * tau * u * (1.0 - 2.0 * tau)
    )


def minimum_jerk_jerk(tau: np.ndarray) -> np.ndarray:
    """s‴(τ) = 60(1 − 6τ + 6τ²): ±60 at the ends, −30 at τ = ½."""
    tau = np.asarray(tau, dtype=float)
    return 60.0 * (1.0 - 6.0 * tau + 6.0 * tau**2)


def move_duration(distance: float, peak_speed: float, min_s: float) -> float:
    """T of a rest-to-rest move that peaks at ``peak_speed``: max(min_s, 1.875·D / v_peak)."""
    return max(min_s, PEAK_SPEED_FACTOR * distance / peak_speed)


def stroke_lengths(training: Waypoints) -> np.ndarray:
    """Polyline length of each stroke, metres."""
    return np.array([float(np.linalg.norm(np.diff(s, axis=0), axis=1).sum()) for s in training])


def share_duration(lengths: Sequence[float], total_s: float, min_s: float) -> np.ndarray:
    """Share the writing time Δt_c over strokes in proportion to their lengths.

    T_s = Δt_c·L_s/ΣL, except that no stroke gets less than ``min_s``: strokes below it are
    set to ``min_s`` and the rest of Δt_c is shared by length among the others (repeated until
    none is below). If Δt_c < n·min_s every stroke gets ``min_s`` and the writing is longer
    than Δt_c. Zero-length strokes (dots) get ``min_s``.
    """
    lengths = np.asarray(lengths, dtype=float)
    n = len(lengths)
    if total_s <= n * min_s:
        return np.full(n, float(min_s))
    fixed = lengths <= 0
    while True:
        free = ~fixed
        rest = total_s - fixed.sum() * min_s
        durations = np.full(n, float(min_s))
        durations[free] = rest * lengths[free] / lengths[free].sum()
        short = free & (durations < min_s)
        if not short.any():
            return durations
        fixed |= short


# ----------------------------------------------------------------------------- segments
class _Move:
    """Straight rest-to-rest move p0 → p1 (a hold if p0 = p1); K and B blend by s(τ)."""

    def __init__(self, p0, p1, k0, k1, b0, b1):
        self.p0, self.d = np.asarray(p0, float), np.asarray(p1, float) - np.asarray(p0, float)
        self.k0, self.dk = np.asarray(k0, float), np.asarray(k1, float) - np.asarray(k0, float)
        self.b0, self.db = np.asarray(b0, float), np.asarray(b1, float) - np.asarray(b0, float)

    def sample(self, tau: np.ndarray, T: float, profile=None):
        """x, ẋ, ẍ, K, B at phases ``tau`` of a move lasting ``T``; ``profile`` is
        s(τ), s′(τ), s″(τ) if already known (:func:`_ticks`)."""
        s, ds, dds = (c[:, None] for c in (minimum_jerk(tau) if profile is None else profile))
        return (
            self.p0 + s * self.d, ds * self.d / T, dds * self.d / T**2,
            self.k0 + s * self.dk, self.b0 + s * self.db, None,
        )


class _Path:
    """What a stroke's waypoints alone decide: the kept waypoints, their chord-length phases u,
    the spline P(u), the corner warp U(λ), and P and U evaluated on the last phase grid asked
    for (:meth:`on`).

    Equal waypoints give equal paths, so one is shared by every stroke built from the same
    waypoints (:func:`_path`): the methods that guide along the reference write the same path in
    every writing, and only the gains and the duration change."""

    __slots__ = ("keep", "u", "length", "spline", "warp", "grid")

    def __init__(self, points: np.ndarray, corner_length_m: float, smoothing_m: float):
        chord = np.linalg.norm(np.diff(points, axis=0), axis=1)
        moved = chord > _TINY_M  # a repeated waypoint adds nothing to the path
        self.keep = np.concatenate(([True], moved))
        cum = np.concatenate(([0.0], np.cumsum(chord[moved])))
        self.length = float(cum[-1])
        self.u = cum / self.length if self.length > 0 else np.zeros(1)
        kept = points[self.keep]
        self.spline = CubicSpline(self.u, kept) if len(self.u) > 1 else None
        self.warp = None
        if self.spline is not None and len(self.u) > 2 and corner_length_m > 0:
            self.warp = corner_warp(self.spline, corner_length_m, smoothing_m, len(self.u))
        for arr in (self.keep, self.u):
            arr.setflags(write=False)
        self.grid: _Grid | None = None

    def on(self, tau: np.ndarray) -> _Grid:
        """s(τ), U and P′, P″, P‴ at the phases ``tau`` (of a path that is not a dot).

        The last grid is kept (one of a long stroke holds ~0.5 MB) and reused if it starts with
        ``tau``: the builder samples a stroke on the first n of the n + 1 ticks its duration
        search evaluated last; every value is pointwise, so a prefix of a longer grid's values
        is bit for bit what ``tau`` alone would give."""
        with _KEPT_LOCK:
            g = self.grid
            if g is not None and len(g.tau) >= len(tau) \
                    and g.tau[: len(tau)].tobytes() == tau.tobytes():
                return g if len(g.tau) == len(tau) else g.prefix(len(tau))
            self.grid = _Grid(tau, self.spline, self.warp)
            return self.grid


class _Grid:
    """The T-free parts of the chain rule on one phase grid τ (see :meth:`_Stroke.peaks`):
    s, s′, s″, s‴; u = U(s) and U′, U″, U‴ (with a warp); P′(u), P″(u), P‴(u). ``last`` keeps
    the velocity and acceleration of the last duration T they were formed for."""

    __slots__ = ("tau", "s", "ds", "dds", "ddds", "u", "w1", "w2", "w3", "p1", "p2", "p3", "last")

    def __init__(self, tau, spline, warp):
        self.tau = tau.copy()
        self.s, self.ds, self.dds = minimum_jerk(self.tau)
        self.ddds = minimum_jerk_jerk(self.tau)
        if warp is None:
            self.u, self.w1, self.w2, self.w3 = self.s, None, None, None
        else:
            u, self.w1, self.w2, self.w3 = warp.derivatives(self.s, (0, 1, 2, 3))
            self.u = np.clip(u, 0.0, 1.0)
        self.p1, self.p2, self.p3 = spline.derivatives(self.u, (1, 2, 3))
        self.last = None

    def prefix(self, n: int) -> _Grid:
        """The same values on the first ``n`` phases (views)."""
        part = _Grid.__new__(_Grid)
        for k in self.__slots__[:-1]:
            value = getattr(self, k)
            setattr(part, k, None if value is None else value[:n])
        part.last = (None if self.last is None
                     else (self.last[0], self.last[1][:n], self.last[2][:n]))
        return part


#: Paths kept by :func:`_path`, most recently used: a character's writings reuse its few
#: reference strokes within its block of writings.
_PATHS_KEPT = 64
_PATHS: OrderedDict[tuple, _Path] = OrderedDict()
#: What is kept is shared by every session of a process: a Dask worker may run two at once in
#: threads, so the lookups and updates take turns.
_KEPT_LOCK = threading.RLock()


def _path(points: np.ndarray, corner_length_m: float, smoothing_m: float) -> _Path:
    """The :class:`_Path` of these waypoints and warp settings, built once while kept."""
    key = (points.shape, points.dtype.str, points.tobytes(), float(corner_length_m),
           float(smoothing_m))
    with _KEPT_LOCK:
        path = _PATHS.get(key)
        if path is None:
            path = _PATHS[key] = _Path(points, corner_length_m, smoothing_m)
            if len(_PATHS) > _PATHS_KEPT:
                _PATHS.popitem(last=False)
        else:
            _PATHS.move_to_end(key)
        return path


class _Stroke:
    """Cubic spline P(u) through a stroke's waypoints in normalised chord length u, at depth z,
    traversed as u = U(s(τ)) where U inverts the curvature-weighted arc length (see
    :func:`corner_warp`)."""

    def __init__(self, points: np.ndarray, k: np.ndarray, b: np.ndarray, z: float,
                 corner_length_m: float = 0.0, smoothing_m: float = 0.0):
        points = np.asarray(points)
        self.path = _path(points, corner_length_m, smoothing_m)
        keep = self.path.keep
        self.points, self.k, self.b, self.z = points[keep], k[keep], b[keep], z
        self.length, self.u = self.path.length, self.path.u
        self.spline, self.warp = self.path.spline, self.path.warp

    def sample(self, tau: np.ndarray, T: float):
        tau = np.asarray(tau, dtype=float)
        n = len(tau)
        x, v, a = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
        x[:, 2] = self.z
        if self.spline is None:  # a dot: hold the point
            s, _, _ = minimum_jerk(tau)
            x[:, :2] = self.points[0]
            return x, v, a, np.tile(self.k[0], (n, 1)), np.tile(self.b[0], (n, 1)), s
        g = self.path.on(tau)
        u = g.u
        if g.last is not None and g.last[0] == T:  # formed by peaks() for this T
            v[:, :2], a[:, :2] = g.last[1], g.last[2]
        else:
            lam_dot, lam_ddot = g.ds / T, g.dds / T**2
            if self.warp is None:
                u_dot, u_ddot = lam_dot, lam_ddot
            else:  # u = U(λ): u̇ = U′λ̇, ü = U″λ̇² + U′λ̈
                u_dot, u_ddot = g.w1 * lam_dot, g.w2 * lam_dot**2 + g.w1 * lam_ddot
            v[:, :2] = g.p1 * u_dot[:, None]
            a[:, :2] = g.p2 * (u_dot**2)[:, None] + g.p1 * u_ddot[:, None]
        x[:, :2] = self.spline(u)
        k = np.stack([np.interp(u, self.u, self.k[:, p]) for p in range(3)], axis=1)
        b = np.stack([np.interp(u, self.u, self.b[:, p]) for p in range(3)], axis=1)
        return x, v, a, k, b, u.copy()

    def peaks(self, tau: np.ndarray, T: float) -> tuple[float, float, float]:
        """Largest |ẋ_d|, |ẍ_d| and |x⃛_d| at phases ``tau`` of a writing lasting ``T``.

        Same chain rule as :meth:`sample`, one order further: with λ = s(τ), u = U(λ),
        u⃛ = U‴λ̇³ + 3U″λ̇λ̈ + U′λ⃛ and x⃛ = P‴u̇³ + 3P″u̇ü + P′u⃛ (P‴, U‴ are piecewise
        constant: cubic splines). Each peak scales exactly as T⁻¹, T⁻², T⁻³ on a fixed grid.
        """
        if self.spline is None:
            return 0.0, 0.0, 0.0
        g = self.path.on(np.asarray(tau, dtype=float))
        l1, l2, l3 = g.ds / T, g.dds / T**2, g.ddds / T**3
        if self.warp is None:
            u1, u2, u3 = l1, l2, l3
        else:
            w1, w2, w3 = g.w1, g.w2, g.w3
            u1 = w1 * l1
            u2 = w2 * l1**2 + w1 * l2
            u3 = w3 * l1**3 + 3.0 * w2 * l1 * l2 + w1 * l3
        p1, p2, p3 = g.p1, g.p2, g.p3
        v = p1 * u1[:, None]
        a = p2 * (u1**2)[:, None] + p1 * u2[:, None]
        j = p3 * (u1**3)[:, None] + 3.0 * p2 * (u1 * u2)[:, None] + p1 * u3[:, None]
        g.last = (T, v, a)
        return tuple(float(np.linalg.norm(q, axis=1).max()) for q in (v, a, j))


@dataclass(frozen=True)
class StrokeLimits:
    """Peak tip speed, acceleration and jerk a pen-down stroke may ask for (m/s, m/s², m/s³)."""

    speed: float
    accel: float
    jerk: float

    @classmethod
    def from_config(cls, cfg: TrajectoryConfig) -> StrokeLimits:
        return cls(cfg.max_stroke_speed_m_s, cfg.max_stroke_accel_m_s2, cfg.max_stroke_jerk_m_s3)


def stroke_duration(stroke: _Stroke, share_s: float, start_s: float, dt: float,
                    limits: StrokeLimits, index: int = 0) -> StrokeTiming:
    """The duration T ≥ ``share_s`` of a stroke starting at ``start_s`` within its writing.

    On a fixed phase grid the time-scaled profile's peaks are v̂/T, â/T², ĵ/T³, so the shortest
    duration within all three limits is T = T₀·max(1, v/v_max, √(a/a_max), ∛(j/j_max)) for
    peaks v, a, j at a trial T₀. The peaks are taken on the ticks the stroke will actually be
    sampled at (boundaries by the same cumulative rounding as the builder's), and T grows —
    by at least one tick per round, so the search ends — until those ticks are within every
    limit. A stroke already within them keeps its share exactly.
    """
    T = float(share_s)
    i0 = int(np.round(start_s / dt))
    limited_by = "share"
    while True:
        n = max(1, int(np.round((start_s + T) / dt)) - i0)
        t_eff = n * dt
        v, a, j = stroke.peaks(np.arange(n + 1) / n, t_eff)
        if not np.all(np.isfinite([v, a, j])):
            raise DataError(f"stroke {index}: its spline has a non-finite speed, acceleration or "
                            "jerk; check the training waypoints")
        ratios = {"speed": v / limits.speed, "acceleration": np.sqrt(a / limits.accel),
                  "jerk": np.cbrt(j / limits.jerk)}
        worst = max(ratios, key=ratios.get)
        if ratios[worst] <= 1.0:
            return StrokeTiming(index, float(share_s), T, v, a, j, limited_by)
        limited_by = worst
        # the next tick count is ≥ t_eff·ratio/dt whatever the rounding at either end
        T = max(t_eff * float(ratios[worst]), T + dt) + dt


def corner_warp(spline, corner_length_m: float, smoothing_m: float, n_waypoints: int):
    """U(λ): the spline parameter u as a function of the curvature-weighted arc length λ.

    λ(u) ∝ ∫ (1 + ℓ_c κ̃(σ)) dσ, normalised to [0, 1], with κ̃ the curvature |P′×P″|/|P′|³
    smoothed by a Gaussian of σ = ``smoothing_m`` along the curve: every radian turned costs
    ℓ_c = ``corner_length_m`` of extra path, so corners are written more slowly (as people do)
    and the peak acceleration at sharp turns falls several-fold. U is a C² cubic spline
    through a dense table, so x_d stays C² in time; a table that is not strictly monotone
    (never seen) falls back to no warp.
    """
    m = max(400, 20 * n_waypoints)
    ug = np.linspace(0.0, 1.0, m + 1)
    d1, d2 = spline(ug, 1), spline(ug, 2)
    speed = np.linalg.norm(d1, axis=1)
    if np.any(speed <= 0):
        return None
    kappa = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / speed**3
    dsigma = (speed[1:] + speed[:-1]) / 2 * np.diff(ug)
    if smoothing_m > 0:  # grid steps are near-uniform in arc length (chord-length spline)
        kappa = gaussian_1d(kappa, smoothing_m / dsigma.mean())
    w = 1.0 + corner_length_m * kappa
    lam = np.concatenate(([0.0], np.cumsum((w[1:] + w[:-1]) / 2 * dsigma)))
    lam /= lam[-1]
    warp = CubicSpline(lam, ug)
    if np.any(warp(np.linspace(0, 1, 4 * m + 1), 1) <= 0):
        return None
    return warp


# ----------------------------------------------------------------------------- builder
def build_reference(
    training: Waypoints,
    gains: StrokeGains,
    *,
    duration_s: float,
    start_m: Sequence[float],
    trajectory: TrajectoryConfig,
    impedance: ImpedanceConfig,
) -> Reference:
    """The reference x_d, ẋ_d, K_d, B_d at T_s for guiding one writing of ``training``.

    ``training`` are the training waypoints χ_d (per stroke, workspace metres), ``gains`` K_d,
    B_d at those waypoints (``impedance.StiffnessSchedule.gains`` or ``StrokeGains.constant``),
    ``duration_s`` the learner's pen-down writing time Δt_c (see :func:`pen_down_duration`),
    ``start_m`` the tip's current position (x, y, z). Pen-up moves use the protocol's transfer
    stiffness; K and B blend from it to the stroke's first waypoint while the pen is lowered and
    back while it is lifted, so the gains are continuous too.

    **The writing may take longer than Δt_c.** Each stroke gets its share of Δt_c, but a share
    that would ask for more than ``[trajectory] max_stroke_speed_m_s``,
    ``max_stroke_accel_m_s2`` or ``max_stroke_jerk_m_s3`` at any tick is stretched to the
    shortest duration within all three (:func:`stroke_duration`): the path, the s(τ) profile and
    the corner warp stay, only T grows, so rest-to-rest and C² continuity are kept and nothing is
    clipped. A stroke is never shortened below its share. ``Reference.timing`` records each
    stroke's share, duration, peaks and binding limit; ``Reference.stretch`` the overall factor.
    """
    from teachingbot_cli.control.impedance import transfer_gains

    strokes = _check_training(training)
    if tuple(len(s) for s in strokes) != gains.counts:
        raise DataError(
            f"gains are given for {list(gains.counts)} waypoints per stroke but the training "
            f"waypoints have {[len(s) for s in strokes]}"
        )
    if not (np.isfinite(duration_s) and duration_s > 0):
        raise DataError(f"writing duration Δt_c = {duration_s!r} s: must be a positive number")
    start = np.asarray(start_m, dtype=float)
    if start.shape != (3,) or not np.all(np.isfinite(start)):
        raise DataError(f"start position must be 3 finite numbers (x, y, z) in metres, got {start_m!r}")

    cfg = trajectory
    k_t, b_t = transfer_gains(impedance)
    z_down, z_up = -cfg.contact_depth_m, cfg.pen_up_height_m
    durations = share_duration(stroke_lengths(training), duration_s, cfg.min_stroke_s)
    limits = StrokeLimits.from_config(cfg)
    plan: list[tuple[SegmentKind, int, float, object]] = []
    timing: list[StrokeTiming] = []

    def move(kind: SegmentKind, stroke: int, p0, p1, speed: float, k0=k_t, k1=k_t, b0=b_t, b1=b_t):
        dist = float(np.linalg.norm(np.subtract(p1, p0)))
        if dist > _TINY_M:
            T = move_duration(dist, speed, cfg.min_move_s)
            plan.append((kind, stroke, T, _Move(p0, p1, k0, k1, b0, b1)))

    here = start
    for s, (pts, k, b) in enumerate(zip(strokes, gains.stiffness, gains.damping, strict=True)):
        above = _at(pts[0], z_up)
        down = _at(pts[0], z_down)
        if s == 0 and here[2] < z_up - _TINY_M:  # rise first: never drag the pen to the start
            lifted = _at(here[:2], z_up)
            move("approach", s, here, lifted, cfg.vertical_speed_m_s)
            here = lifted
        move("approach" if s == 0 else "travel", s, here, above, cfg.transfer_speed_m_s)
        move("lower", s, above, down, cfg.vertical_speed_m_s, k_t, k[0], b_t, b[0])
        if cfg.settle_s > 0:
            plan.append(("settle", s, cfg.settle_s, _Move(down, down, k[0], k[0], b[0], b[0])))
        stroke = _Stroke(pts, k, b, z_down, cfg.corner_length_m, cfg.curvature_smoothing_m)
        elapsed = 0.0
        for _, _, T, _ in plan:  # the same sequential sum as the tick placement's cumsum
            elapsed += T
        timing.append(stroke_duration(stroke, float(durations[s]), elapsed,
                                      cfg.sample_period_s, limits, s))
        plan.append(("stroke", s, timing[-1].duration_s, stroke))
        end_down, end_up = _at(pts[-1], z_down), _at(pts[-1], z_up)
        move("lift", s, end_down, end_up, cfg.vertical_speed_m_s, k[-1], k_t, b[-1], b_t)
        here = end_up
    move("retreat", -1, here, _at(here[:2], cfg.retreat_height_m), cfg.vertical_speed_m_s)
    return _sample(plan, cfg.sample_period_s, float(duration_s), tuple(timing))


def _sample(plan, dt: float, requested_s: float | None = None,
            timing: tuple[StrokeTiming, ...] = ()) -> Reference:
    """Put the planned segments on one tick grid; boundaries by cumulative rounding."""
    bounds = np.concatenate(([0], np.round(np.cumsum([T for _, _, T, _ in plan]) / dt).astype(int)))
    n = int(bounds[-1]) + 1
    x, v, a, k, b = (np.zeros((n, 3)) for _ in range(5))
    stroke = np.full(n, -1, dtype=np.int32)
    phase = np.full(n, np.nan)
    segments = []
    for (kind, s, _, seg), i0, i1 in zip(plan, bounds[:-1], bounds[1:], strict=True):
        if i1 == i0:
            continue
        last = i1 == n - 1
        ticks = i1 - i0 + (1 if last else 0)
        tau, profile = _ticks(int(ticks), int(i1 - i0))
        sl = slice(i0, i0 + ticks)
        if kind == "stroke":
            x[sl], v[sl], a[sl], k[sl], b[sl], ph = seg.sample(tau, (i1 - i0) * dt)
        else:
            x[sl], v[sl], a[sl], k[sl], b[sl], ph = seg.sample(tau, (i1 - i0) * dt, profile)
        if kind == "stroke":
            # the end tick (first of the lift) is still on the paper at the stroke's end
            stroke[i0 : i1 + 1] = s
            phase[sl] = ph
            phase[i1] = 1.0
        segments.append(Segment(kind, s, int(i0), int(i1)))
    arrays = (x, v, a, k, b, stroke, phase)
    for arr in arrays:
        arr.setflags(write=False)
    return Reference(dt, x, v, k, b, stroke, a=a, phase=phase, segments=tuple(segments),
                     requested_s=requested_s, timing=timing)


@lru_cache(maxsize=256)
def _ticks(ticks: int, steps: int) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
    """τ = k / ``steps`` for k < ``ticks``, and s(τ), s′(τ), s″(τ) there (read-only): a
    writing's holds, lowerings and lifts mostly span the same tick counts."""
    tau = np.arange(ticks) / steps
    profile = minimum_jerk(tau)
    for arr in (tau, *profile):
        arr.setflags(write=False)
    return tau, profile


def _at(xy: np.ndarray, z: float) -> np.ndarray:
    """The point (x, y, z) above or below the page point ``xy``."""
    return np.concatenate((xy, (z,)))


def _check_training(training: Waypoints) -> tuple[np.ndarray, ...]:
    if training.unit != "m":
        raise DataError(f"training waypoints are in {training.unit!r}; convert to metres first")
    if len(training) == 0:
        raise DataError("training waypoints have no strokes")
    for s, pts in enumerate(training):
        if len(pts) == 0:
            raise DataError(f"stroke {s} of the training waypoints is empty")
        if not np.all(np.isfinite(pts)):
            raise DataError(f"stroke {s} of the training waypoints contains NaN or infinity")
    return training.strokes


# ----------------------------------------------------------------------------- recordings
def pen_down_duration(path: PenPath) -> float:
    """Δt_c as the builder reads it: the summed pen-down time of a writing, seconds.

    Pen-up time between strokes is excluded because the reference times its own transfers.
    """
    if len(path) == 0:
        raise DataError("pen path has no strokes")
    return float(sum(s[-1, 0] - s[0, 0] for s in path.strokes if len(s)))


def sample_written_waypoints(path: PenPath, counts: Sequence[int]) -> Waypoints:
    """χ_a: each recorded stroke resampled uniformly in arc length to ``counts[s]`` points.

    This puts a writing on the same phase grid as the reference waypoints, for the style model
    and for Δχ in K_s (``characters.skeleton.resample``: linear interpolation along the
    polyline, ends kept).
    """
    from teachingbot_cli.characters.skeleton import resample

    if len(path) != len(counts):
        raise DataError(
            f"the recorded writing has {len(path)} strokes but {len(counts)} are expected"
        )
    out = []
    for s, (stroke, n) in enumerate(zip(path.strokes, counts, strict=True)):
        if len(stroke) == 0:
            raise DataError(f"recorded stroke {s} is empty")
        if not np.all(np.isfinite(stroke)):
            raise DataError(f"recorded stroke {s} contains NaN or infinity")
        if n < 1:
            raise DataError(f"stroke {s}: cannot resample to {n} points")
        out.append(resample(stroke[:, 1:3], int(n)))
    return Waypoints(tuple(out), "m")


def recorded_pen_path(reference: Reference, x: np.ndarray) -> PenPath:
    """The tip positions ``x`` (one row per reference tick, columns x, y, …) cut into strokes
    by the reference's pen-down windows, as ``[t, x, y]`` per stroke."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[1] < 2 or len(x) != reference.n:
        raise DataError(
            f"recorded positions have shape {x.shape}; expected ({reference.n}, ≥2), "
            "one row per reference tick"
        )
    t = reference.t
    strokes = []
    for w in reference.windows():
        idx = np.flatnonzero(reference.stroke == w.stroke)
        strokes.append(np.column_stack([t[idx], x[idx, 0], x[idx, 1]]))
    return PenPath(tuple(strokes))
