"""The learner's hand on the robot's handle during a guided writing (``robot.interface.Hand``).

While a stroke is written the hand pulls toward where *it* means the pen to be — its current
plan plus this writing's motor noise — like a human arm whose equilibrium moves along the
intended path:

    F_h = sat(ε·r(t)·[K_h (p − x) − B_h ẋ_⊥ + F_drive t̂]) − B_a ẋ − m_a â − ε·r(t)·F_press ẑ,

ε the engagement (:mod:`.learning`), r(t) ∈ [0, 1] fading the active part in and out over
``ramp_s`` at the ends of each stroke window (between strokes the arm just follows), ẋ_⊥ the
handle's velocity across the intended path (the active damping resists sideways motion, not
progress), F_drive t̂ the push of an engaged writer along its own stroke (t̂ its direction; a
writer carries the pen through the paper's friction, a passive hand is dragged; it stops when
the hand's stroke is done), B_a and m_a the passive arm (damping and mass, â the low-passed
handle acceleration), F_press the pen pressure of an engaged writer, and sat(·) limits the active planar push to
``max_active_n`` (a writer who meets a firm disagreement pushes only so hard).

**Where along its stroke the hand is** follows the robot: the stroke windows say which stroke
is being written when, and within a window the intended point p is the point of the hand's own
stroke at the arc length the handle has travelled since the window opened. The hand thus
moves with the guide's progress (its timing and speed) and disagrees only about the stroke's
course — where it goes, how long it is before it bends; a guide that is faster, slower or
stops does not make the hand run ahead of it.

Arm impedance of this order — hundreds of N/m, a few to tens of N·s/m, a fraction of a kilogram
to ~1 kg at the hand — is what perturbation studies measure (Mussa-Ivaldi, Hogan & Bizzi 1985,
J Neurosci 5:2732; Tsuji, Morasso, Goto & Ito 1995, Biol Cybern 72:475); cocontraction raises
it (Gomi & Osu 1998, J Neurosci 18:8965) and falls with practice (Osu et al. 2002,
J Neurophysiol 88:991), so novices are given a stiffer hand.

Per tick the hand does scalar arithmetic on lists precomputed in :meth:`begin` (the intended
strokes densely in arc length, the gain per tick); the returned (3,) array is one buffer
overwritten by every call — copy it if you keep it. What the hand felt (the handle's path) is
recorded per tick and learned from in :meth:`end`; the override it felt — the RMS of the part
of p − x across its path — drives its engagement.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from teachingbot_cli.control.reference import StrokeWindow
from teachingbot_cli.errors import DataError
from teachingbot_cli.learner.geometry import arc_length, resample
from teachingbot_cli.learner.motor import noisy
from teachingbot_cli.learner.rng import stream

if TYPE_CHECKING:
    from teachingbot_cli.learner.learner import SimulatedLearner

DENSE_STEP_M = 0.0005
"""Arc-length step of the intended strokes the hand looks up per tick (linear in between)."""


def _dense_stroke(stroke: np.ndarray, step: float):
    """(x, y, tangent x, tangent y as lists, 1/step, last index) of a stroke resampled every
    ``step`` metres of arc length."""
    length = float(arc_length(stroke)[-1])
    m = max(2, int(math.ceil(length / step)) + 1)
    xy = resample(stroke, m)
    tan = np.gradient(xy, axis=0)
    norm = np.linalg.norm(tan, axis=1, keepdims=True)
    tan = np.where(norm > 0, tan / np.maximum(norm, 1e-15), [[1.0, 0.0]])
    inv = (m - 1) / length if length > 0 else 0.0
    return (xy[:, 0].tolist(), xy[:, 1].tolist(), tan[:, 0].tolist(), tan[:, 1].tolist(),
            inv, m - 1)


class GuidedHand:
    """The hand of one :class:`~teachingbot_cli.learner.learner.SimulatedLearner`."""

    def __init__(self, learner: SimulatedLearner):
        self._learner = learner
        self._out = np.zeros(3)
        self._active = False
        hp = learner.params.hand
        self._k = hp.stiffness_n_m
        self._b = hp.damping_ns_m
        self._ba = hp.arm_damping_ns_m
        self._m = hp.arm_mass_kg

    # -- Hand protocol -------------------------------------------------------------------------
    def begin(self, char: str, key: str, windows: list[StrokeWindow], dt: float) -> None:
        """Precompute the intended path of this writing at the control rate."""
        if self._active:
            raise RuntimeError("Hand.begin called twice without end()")
        if not dt > 0:
            raise DataError(f"guided writing {key}: dt = {dt!r} must be positive")
        lr = self._learner
        state = lr.character(char)
        n_strokes = len(state.prior)
        for w in windows:
            if not 0 <= w.stroke < n_strokes:
                raise DataError(f"guided writing {key}: window for stroke {w.stroke}, but "
                                f"{char} has {n_strokes} strokes")
            if not w.t_end > w.t_start >= 0:
                raise DataError(f"guided writing {key}: stroke {w.stroke} window "
                                f"[{w.t_start}, {w.t_end}] s is empty or negative")
        p = lr.params
        intended = noisy(state.plan(), stream(lr.seed, "guided", key), p.motor,
                         lr.page.char_box_m, place=False)
        engagement = state.engagement
        # no windows (transparent mode: the robot only records): the arm just follows, passively
        n = int(round(max((w.t_end for w in windows), default=0.0) / dt)) + 2
        gain = np.zeros(n)
        slot = np.full(n, -1, dtype=np.int64)
        ramp = p.hand.ramp_s
        spans, dense = [], []
        for w in windows:
            i0 = int(math.ceil(w.t_start / dt - 1e-9))
            i1 = min(int(math.floor(w.t_end / dt + 1e-9)), n - 1)
            if i1 < i0:
                continue
            t = np.arange(i0, i1 + 1) * dt
            r = np.ones_like(t) if ramp <= 0 else np.clip(
                np.minimum(t - w.t_start, w.t_end - t) / ramp, 0.0, 1.0)
            gain[i0:i1 + 1] = engagement * r
            slot[i0:i1 + 1] = len(spans)
            spans.append((w.stroke, i0, i1))
            dense.append(_dense_stroke(intended[w.stroke], DENSE_STEP_M))
        self._char, self._key, self._spans, self._n = char, key, spans, n
        self._dense = dense
        self._engagement = engagement
        self._inv_dt = 1.0 / dt
        self._gain = gain.tolist()
        self._slot = slot.tolist()
        self._cur = -1
        self._press = p.hand.press_n
        self._drive = p.hand.drive_n
        self._fmax = p.hand.max_active_n
        self._fmax2 = p.hand.max_active_n ** 2
        self._rx = [math.nan] * n
        self._ry = [math.nan] * n
        self._alpha = 1.0 - math.exp(-2.0 * math.pi * p.hand.accel_filter_hz * dt)
        self._ax = self._ay = self._az = 0.0
        self._pv = None
        self._d2 = 0.0
        self._wsum = 0.0
        self._active = True

    def force(self, t: float, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The hand's force on the handle (N, workspace frame) at time ``t`` of the writing."""
        i = int(t * self._inv_dt + 0.5)
        if i < 0:
            i = 0
        elif i >= self._n:
            i = self._n - 1
        x0, x1 = x[:2].tolist()  # Python floats in one call: ~0.3 µs a tick less than five
        v0, v1, v2 = v[:3].tolist()
        pv = self._pv
        if pv is not None:
            a = self._alpha
            inv = self._inv_dt
            self._ax += a * ((v0 - pv[0]) * inv - self._ax)
            self._ay += a * ((v1 - pv[1]) * inv - self._ay)
            self._az += a * ((v2 - pv[2]) * inv - self._az)
        self._pv = (v0, v1, v2)
        g = self._gain[i]
        ba, m = self._ba, self._m
        if g > 0.0:
            w = self._slot[i]
            if w != self._cur:  # a stroke window opens: progress counts from here
                self._cur = w
                self._X, self._Y, self._TX, self._TY, self._inv_ds, self._last = self._dense[w]
                self._s = 0.0
            else:
                dx = x0 - self._lx
                dy = x1 - self._ly
                self._s += math.sqrt(dx * dx + dy * dy)
            self._lx, self._ly = x0, x1
            u = self._s * self._inv_ds
            j = int(u)
            if j >= self._last:  # the hand's stroke is done: no more drive along it
                j, f, drive = self._last - 1, 1.0, 0.0
            else:
                f, drive = u - j, self._drive
            X, Y = self._X, self._Y
            ex = X[j] + f * (X[j + 1] - X[j]) - x0
            ey = Y[j] + f * (Y[j + 1] - Y[j]) - x1
            tx, ty = self._TX[j], self._TY[j]
            along = v0 * tx + v1 * ty
            k, b = self._k, self._b
            fx = g * (k * ex - b * (v0 - along * tx) + drive * tx)
            fy = g * (k * ey - b * (v1 - along * ty) + drive * ty)
            f2 = fx * fx + fy * fy
            if f2 > self._fmax2:  # a writer pushes only so hard
                scale = self._fmax / math.sqrt(f2)
                fx *= scale
                fy *= scale
            fx -= ba * v0 + m * self._ax
            fy -= ba * v1 + m * self._ay
            fz = -ba * v2 - m * self._az - g * self._press
            en = ey * tx - ex * ty
            self._d2 += g * en * en
            self._wsum += g
        else:
            fx = -ba * v0 - m * self._ax
            fy = -ba * v1 - m * self._ay
            fz = -ba * v2 - m * self._az
        out = self._out
        self._rx[i] = x0
        self._ry[i] = x1
        out[0] = fx
        out[1] = fy
        out[2] = fz
        return out

    def end(self) -> None:
        """Learn from what was felt, then forget this writing's buffers."""
        if not self._active:
            raise RuntimeError("Hand.end called without begin()")
        n_grid = self._learner.params.plan.grid_points
        rx = np.asarray(self._rx)
        ry = np.asarray(self._ry)
        felt: dict[int, np.ndarray] = {}
        for stroke, i0, i1 in self._spans:
            xy = np.stack([rx[i0:i1 + 1], ry[i0:i1 + 1]], axis=1)
            xy = xy[np.isfinite(xy).all(axis=1)]
            if len(xy) >= 2:
                felt[stroke] = resample(xy, n_grid)
        override = math.sqrt(self._d2 / self._wsum) if self._wsum > 0 else 0.0
        self._active = False
        self._rx = self._ry = []
        if self._spans:
            self._learner._learn_from_guidance(self._char, self._key, felt, override,
                                               self._engagement)

    @property
    def active(self) -> bool:
        return self._active
