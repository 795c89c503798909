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

Per tick the hand does scalar arithmetic (:func:`hand_force`, compiled) on one array precomputed
in :meth:`begin` (the intended strokes densely in arc length, the gain per tick, its state); the
returned (3,) array is one buffer overwritten by every call — copy it if you keep it. A
simulated robot whose step is compiled calls the same function itself, through the C pointer
:meth:`GuidedHand.compiled_force` offers (``robot.interface.CompiledHand``), instead of a
Python call per tick: same numbers, no crossing. What the hand felt (the handle's path) is
recorded per tick and learned from in :meth:`end`; the override it felt — the RMS of the part
of p − x across its path — drives its engagement.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import carray, cfunc, njit, types

from teachingbot_cli.control.reference import StrokeWindow
from teachingbot_cli.errors import DataError
from teachingbot_cli.learner.geometry import arc_length, resample
from teachingbot_cli.learner.motor import noisy
from teachingbot_cli.learner.rng import stream

if TYPE_CHECKING:
    from teachingbot_cli.learner.learner import SimulatedLearner

DENSE_STEP_M = 0.0005
"""Arc-length step of the intended strokes the hand looks up per tick (linear in between)."""

# The hand's per-tick data, one float64 array (``GuidedHand.data``): parameters, state, then
# the per-tick gain, stroke slot and felt path, a row per stroke window (offset of its dense
# stroke, 1/step, last index) and the dense strokes (x, y, tangent x, tangent y, each m long).
(H_N, H_INV_DT, H_K, H_B, H_BA, H_M, H_PRESS, H_DRIVE, H_FMAX, H_FMAX2, H_ALPHA,
 H_AX, H_AY, H_AZ, H_HAVE_PV, H_PV0, H_PV1, H_PV2, H_CUR, H_S, H_LX, H_LY, H_D2, H_WSUM,
 H_INV_DS, H_LAST, H_OFF, H_M_CUR, H_GAIN, H_SLOT, H_RX, H_RY, H_WIN, H_HEADER) = range(34)
HAND_OK, HAND_LOST = 0, 1
"""Results of the compiled force: a force, or no position along the stroke (a NaN state)."""


@njit(cache=True, inline="always")
def hand_force(t, x0, x1, v0, v1, v2, d, out):
    """F_h at time ``t`` into ``out`` (3,): the hand's whole per-tick work, on its data ``d``.

    Written as scalar steps in the order of the formula, so that it computes the same numbers
    compiled and interpreted; returns HAND_OK, or HAND_LOST when the progress along the
    stroke is not a finite number (NaN or infinite positions): no index is then computed."""
    n = int(d[H_N])
    i = int(t * d[H_INV_DT] + 0.5)
    if i < 0:
        i = 0
    elif i >= n:
        i = n - 1
    if d[H_HAVE_PV] > 0.0:
        a = d[H_ALPHA]
        inv = d[H_INV_DT]
        d[H_AX] += a * ((v0 - d[H_PV0]) * inv - d[H_AX])
        d[H_AY] += a * ((v1 - d[H_PV1]) * inv - d[H_AY])
        d[H_AZ] += a * ((v2 - d[H_PV2]) * inv - d[H_AZ])
    d[H_HAVE_PV] = 1.0
    d[H_PV0], d[H_PV1], d[H_PV2] = v0, v1, v2
    g = d[int(d[H_GAIN]) + i]
    ba, m = d[H_BA], d[H_M]
    if g > 0.0:
        w = d[int(d[H_SLOT]) + i]
        if w != d[H_CUR]:  # a stroke window opens: progress counts from here
            d[H_CUR] = w
            row = int(d[H_WIN]) + 3 * int(w)
            d[H_OFF], d[H_INV_DS], d[H_LAST] = d[row], d[row + 1], d[row + 2]
            d[H_M_CUR] = d[H_LAST] + 1.0
            d[H_S] = 0.0
        else:
            dx = x0 - d[H_LX]
            dy = x1 - d[H_LY]
            d[H_S] += math.sqrt(dx * dx + dy * dy)
        d[H_LX], d[H_LY] = x0, x1
        u = d[H_S] * d[H_INV_DS]
        if not u >= 0.0 or u == math.inf:
            return HAND_LOST
        last = d[H_LAST]
        if u >= last:  # the hand's stroke is done: no more drive along it (int(u) >= last)
            j, f, drive = int(last) - 1, 1.0, 0.0
        else:
            j = int(u)
            f, drive = u - j, d[H_DRIVE]
        off, mm = int(d[H_OFF]), int(d[H_M_CUR])
        xj, xj1 = d[off + j], d[off + j + 1]
        yj, yj1 = d[off + mm + j], d[off + mm + j + 1]
        ex = xj + f * (xj1 - xj) - x0
        ey = yj + f * (yj1 - yj) - x1
        tx, ty = d[off + 2 * mm + j], d[off + 3 * mm + j]
        along = v0 * tx + v1 * ty
        k, b = d[H_K], d[H_B]
        fx = g * (k * ex - b * (v0 - along * tx) + drive * tx)
        fy = g * (k * ey - b * (v1 - along * ty) + drive * ty)
        f2 = fx * fx + fy * fy
        if f2 > d[H_FMAX2]:  # a writer pushes only so hard
            scale = d[H_FMAX] / math.sqrt(f2)
            fx *= scale
            fy *= scale
        fx -= ba * v0 + m * d[H_AX]
        fy -= ba * v1 + m * d[H_AY]
        fz = -ba * v2 - m * d[H_AZ] - g * d[H_PRESS]
        en = ey * tx - ex * ty
        d[H_D2] += g * en * en
        d[H_WSUM] += g
    else:
        fx = -ba * v0 - m * d[H_AX]
        fy = -ba * v1 - m * d[H_AY]
        fz = -ba * v2 - m * d[H_AZ]
    d[int(d[H_RX]) + i] = x0
    d[int(d[H_RY]) + i] = x1
    out[0] = fx
    out[1] = fy
    out[2] = fz
    return HAND_OK


@cfunc(types.int64(types.float64, types.CPointer(types.float64), types.CPointer(types.float64),
                   types.CPointer(types.float64), types.int64, types.CPointer(types.float64)),
       cache=True)
def _hand_force_c(t, x, v, data, n, out):
    """``hand_force`` behind the C signature of ``robot.interface.CompiledHand`` (compiled into
    it: ``hand_force`` is ``inline="always"``)."""
    return hand_force(t, x[0], x[1], v[0], v[1], v[2], carray(data, n), carray(out, 3))


def _dense_stroke(stroke: np.ndarray, step: float):
    """(x, y, tangent x, tangent y) of a stroke resampled every ``step`` metres of arc length,
    1/step, and the last index."""
    length = float(arc_length(stroke)[-1])
    m = max(2, int(math.ceil(length / step)) + 1)
    xy = resample(stroke, m)
    tan = np.gradient(xy, axis=0)
    norm = np.linalg.norm(tan, axis=1, keepdims=True)
    tan = np.where(norm > 0, tan / np.maximum(norm, 1e-15), [[1.0, 0.0]])
    inv = (m - 1) / length if length > 0 else 0.0
    return np.concatenate([xy[:, 0], xy[:, 1], tan[:, 0], tan[:, 1]]), inv, m - 1


class GuidedHand:
    """The hand of one :class:`~teachingbot_cli.learner.learner.SimulatedLearner`."""

    def __init__(self, learner: SimulatedLearner):
        self._learner = learner
        self._out = np.zeros(3)
        self._active = False
        self.data = np.zeros(H_HEADER)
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
        self._engagement = engagement
        h = p.hand
        header = np.zeros(H_HEADER)
        header[[H_N, H_INV_DT, H_K, H_B, H_BA, H_M, H_PRESS, H_DRIVE, H_FMAX, H_FMAX2]] = (
            n, 1.0 / dt, self._k, self._b, self._ba, self._m, h.press_n, h.drive_n,
            h.max_active_n, h.max_active_n ** 2)
        header[H_ALPHA] = 1.0 - math.exp(-2.0 * math.pi * h.accel_filter_hz * dt)
        header[H_CUR] = -1.0
        windows_table = np.zeros((len(dense), 3))
        at = H_HEADER + 4 * n + windows_table.size
        for row, (_, inv, last) in enumerate(dense):
            windows_table[row] = at, inv, last
            at += 4 * (last + 1)
        header[[H_GAIN, H_SLOT, H_RX, H_RY, H_WIN]] = (H_HEADER, H_HEADER + n, H_HEADER + 2 * n,
                                                      H_HEADER + 3 * n, H_HEADER + 4 * n)
        felt = np.full(2 * n, math.nan)
        self.data = np.concatenate([header, gain, slot.astype(float), felt,
                                    windows_table.ravel()] + [c for c, _, _ in dense])
        self._active = True

    def force(self, t: float, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The hand's force on the handle (N, workspace frame) at time ``t`` of the writing."""
        if not self._active:
            raise RuntimeError("Hand.force called outside begin()/end()")
        out = self._out
        if hand_force(t, x[0], x[1], v[0], v[1], v[2], self.data, out) != HAND_OK:
            raise ValueError("the hand lost its place along the stroke (the handle's position "
                             "is not a number)")
        return out

    def compiled_force(self) -> tuple[int, np.ndarray]:
        """``robot.interface.CompiledHand``: the same force as a C function and its data."""
        if not self._active:
            raise RuntimeError("Hand.compiled_force called outside begin()/end()")
        return _hand_force_c.address, self.data

    def end(self) -> None:
        """Learn from what was felt, then forget this writing's buffers."""
        if not self._active:
            raise RuntimeError("Hand.end called without begin()")
        n_grid = self._learner.params.plan.grid_points
        d, n = self.data, self._n
        rx = d[H_HEADER + 2 * n:H_HEADER + 3 * n]
        ry = d[H_HEADER + 3 * n:H_HEADER + 4 * n]
        felt: dict[int, np.ndarray] = {}
        for stroke, i0, i1 in self._spans:
            xy = np.stack([rx[i0:i1 + 1], ry[i0:i1 + 1]], axis=1)
            xy = xy[np.isfinite(xy).all(axis=1)]
            if len(xy) >= 2:
                felt[stroke] = resample(xy, n_grid)
        d2, wsum = float(d[H_D2]), float(d[H_WSUM])
        override = math.sqrt(d2 / wsum) if wsum > 0 else 0.0
        self._active = False
        self.data = np.zeros(H_HEADER)
        if self._spans:
            self._learner._learn_from_guidance(self._char, self._key, felt, override,
                                               self._engagement)

    @property
    def active(self) -> bool:
        return self._active
