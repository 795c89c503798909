"""Stroke speed, acceleration and jerk limits: a stroke is stretched in time, never clipped.

Hand-computed cases use the minimum-jerk profile's peaks for a straight stroke of length L
written in T: |ẋ|max = 1.875 L/T (τ = ½), |ẍ|max = (10/√3) L/T = 5.7735 L/T² (τ = ½ ∓ √3/6),
|x⃛|max = 60 L/T³ (at both ends).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from teachingbot_cli.characters.types import Waypoints
from teachingbot_cli.control import reference as ref
from teachingbot_cli.control.config import TrajectoryConfig
from teachingbot_cli.control.impedance import StrokeGains
from teachingbot_cli.errors import DataError
from tests.control.test_reference import character

L = 0.14  # m, the straight stroke
START = (0.0, 0.05, 0.05)
OFF = {"max_stroke_speed_m_s": 1e3, "max_stroke_accel_m_s2": 1e6, "max_stroke_jerk_m_s3": 1e9}


def limited(traj, **limits):
    """The protocol's trajectory with the given limits and the others switched off."""
    return traj.model_copy(update={**OFF, **limits})


def line(n: int = 141) -> Waypoints:
    return Waypoints((np.c_[np.linspace(-L / 2, L / 2, n), np.zeros(n)],), "m")


def build(w, traj, imp, duration_s, start=START):
    return ref.build_reference(w, StrokeGains.constant(w.counts, 1200, imp),
                               duration_s=duration_s, start_m=start, trajectory=traj,
                               impedance=imp)


def stroke_ticks(r, s=0):
    return np.flatnonzero(r.stroke == s)


def peaks(r, s=0):
    i = stroke_ticks(r, s)
    return (np.linalg.norm(r.v[i], axis=1).max(), np.linalg.norm(r.a[i], axis=1).max())


def written_s(r, s=0):
    i = stroke_ticks(r, s)
    return (i[-1] - i[0]) * r.dt


def test_limits_have_no_defaults():
    for key in OFF:
        assert TrajectoryConfig.model_fields[key].is_required(), key


# ----------------------------------------------------------------------------- hand-computed
def test_speed_limit_stretches_a_line_to_exactly_meet_it(traj, imp):
    # share 0.5 s: 1.875·0.14/0.5 = 0.525 m/s > 0.3 → T = 1.875·0.14/0.3 = 0.875 s
    r = build(line(), limited(traj, max_stroke_speed_m_s=0.3), imp, 0.5)
    T, dt = 1.875 * L / 0.3, r.dt
    assert T == pytest.approx(0.875)
    assert T <= written_s(r) <= T + 2 * dt
    v, _ = peaks(r)
    assert v <= 0.3 + 1e-12
    assert v >= 0.3 * (1 - 2 * dt / T)
    (t,) = r.timing
    assert (t.limited_by, t.share_s) == ("speed", 0.5)
    assert t.stretch == pytest.approx(T / 0.5, abs=2 * dt / 0.5)
    assert r.stretch == t.stretch and r.requested_s == 0.5
    assert t.peak_speed_m_s == pytest.approx(v, rel=1e-9)


def test_acceleration_limit_stretches_a_line_to_exactly_meet_it(traj, imp):
    # a_peak = 5.7735 L/T² = 2 m/s² → T = √(5.7735·0.14/2) = 0.6357 s (share 0.4 s)
    r = build(line(), limited(traj, max_stroke_accel_m_s2=2.0), imp, 0.4)
    T, dt = math.sqrt(10 / math.sqrt(3) * L / 2.0), r.dt
    assert T == pytest.approx(0.63572, abs=1e-5)
    assert T <= written_s(r) <= T + 2 * dt
    _, a = peaks(r)
    assert a <= 2.0 + 1e-12
    assert a >= 2.0 * (1 - 4 * dt / T)  # a ∝ T⁻²: at most 2 ticks longer than T
    assert r.timing[0].limited_by == "acceleration"


def test_jerk_limit_stretches_a_line_to_exactly_meet_it(traj, imp):
    # j_peak = 60 L/T³ = 100 m/s³ → T = ∛(60·0.14/100) = 0.4380 s (share 0.3 s)
    r = build(line(), limited(traj, max_stroke_jerk_m_s3=100.0), imp, 0.3)
    T, dt = (60 * L / 100.0) ** (1 / 3), r.dt
    assert T <= written_s(r) <= T + 2 * dt
    i = stroke_ticks(r)
    jerk = np.linalg.norm(np.diff(r.a[i[0]:i[-1] + 1], axis=0), axis=1).max() / dt
    assert jerk <= 100.0  # per-tick change of ẍ_d: the inertia feed-forward's torque steps
    assert r.timing[0].peak_jerk_m_s3 <= 100.0
    assert r.timing[0].peak_jerk_m_s3 >= 100.0 * (1 - 6 * dt / T)
    assert r.timing[0].limited_by == "jerk"


