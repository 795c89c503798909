"""Measurements of the simulated robot under the controller: tracking, contact, damping.

These produce the figures ``docs/robot.md`` reports and the tests check: a guided writing of a
character's strokes at a fixed stiffness (tracking error, pen contact, normal force), and the
free response to a force pulse at the handle (measured damping ratio, growth of oscillation).
``tb robot check`` prints them for any protocol.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from teachingbot_cli.characters.page import Page
from teachingbot_cli.characters.source import CharacterData
from teachingbot_cli.characters.types import Waypoints
from teachingbot_cli.control.controller import ControlSettings, GuidedWriting, run_guided_writing
from teachingbot_cli.control.reference import Reference, StrokeWindow


def medians_in_metres(data: CharacterData, page: Page, spacing_m: float = 0.001) -> Waypoints:
    """The data's stroke medians on the page (workspace metres), resampled every ``spacing_m``
    of arc length (at least 5 points per stroke) so the phase is uniform in arc length."""
    s = page.image_size / 1024.0
    out = []
    for med in data.medians:
        uv = np.column_stack([med[:, 0] * s, (900.0 - med[:, 1]) * s])
        xy = page.to_metres(uv)
        seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        n = max(5, int(np.ceil(arc[-1] / spacing_m)) + 1)
        at = np.linspace(0.0, arc[-1], n)
        out.append(np.column_stack([np.interp(at, arc, xy[:, 0]), np.interp(at, arc, xy[:, 1])]))
    return Waypoints(tuple(out), "m")


def fixed_stiffness_reference(protocol, strokes: Waypoints, stiffness: float | Sequence[float],
                              duration_s: float, start_m: Sequence[float],
                              impedance=None) -> Reference:
    """The protocol's reference builder at one stiffness for every waypoint (B by the damping
    law of ``impedance``, default the protocol's; z keeps ``k_z`` while the pen is down)."""
    from teachingbot_cli.control.impedance import StrokeGains
    from teachingbot_cli.control.reference import build_reference

    imp = impedance or protocol.impedance
    k = np.broadcast_to(np.asarray(stiffness, dtype=float), (3,)).copy()
    k[2] = imp.k_z
    gains = StrokeGains.constant(strokes.counts, k.tolist(), imp)
    return build_reference(strokes, gains, duration_s=duration_s, start_m=start_m,
                           trajectory=protocol.trajectory, impedance=imp)


def settings_with(protocol, impedance=None) -> ControlSettings:
    s = ControlSettings.from_protocol(protocol)
    if impedance is not None:
        s = ControlSettings(s.control, s.safety, impedance, s.workspace_m)
    return s


class _Figures:
    """Measured figures as a JSON-ready dict, floats rounded to 4 decimals."""

    def as_dict(self) -> dict:
        return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class TrackingFigures(_Figures):
    """Over the pen-down ticks (Reference.stroke ≥ 0): planar tracking error, contact, force."""

    rms_xy_mm: float
    peak_xy_mm: float
    contact_fraction: float
    force_commanded_n: float
    force_mean_n: float
    force_within_50pct: float
    force_p5_n: float
    force_p95_n: float
    contact_breaks: int
    stop_reason: str


def tracking_figures(g: GuidedWriting, reference: Reference) -> TrackingFigures:
    n = g.n
    down = np.asarray(reference.stroke[:n]) >= 0
    e = (g.x - g.x_d)[down, :2]
    dist = np.linalg.norm(e, axis=1)
    f_cmd = reference.stiffness[:n, 2][down] * np.maximum(0.0, -reference.x[:n, 2][down])
    # the simulated truth, or on a real robot the estimate (what the paper pushes back with)
    fn = (g.contact_force if g.contact_force is not None else g.force_est)[down, 2]
    contact = g.pen_down[down]
    within = np.abs(fn - f_cmd) <= 0.5 * f_cmd
    breaks = int(np.sum(np.diff(contact.astype(np.int8)) < 0))
    return TrackingFigures(
        rms_xy_mm=float(1e3 * np.sqrt(np.mean(dist**2))) if len(dist) else float("nan"),
        peak_xy_mm=float(1e3 * dist.max()) if len(dist) else float("nan"),
        contact_fraction=float(contact.mean()) if len(contact) else float("nan"),
        force_commanded_n=float(np.median(f_cmd)) if len(f_cmd) else float("nan"),
        force_mean_n=float(fn.mean()) if len(fn) else float("nan"),
        force_within_50pct=float(within.mean()) if len(within) else float("nan"),
        force_p5_n=float(np.percentile(fn, 5)) if len(fn) else float("nan"),
        force_p95_n=float(np.percentile(fn, 95)) if len(fn) else float("nan"),
        contact_breaks=breaks,
        stop_reason=g.stop_reason,
    )


