"""One writing: motor noise on the plan, durations, and a pen path with a human speed profile.

**Noise.** Each writing draws, independently of every other writing, a smooth deformation and a
small similarity per stroke (sizes in ``MotorParams``) plus a shift of the whole character —
execution noise that is smooth along a stroke, as pen trajectories are.

**Durations.** A stroke of length L takes ``(overhead + L / speed)·exp(cv·z)`` seconds, pen-up
transfers ``pen_up·exp(cv·z)``; novices are slower (lower speed, longer pauses).

**Speed profile.** Along a stroke the pen follows the minimum-jerk time law
``u(τ) = 10τ³ − 15τ⁴ + 6τ⁵`` (Flash & Hogan 1985, J Neurosci 5:1688), a bell-shaped speed,
applied to an arc-length coordinate stretched where the stroke curves,
``dU/ds ∝ 1 + c·(κ·1 cm)^{1/3}``, so that the pen slows in curves as the two-thirds power law
(Lacquaniti, Terzuolo & Viviani 1983, Acta Psychol 54:115) has it (v ∝ κ^{−1/3} where the
curvature term dominates).
"""

from __future__ import annotations

import numpy as np

from teachingbot_cli.characters.types import PenPath
from teachingbot_cli.learner.config import MotorParams, TimingParams
from teachingbot_cli.learner.geometry import arc_length, curvature
from teachingbot_cli.learner.style import perturb_strokes

CURVATURE_LENGTH_M = 0.01


def noisy(plan: list[np.ndarray], rng: np.random.Generator, p: MotorParams,
          box_m: float, place: bool = True) -> list[np.ndarray]:
    """The path one writing actually takes: the plan plus smooth motor noise; ``place`` adds
    the shift of the whole character on the page (not when the robot places the pen)."""
    strokes = perturb_strokes(
        plan, rng, box_m=box_m, shift_sd_frac=p.noise_shift_sd_frac,
        scale_sd_log=p.noise_scale_sd_log, rotate_sd_deg=0.0,
        shape_sd_frac=p.noise_shape_sd_frac, shape_terms=p.noise_terms,
        shape_decay=p.noise_decay,
    )
    shift = p.noise_char_shift_sd_frac * box_m * rng.standard_normal(2)
    return [s + shift for s in strokes] if place else strokes


def durations(strokes: list[np.ndarray], rng: np.random.Generator,
              p: MotorParams) -> tuple[np.ndarray, np.ndarray]:
    """(per-stroke writing times, pen-up times between consecutive strokes), seconds."""
    lengths = np.array([arc_length(s)[-1] for s in strokes])
    z = rng.standard_normal(2 * len(strokes) - 1)
    write = (p.stroke_overhead_s + lengths / p.speed_m_s) * np.exp(p.duration_cv * z[:len(strokes)])
    pen_up = p.pen_up_s * np.exp(p.duration_cv * z[len(strokes):])
    return write, pen_up


def minimum_jerk(tau: np.ndarray) -> np.ndarray:
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


def phase_of_time(stroke: np.ndarray, tau: np.ndarray, slowdown: float) -> np.ndarray:
    """Arc-length phase φ ∈ [0, 1] reached at normalised time τ ∈ [0, 1] (see module doc)."""
    s = arc_length(stroke)
    kappa = curvature(stroke, s)
    return warped_phase(stroke, tau, 1.0 + slowdown * np.cbrt(kappa * CURVATURE_LENGTH_M), s)


def warped_phase(stroke: np.ndarray, tau: np.ndarray, density: np.ndarray,
                 s: np.ndarray | None = None) -> np.ndarray:
    """φ(τ) = Λ⁻¹(u(τ)): minimum jerk u(τ) in the coordinate Λ(φ) ∝ ∫ density ds (``s``: the
    stroke's arc length, if made already)."""
    s = arc_length(stroke) if s is None else s
    if s[-1] <= 0:
        return tau.copy()
    seg = 0.5 * (density[1:] + density[:-1]) * np.diff(s)
    stretched = np.concatenate([[0.0], np.cumsum(seg)])
    stretched /= stretched[-1]
    return np.interp(minimum_jerk(tau), stretched, s / s[-1])


def at_phase(stroke: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Points of a stroke (sampled uniformly in phase) at phases ``phi``, linear in between."""
    grid = np.linspace(0.0, 1.0, len(stroke))
    return np.stack([np.interp(phi, grid, stroke[:, 0]), np.interp(phi, grid, stroke[:, 1])],
                    axis=1)


def pen_path(strokes: list[np.ndarray], write_s: np.ndarray, pen_up_s: np.ndarray,
             motor: MotorParams, timing: TimingParams) -> PenPath:
    """Time-stamped pen-down samples ``[t, x, y]`` per stroke, from t = 0 at the first
    pen-down, sampled at ``timing.sample_rate_hz``."""
    out = []
    t0 = 0.0
    for k, (s, dur) in enumerate(zip(strokes, write_s, strict=True)):
        n = max(2, int(np.ceil(dur * timing.sample_rate_hz)) + 1)
        tau = np.linspace(0.0, 1.0, n)
        xy = at_phase(s, phase_of_time(s, tau, motor.curvature_slowdown))
        out.append(np.column_stack([t0 + tau * dur, xy]))
        t0 += dur + (pen_up_s[k] if k < len(pen_up_s) else 0.0)
    return PenPath(tuple(out))