def test_the_binding_limit_sets_the_duration(traj, imp):
    # speed asks 0.875 s, acceleration 0.6357 s: speed binds
    r = build(line(), limited(traj, max_stroke_speed_m_s=0.3, max_stroke_accel_m_s2=2.0),
              imp, 0.4)
    assert r.timing[0].limited_by == "speed"
    assert 0.875 <= written_s(r) <= 0.875 + 2 * r.dt


def test_the_paper_limits_on_a_fast_line(traj, imp):
    # the paper's 0.30 m/s: a 0.14 m line in 0.25 s (0.3 s after min_stroke_s) is slowed
    r = build(line(), traj, imp, 0.25)
    v, a = peaks(r)
    assert v <= traj.max_stroke_speed_m_s + 1e-12 and a <= traj.max_stroke_accel_m_s2
    assert r.timing[0].share_s == traj.min_stroke_s
    assert written_s(r) >= 1.875 * L / traj.max_stroke_speed_m_s


# ----------------------------------------------------------------------------- the profile stays
def wiggle(n: int = 200) -> Waypoints:
    """A 0.12 m stroke with a ±3 mm wiggle every 15 mm, like a rough training sample."""
    x = np.linspace(-0.06, 0.06, n)
    return Waypoints((np.c_[x, 0.003 * np.sin(2 * np.pi * x / 0.015)],), "m")


def test_a_wiggly_path_is_slowed_not_clipped(traj, imp):
    w = wiggle()
    fast = build(w, limited(traj), imp, 1.0)
    slow = build(w, traj, imp, 1.0)
    v0, a0 = peaks(fast)
    assert a0 > 3 * traj.max_stroke_accel_m_s2  # the share alone asks too much
    v1, a1 = peaks(slow)
    assert v1 <= traj.max_stroke_speed_m_s + 1e-12
    assert a1 <= traj.max_stroke_accel_m_s2 + 1e-12
    assert slow.timing[0].peak_jerk_m_s3 <= traj.max_stroke_jerk_m_s3
    T0, T1 = written_s(fast), written_s(slow)
    assert T1 > 1.5 * T0
    # same path, same time law in τ = t/T: x(τ), ẋ·T and u(τ) agree (to the error of linear
    # interpolation between the fast reference's ticks: at most one tick's change)
    i0, i1 = stroke_ticks(fast), stroke_ticks(slow)
    tau0, tau1 = np.linspace(0, 1, len(i0)), np.linspace(0, 1, len(i1))

    def agree(f0, f1):
        tol = np.abs(np.diff(f0)).max()
        np.testing.assert_allclose(f1, np.interp(tau1, tau0, f0), atol=tol)

    for p in range(2):
        agree(fast.x[i0, p], slow.x[i1, p])
        agree(fast.v[i0, p] * T0, slow.v[i1, p] * T1)
    agree(fast.phase[i0], slow.phase[i1])
    # a stretched stroke passes through the same waypoints
    d = np.linalg.norm(slow.x[i1, None, :2] - w[0][None], axis=2)
    assert d.min(axis=0).max() <= v1 * slow.dt / 2 + 1e-9


def test_stretched_reference_is_smooth_and_at_rest_at_every_boundary(traj, imp):
    r = build(wiggle(), traj, imp, 1.0)
    for seg in r.segments:
        for k in (seg.start, seg.stop):
            assert np.linalg.norm(r.v[k]) < 1e-12, (seg, k)
            assert np.linalg.norm(r.a[k]) < 1e-9, (seg, k)
    # ẋ_d is the derivative of x_d: the trapezoid rule's error is dt²/12·|x⃛| ≤ dt²/12·j_max
    dt, j_max = r.dt, traj.max_stroke_jerk_m_s3
    fd = np.diff(r.x, axis=0) / dt
    np.testing.assert_allclose(fd, (r.v[1:] + r.v[:-1]) / 2, atol=1.1 * dt**2 / 12 * j_max)
    # no velocity or acceleration step: per tick ẋ_d changes by ≤ a_max·dt and, while the pen
    # writes, ẍ_d by ≤ j_max·dt (pen-up moves are gentler than the stroke limits)
    assert np.linalg.norm(np.diff(r.v, axis=0), axis=1).max() <= traj.max_stroke_accel_m_s2 * dt
    i = stroke_ticks(r)
    jerk = np.linalg.norm(np.diff(r.a[i[0]:i[-1] + 1], axis=0), axis=1) / dt
    assert jerk.max() <= 1.05 * j_max
    assert np.linalg.norm(np.diff(r.a, axis=0), axis=1).max() / dt <= 1.05 * j_max