def guided_character(protocol, robot, strokes: Waypoints, stiffness: float, duration_s: float,
                     impedance=None, hand=None) -> tuple[GuidedWriting, Reference]:
    """Place the simulated arm at the first pen-up point and guide one writing."""
    tz = protocol.trajectory.pen_up_height_m
    start = np.r_[strokes[0][0], tz]
    ref = fixed_stiffness_reference(protocol, strokes, stiffness, duration_s, start, impedance)
    robot.reset_to_tip(ref.x[0])
    g = run_guided_writing(robot, ref, hand, settings=settings_with(protocol, impedance))
    return g, ref


# ----------------------------------------------------------------------------- free response
class ForcePulse:
    """A test hand: a constant force ``f`` (N, workspace frame) from ``t0`` to ``t1``."""

    def __init__(self, f: Sequence[float], t0: float, t1: float):
        self.f = np.asarray(f, dtype=float)
        self.t0, self.t1 = t0, t1
        self._zero = np.zeros(3)

    def begin(self, char: str, key: str, windows: list[StrokeWindow], dt: float) -> None:
        pass

    def force(self, t: float, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self.f if self.t0 <= t < self.t1 else self._zero

    def end(self) -> None:
        pass


def hold_reference(point: Sequence[float], stiffness: Sequence[float], damping: Sequence[float],
                   duration_s: float, dt: float) -> Reference:
    n = round(duration_s / dt)
    x = np.tile(np.asarray(point, dtype=float), (n, 1))
    return Reference(dt, x, np.zeros((n, 3)), np.tile(np.asarray(stiffness, float), (n, 1)),
                     np.tile(np.asarray(damping, float), (n, 1)), np.full(n, -1))


@dataclass(frozen=True)
class FreeResponse(_Figures):
    """Release after a force pulse along one axis. From successive extrema of the error:
    ``zeta_measured`` by the logarithmic decrement (NaN when it does not swing back twice:
    over-damped or friction-stopped), ``mass_measured`` = K/ω_n² from the swing period, and
    ``growth`` = largest |e| in the last third of the window over that in the first third
    (< 1: any oscillation decays)."""

    stiffness: float
    damping: float
    zeta_measured: float
    zeta_nominal: float
    mass_measured: float
    overshoot: float
    growth: float
    stop_reason: str


def _extrema(e: np.ndarray) -> tuple[list[int], list[float]]:
    """Index and |value| of the extremum between successive zero crossings."""
    idx, val = [], []
    sgn = np.sign(e)
    start = 0
    for i in range(1, len(e) + 1):
        if i == len(e) or (sgn[i] != sgn[i - 1] and sgn[i] != 0):
            seg = np.abs(e[start:i])
            if len(seg):
                j = int(np.argmax(seg))
                idx.append(start + j)
                val.append(float(seg[j]))
            start = i
    return idx, val


def free_response(protocol, robot, k: float, b: float, axis: int = 0, push_n: float = 5.0,
                  mass_kg: float | None = None, point: Sequence[float] = (0.0, 0.0, 0.03),
                  duration_s: float = 3.0) -> FreeResponse:
    """Hold at ``point`` (pen up) with K = ``k``, B = ``b`` on every axis, push the handle with
    ``push_n`` along ``axis`` from 0.1 s to 0.6 s, release, and measure the decay."""
    dt = robot.dt
    ref = hold_reference(point, np.full(3, k), np.full(3, b), duration_s, dt)
    robot.reset_to_tip(np.asarray(point, dtype=float))
    f = np.zeros(3)
    f[axis] = push_n
    t_release = 0.6
    g = run_guided_writing(robot, ref, ForcePulse(f, 0.1, t_release),
                           settings=settings_with(protocol))
    after = (g.x[:, axis] - g.x_d[:, axis])[int(t_release / dt):]
    idx, peaks = _extrema(after)
    static = push_n / k
    overshoot = peaks[1] / static if len(peaks) > 1 else 0.0
    zeta = mass = float("nan")
    if len(peaks) > 2 and peaks[2] > 0:
        delta = np.log(peaks[1] / peaks[2])
        zeta = float(delta / np.sqrt(4 * np.pi**2 + delta**2))
        w_d = np.pi / ((idx[2] - idx[1]) * dt)
        mass = float(k * (1 - zeta**2) / w_d**2)
    third = max(1, len(after) // 3)
    growth = float(np.abs(after[-third:]).max() / max(np.abs(after[:third]).max(), 1e-12))
    m = mass_kg if mass_kg is not None else protocol.impedance.apparent_mass_kg[axis]
    return FreeResponse(k, b, zeta, float(b / (2 * np.sqrt(k * m))), mass, float(overshoot),
                        growth, g.stop_reason)