# ----------------------------------------------------------------------------- unchanged strokes
def test_within_limit_strokes_are_bit_identical(traj, imp):
    """A writing whose shares are within the limits is exactly the unlimited builder's; in a
    writing where only the second stroke is too fast, the first is untouched."""
    slow_line = line()
    a, b = build(slow_line, traj, imp, 2.0), build(slow_line, limited(traj), imp, 2.0)
    for f in ("x", "v", "a", "stiffness", "damping", "stroke", "phase"):
        assert np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True), f
    assert a.segments == b.segments
    assert a.stretch == 1.0 and a.timing[0].limited_by == "share"
    assert a.timing[0].duration_s == a.timing[0].share_s == 2.0
    # lengths 0.02 and 0.14 m share Δt_c = 0.8 s: 0.1 s → min_stroke_s = 0.3 s (0.125 m/s,
    # 1.3 m/s², 44 m/s³: within) and 0.5 s (0.525 m/s: too fast)
    short = np.c_[np.linspace(0, 0.02, 21), np.full(21, 0.05)]
    w = Waypoints((short, slow_line[0]), "m")
    lim, free = build(w, traj, imp, 0.8), build(w, limited(traj), imp, 0.8)
    assert [t.limited_by for t in lim.timing] == ["share", "speed"]
    i = stroke_ticks(free, 0)
    assert np.array_equal(stroke_ticks(lim, 0), i)
    for f in ("x", "v", "a", "stiffness"):
        assert np.array_equal(getattr(lim, f)[i], getattr(free, f)[i]), f
    assert [t.share_s for t in lim.timing] == pytest.approx([0.3, 0.5])
    assert lim.pen_down_s > free.pen_down_s == pytest.approx(0.8)
    assert lim.stretch == pytest.approx(lim.pen_down_s / 0.8)


def test_never_shorter_than_the_share(char_source, paper_protocol, traj, imp):
    for char in ("乙", "山", "田"):
        w = character(char_source, paper_protocol.page, char)
        for dur in (1.0, 3.0, 8.0):
            r = build(w, traj, imp, dur)
            shares = ref.share_duration(ref.stroke_lengths(w), dur, traj.min_stroke_s)
            for t, share, win in zip(r.timing, shares, r.windows(), strict=True):
                assert t.share_s == share and t.duration_s >= share
                assert win.t_end - win.t_start >= share - r.dt
                assert (t.limited_by == "share") == (t.duration_s == share)
                v, a = peaks(r, t.stroke)
                assert v <= traj.max_stroke_speed_m_s + 1e-12
                assert a <= traj.max_stroke_accel_m_s2 + 1e-12


def test_timing_summary_is_json(traj, imp):
    import json

    r = build(line(), traj, imp, 0.25)
    d = json.loads(json.dumps(r.timing_summary()))
    assert d["requested_s"] == 0.25 and d["strokes"][0]["limited_by"] == "speed"
    assert d["stretch"] == pytest.approx(r.stretch, abs=1e-6)


def test_a_non_finite_profile_is_a_one_line_error():
    class Broken:
        def peaks(self, tau, T):
            return 0.1, float("nan"), 1.0

    limits = ref.StrokeLimits(0.3, 10.0, 5000.0)
    with pytest.raises(DataError) as e:
        ref.stroke_duration(Broken(), 1.0, 0.5, 0.001, limits, index=2)
    msg = str(e.value)
    assert "\n" not in msg and "stroke 2" in msg and "non-finite" in msg


def test_stroke_duration_by_hand_at_an_offset_start(traj, imp):
    """Started mid-tick (0.2504 s), a 0.5 s share of the 0.14 m line at v_max = 0.3 m/s still
    gets ≥ 0.875 s of ticks, and the 0.4 s share at v_max = 1 m/s is kept exactly."""
    w = line()
    stroke = ref._Stroke(w[0], np.full((len(w[0]), 3), 1200.0), np.full((len(w[0]), 3), 50.0),
                         -0.002, traj.corner_length_m, traj.curvature_smoothing_m)
    t = ref.stroke_duration(stroke, 0.5, 0.2504, 0.001, ref.StrokeLimits(0.3, 1e6, 1e9))
    n = round((0.2504 + t.duration_s) / 0.001) - round(0.2504 / 0.001)
    assert 0.875 <= n * 0.001 <= 0.877 and t.limited_by == "speed"
    assert t.peak_speed_m_s == pytest.approx(1.875 * L / (n * 0.001), rel=1e-6)
    kept = ref.stroke_duration(stroke, 0.4, 0.2504, 0.001, ref.StrokeLimits(1.0, 1e6, 1e9))
    assert (kept.duration_s, kept.limited_by, kept.stretch) == (0.4, "share", 1.0)
