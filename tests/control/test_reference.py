"""The 1 kHz reference: rest-to-rest, smooth, through the waypoints, on time, pen where it must be."""

from __future__ import annotations

import math

import numpy as np
import pytest

from teachingbot_cli.characters.page import Page
from teachingbot_cli.characters.skeleton import resample
from teachingbot_cli.characters.types import PenPath, Waypoints
from teachingbot_cli.control import reference as ref
from teachingbot_cli.control.impedance import StrokeGains
from teachingbot_cli.errors import DataError

R = 0.03  # radius of the half-circle stroke, m


@pytest.fixture
def imp(paper_protocol):
    """Impedance with the printed damping law B = ½√K, which the hand-computed values use (the
    other reference tests take the protocol's own, tests/control/conftest.py)."""
    return paper_protocol.impedance.model_copy(update={"damping_law": "paper"})


def two_strokes() -> Waypoints:
    line = np.c_[np.linspace(-0.05, 0.05, 40), np.zeros(40)]
    th = np.linspace(np.pi, 0, 50)
    arc = np.c_[R * np.cos(th), 0.04 + R * np.sin(th)]
    return Waypoints((line, arc), "m")


def varying_gains(w: Waypoints, imp) -> StrokeGains:
    """K rising along each stroke from 300 to 900 N/m (x), 600 (y), 1200 (z)."""
    ks = []
    for s in w:
        k = np.empty((len(s), 3))
        k[:, 0] = np.linspace(300, 900, len(s))
        k[:, 1] = 600
        k[:, 2] = 1200
        ks.append(k)
    return StrokeGains.from_stiffness(ks, imp)


def character(char_source, page_cfg, char: str, n_total: int = 200) -> Waypoints:
    """Reference-like waypoints from the data's stroke medians, N shared by length."""
    page = Page.from_config(page_cfg, 128)
    strokes = [page.to_metres(np.c_[m[:, 0], 900 - m[:, 1]] * 128 / 1024)
               for m in char_source.get(char).medians]
    lengths = np.array([np.linalg.norm(np.diff(s, axis=0), axis=1).sum() for s in strokes])
    counts = np.maximum(2, np.round(n_total * lengths / lengths.sum()).astype(int))
    return Waypoints(tuple(resample(s, int(n)) for s, n in zip(strokes, counts, strict=True)), "m")


START = (0.12, -0.10, 0.08)


@pytest.fixture
def built(traj, imp):
    w = two_strokes()
    return w, ref.build_reference(w, varying_gains(w, imp), duration_s=2.0, start_m=START,
                                  trajectory=traj, impedance=imp)


def seg_ticks(r, kind):
    return np.concatenate([np.arange(s.start, s.stop + 1) for s in r.segments if s.kind == kind])


# ----------------------------------------------------------------------------- timing
def test_minimum_jerk_by_hand():
    s, ds, dds = ref.minimum_jerk(np.array([0.0, 0.25, 0.5, 1.0]))
    # s(¼) = 10/64 − 15/256 + 6/1024 = 0.1035156; s′(½) = 30·(¼)(¼) = 1.875; s″(¼) = 60·¼·¾·½
    np.testing.assert_allclose(s, [0, 0.10351563, 0.5, 1], atol=1e-8)
    np.testing.assert_allclose(ds, [0, 30 * 0.0625 * 0.5625, 1.875, 0], atol=1e-12)
    np.testing.assert_allclose(dds, [0, 5.625, 0, 0], atol=1e-12)


def test_share_duration_by_hand():
    # proportional 0.5, 0.5, 4 → first two raised to 1, the other 3 s go to the third stroke
    np.testing.assert_allclose(ref.share_duration([1, 1, 8], 5.0, 1.0), [1, 1, 3])
    np.testing.assert_allclose(ref.share_duration([1, 3], 8.0, 1.0), [2, 6])
    np.testing.assert_allclose(ref.share_duration([1, 1, 8], 2.0, 1.0), [1, 1, 1])  # too short
    np.testing.assert_allclose(ref.share_duration([0, 2, 2], 5.0, 1.0), [1, 2, 2])  # a dot


def test_duration_is_writing_time_plus_moves(built, traj):
    w, r = built
    # strokes: polyline lengths 0.1 and 49·2R·sin(π/98) share Δt_c = 2 s
    l0, l1 = 0.1, 49 * 2 * R * math.sin(math.pi / 98)
    t0, t1 = 2.0 * l0 / (l0 + l1), 2.0 * l1 / (l0 + l1)
    above0 = np.array([-0.05, 0.0, 0.01])
    above1 = np.array([-R, 0.04, 0.01])
    end0 = np.array([0.05, 0.0, 0.01])
    move = lambda d, v: max(0.2, 1.875 * d / v)  # noqa: E731
    vertical = move(0.012, 0.1)  # 10 mm up + 2 mm contact depth at 0.1 m/s peak: 0.225 s
    moves = (
        move(np.linalg.norm(np.subtract(START, above0)), 0.2)  # approach
        + move(np.linalg.norm(above1 - end0), 0.2)  # travel
        + 4 * vertical + 2 * 0.05  # two lowers, two lifts, two settles
        + move(0.04, 0.1)  # retreat from 10 mm to 50 mm
    )
    assert (r.n - 1) * r.dt == pytest.approx(2.0 + moves, abs=r.dt / 2 + 1e-12)
    win = r.windows()
    assert [x.stroke for x in win] == [0, 1]
    assert win[0].t_end - win[0].t_start == pytest.approx(t0, abs=r.dt)
    assert win[1].t_end - win[1].t_start == pytest.approx(t1, abs=r.dt)
    kinds = [s.kind for s in r.segments]
    assert kinds == ["approach", "lower", "settle", "stroke", "lift",
                     "travel", "lower", "settle", "stroke", "lift", "retreat"]
    for a, b in zip(r.segments, r.segments[1:], strict=False):
        assert a.stop == b.start
    assert r.segments[-1].stop == r.n - 1


# ----------------------------------------------------------------------------- smoothness
def test_rest_at_both_ends_and_at_every_stroke_boundary(built):
    _, r = built
    for k in (0, r.n - 1):
        assert np.linalg.norm(r.v[k]) == 0 and np.linalg.norm(r.a[k]) < 1e-12
    for seg in r.segments:
        for k in (seg.start, seg.stop):
            assert np.linalg.norm(r.v[k]) < 1e-12, (seg, k)
            assert np.linalg.norm(r.a[k]) < 1e-9, (seg, k)
    np.testing.assert_allclose(r.x[0], START)


def test_velocity_and_acceleration_match_finite_differences(built):
    _, r = built
    # trapezoid rule: x_{k+1} − x_k = dt (v_k + v_{k+1})/2 + O(dt³ · jerk)
    fd = np.diff(r.x, axis=0) / r.dt
    np.testing.assert_allclose(fd, (r.v[1:] + r.v[:-1]) / 2, atol=5e-5)
    fd_a = np.diff(r.v, axis=0) / r.dt
    np.testing.assert_allclose(fd_a, (r.a[1:] + r.a[:-1]) / 2, atol=2e-3)
    assert np.max(np.linalg.norm(r.v, axis=1)) > 0.05  # it does move


def test_no_velocity_or_acceleration_step(traj, imp):
    # A step in v or a would show as a per-tick change that does not shrink with dt; a
    # continuous signal's per-tick change halves when dt halves (bounded derivative).
    w = two_strokes()
    steps = {}
    for dt in (1e-3, 5e-4):
        r = ref.build_reference(w, varying_gains(w, imp), duration_s=2.0, start_m=START,
                                trajectory=traj.model_copy(update={"sample_period_s": dt}),
                                impedance=imp)
        steps[dt] = (np.abs(np.diff(r.v, axis=0)).max(), np.abs(np.diff(r.a, axis=0)).max(),
                     np.abs(np.diff(r.stiffness, axis=0)).max())
    for i in range(3):
        ratio = steps[1e-3][i] / steps[5e-4][i]
        assert 1.7 < ratio < 2.3, (i, steps)
    jerk = steps[1e-3][1] / 1e-3
    assert jerk < 500  # m/s³: bounded (the shortest pen-up moves set it)


def test_stroke_speed_follows_minimum_jerk_in_arc_length(traj, imp):
    # without the corner warp, chord-length spline ≈ arc length: |ẋ| ≈ L·s′(τ)/T along the
    # half-circle (L = πR)
    w = two_strokes()
    r = ref.build_reference(w, varying_gains(w, imp), duration_s=2.0, start_m=START,
                            trajectory=traj.model_copy(update={"corner_length_m": 0.0}),
                            impedance=imp)
    seg = [s for s in r.segments if s.kind == "stroke"][1]
    T = (seg.stop - seg.start) * r.dt
    tau = np.arange(seg.stop - seg.start + 1) / (seg.stop - seg.start)
    speed = np.linalg.norm(r.v[seg.start : seg.stop + 1], axis=1)
    _, ds, _ = ref.minimum_jerk(tau)
    np.testing.assert_allclose(speed, math.pi * R * ds / T, atol=1e-3 * 1.875 * math.pi * R / T)


def _l_stroke(n_leg: int = 30) -> Waypoints:
    """A 60 mm right then 60 mm down stroke (横折): one 90° corner."""
    leg = np.linspace(0, 0.06, n_leg)
    pts = np.r_[np.c_[leg, np.zeros(n_leg)], np.c_[np.full(n_leg - 1, 0.06), -leg[1:]]]
    return Waypoints((pts,), "m")


def test_corner_warp_slows_corners_and_keeps_straights(traj, imp):
    w = _l_stroke()
    gains = StrokeGains.constant(w.counts, 1200, imp)
    peak, at_corner = {}, {}
    # the stroke limits are off: without the warp this corner asks 42 m/s² in 1.2 s and would
    # be stretched (tests/control/test_reference_limits.py)
    no_limits = {"max_stroke_speed_m_s": 1e3, "max_stroke_accel_m_s2": 1e6,
                 "max_stroke_jerk_m_s3": 1e9}
    for lc in (0.0, 0.01):
        r = ref.build_reference(w, gains, duration_s=1.2, start_m=(0, 0, 0.05), impedance=imp,
                                trajectory=traj.model_copy(update={"corner_length_m": lc,
                                                                   **no_limits}))
        idx = np.flatnonzero(r.stroke == 0)
        peak[lc] = np.linalg.norm(r.a[idx], axis=1).max()
        corner = idx[np.linalg.norm(r.x[idx, :2] - [0.06, 0.0], axis=1).argmin()]
        at_corner[lc] = np.linalg.norm(r.v[corner])
        assert (idx[-1] - idx[0]) * r.dt == pytest.approx(1.2, abs=r.dt)
        np.testing.assert_allclose(r.v[idx[[0, -1]]], 0, atol=1e-12)
    assert peak[0.01] < peak[0.0] / 2, peak
    assert at_corner[0.01] < at_corner[0.0] / 2, at_corner
    # a straight stroke has no curvature: the warp leaves minimum-jerk in arc length
    line = Waypoints((np.c_[np.linspace(0, 0.1, 30), np.zeros(30)],), "m")
    r = ref.build_reference(line, StrokeGains.constant((30,), 1200, imp), duration_s=1.0,
                            start_m=(0, 0, 0.05), trajectory=traj, impedance=imp)
    idx = np.flatnonzero(r.stroke == 0)
    _, ds, _ = ref.minimum_jerk(np.linspace(0, 1, len(idx)))
    np.testing.assert_allclose(np.linalg.norm(r.v[idx], axis=1), 0.1 * ds, atol=1e-9)


def test_corner_warp_is_monotone_on_every_study_character(char_source, paper_protocol, traj):
    from scipy.interpolate import CubicSpline

    for char in paper_protocol.characters.set:
        for pts in character(char_source, paper_protocol.page, char):
            u = np.r_[0, np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))]
            spline = CubicSpline(u / u[-1], pts, axis=0)
            warp = ref.corner_warp(spline, traj.corner_length_m, traj.curvature_smoothing_m,
                                   len(pts))
            assert warp is not None, char
            assert warp(0.0) == pytest.approx(0.0, abs=1e-12)
            assert warp(1.0) == pytest.approx(1.0, abs=1e-12)


# ----------------------------------------------------------------------------- geometry
def test_passes_through_every_waypoint_in_order(built):
    w, r = built
    vmax = np.linalg.norm(r.v, axis=1).max()
    for s, pts in enumerate(w):
        idx = np.flatnonzero(r.stroke == s)
        xy = r.x[idx, :2]
        d = np.linalg.norm(xy[None, :, :] - pts[:, None, :], axis=2)
        nearest = d.argmin(axis=1)
        assert d.min(axis=1).max() <= vmax * r.dt / 2 + 1e-9
        assert np.all(np.diff(nearest) > 0)
        np.testing.assert_allclose(xy[0], pts[0], atol=1e-12)
        np.testing.assert_allclose(xy[-1], pts[-1], atol=1e-12)


def test_real_character_with_corners(char_source, paper_protocol, traj, imp):
    w = character(char_source, paper_protocol.page, "乙")
    r = ref.build_reference(w, StrokeGains.constant(w.counts, imp.k_max, imp), duration_s=1.5,
                            start_m=(0.0, 0.0, 0.05), trajectory=traj, impedance=imp)
    vmax = np.linalg.norm(r.v, axis=1).max()
    idx = np.flatnonzero(r.stroke == 0)
    d = np.linalg.norm(r.x[idx, None, :2] - w[0][None], axis=2)
    assert d.min(axis=0).max() <= vmax * r.dt / 2 + 1e-9
    assert np.all(np.diff(d.argmin(axis=0)) > 0)
    # between waypoints the spline stays near the polyline (no overshoot at the corners)
    seg = np.linalg.norm(np.diff(w[0], axis=0), axis=1).max()
    assert np.abs(r.x[idx, :2][:, None] - w[0][None]).sum(-1).min(axis=1).max() < 2 * seg


def test_pen_down_at_contact_depth_and_transfers_above_pen_up(built, traj):
    _, r = built
    down = r.stroke >= 0
    np.testing.assert_allclose(r.x[down, 2], -traj.contact_depth_m, atol=1e-15)
    np.testing.assert_allclose(r.x[seg_ticks(r, "settle"), 2], -traj.contact_depth_m)
    for kind in ("approach", "travel", "retreat"):
        assert np.all(r.x[seg_ticks(r, kind), 2] >= traj.pen_up_height_m - 1e-12), kind
    # the pen moves in the plane only while writing: lower/lift/retreat are vertical
    for kind in ("lower", "lift", "retreat", "settle"):
        for seg in (s for s in r.segments if s.kind == kind):
            xy = r.x[seg.start : seg.stop + 1, :2]
            np.testing.assert_allclose(xy, np.broadcast_to(xy[0], xy.shape), atol=1e-15)
    np.testing.assert_allclose(r.x[-1, 2], traj.retreat_height_m)
    assert np.all(r.x[r.stroke < 0, 2] >= -traj.contact_depth_m - 1e-15)


def test_start_below_pen_up_rises_before_moving(traj, imp):
    w = two_strokes()
    start = (0.1, 0.1, -0.001)  # resting on the paper
    r = ref.build_reference(w, varying_gains(w, imp), duration_s=2.0, start_m=start,
                            trajectory=traj, impedance=imp)
    first, second = r.segments[0], r.segments[1]
    assert (first.kind, second.kind) == ("approach", "approach")
    xy = r.x[first.start : first.stop + 1, :2]
    np.testing.assert_allclose(xy, np.broadcast_to(start[:2], xy.shape), atol=1e-15)
    assert np.all(r.x[second.start : second.stop + 1, 2] >= traj.pen_up_height_m - 1e-12)


def test_dot_and_repeated_waypoints(traj, imp):
    dot = np.array([[0.01, 0.02]])
    stutter = np.array([[0.0, 0.0], [0.0, 0.0], [0.01, 0.0], [0.01, 0.0], [0.02, 0.0]])
    w = Waypoints((dot, stutter), "m")
    r = ref.build_reference(w, StrokeGains.constant(w.counts, 700, imp), duration_s=1.0,
                            start_m=(0, 0, 0.05), trajectory=traj, impedance=imp)
    i0 = np.flatnonzero(r.stroke == 0)
    np.testing.assert_allclose(r.x[i0, :2], np.broadcast_to(dot, (len(i0), 2)))
    assert len(i0) * r.dt >= traj.min_stroke_s
    i1 = np.flatnonzero(r.stroke == 1)
    np.testing.assert_allclose(r.x[i1[[0, -1]], :2], stutter[[0, -1]], atol=1e-12)
    assert np.all(np.isfinite(r.v)) and np.all(np.diff(r.x[i1, 0]) >= -1e-12)


# ----------------------------------------------------------------------------- gains
def test_gains_interpolated_on_strokes_and_transfer_elsewhere(built, imp):
    w, r = built
    k_t = np.asarray(imp.transfer_stiffness)
    for kind in ("approach", "travel", "retreat"):
        np.testing.assert_allclose(r.stiffness[seg_ticks(r, kind)], np.broadcast_to(k_t, (1, 3))
                                   .repeat(len(seg_ticks(r, kind)), 0))
    np.testing.assert_allclose(r.damping[seg_ticks(r, "travel")], 0.5 * np.sqrt(1200.0))
    for s, pts in enumerate(w):
        idx = np.flatnonzero(r.stroke == s)
        # K_x rises linearly along the stroke from 300 to 900 N/m; at each waypoint's nearest
        # tick it is within one tick's change of that waypoint's value
        d = np.linalg.norm(r.x[idx, None, :2] - pts[None], axis=2)
        near = idx[d.argmin(axis=0)]
        want = np.linspace(300, 900, len(pts))
        step = np.abs(np.diff(r.stiffness[idx, 0])).max()
        np.testing.assert_allclose(r.stiffness[near, 0], want, atol=step + 1e-9)
        np.testing.assert_allclose(r.stiffness[idx, 1:], [[600, 1200]] * len(idx))
        np.testing.assert_allclose(r.damping[idx], 0.5 * np.sqrt(r.stiffness[idx]), rtol=2e-3)
    assert r.stiffness.min() >= 300 - 1e-9 and r.stiffness.max() <= 1200 + 1e-9
    # settle holds the first waypoint's gains: the blend from transfer ends before writing
    for seg in (s for s in r.segments if s.kind == "settle"):
        np.testing.assert_allclose(r.stiffness[seg.start : seg.stop + 1, 0], 300)


# ----------------------------------------------------------------------------- recordings
def test_sample_written_waypoints_by_hand():
    path = PenPath((np.array([[0, 0, 0], [1, 0.01, 0], [2, 0.01, 0.01]]),
                    np.array([[3, 0.0, 0.0], [4, 0.0, 0.03]])))
    w = ref.sample_written_waypoints(path, (5, 4))
    np.testing.assert_allclose(
        w[0], [[0, 0], [0.005, 0], [0.01, 0], [0.01, 0.005], [0.01, 0.01]], atol=1e-15
    )
    np.testing.assert_allclose(w[1], [[0, 0], [0, 0.01], [0, 0.02], [0, 0.03]], atol=1e-15)
    assert w.unit == "m"
    assert ref.pen_down_duration(path) == pytest.approx(3.0)


def test_recorded_pen_path_cuts_by_stroke_windows(built):
    w, r = built
    offset = np.array([0.001, -0.002, 0.0])
    path = ref.recorded_pen_path(r, r.x + offset)
    assert len(path) == 2
    for s, win in enumerate(r.windows()):
        assert path.strokes[s][0, 0] == pytest.approx(win.t_start)
        assert path.strokes[s][-1, 0] == pytest.approx(win.t_end)
        again = ref.sample_written_waypoints(path, w.counts)[s] - offset[:2]
        np.testing.assert_allclose(again[[0, -1]], w[s][[0, -1]], atol=1e-12)


# ----------------------------------------------------------------------------- bad input
def _one_line(err) -> str:
    msg = str(err.value)
    assert msg and "\n" not in msg
    return msg


@pytest.mark.parametrize(
    "strokes, unit, duration, start, needle",
    [
        ((np.zeros((0, 2)),), "m", 1.0, START, "stroke 0 of the training waypoints is empty"),
        ((np.array([[0.0, np.nan], [0.01, 0]]),), "m", 1.0, START, "NaN"),
        ((), "m", 1.0, START, "no strokes"),
        ((np.zeros((3, 2)),), "px", 1.0, START, "metres"),
        ((np.zeros((3, 2)),), "m", 0.0, START, "Δt_c = 0.0"),
        ((np.zeros((3, 2)),), "m", -1.0, START, "must be a positive"),
        ((np.zeros((3, 2)),), "m", float("nan"), START, "Δt_c = nan"),
        ((np.zeros((3, 2)),), "m", 1.0, (0.0, 0.0), "start position"),
        ((np.zeros((3, 2)),), "m", 1.0, (0.0, np.nan, 0.0), "start position"),
    ],
)
def test_bad_builder_input_is_a_one_line_error(traj, imp, strokes, unit, duration, start, needle):
    w = Waypoints(strokes, unit)
    gains = StrokeGains.constant([max(len(s), 1) for s in w], 700, imp) if len(w) else None
    with pytest.raises(DataError) as e:
        ref.build_reference(w, gains, duration_s=duration, start_m=start, trajectory=traj,
                            impedance=imp)
    assert needle in _one_line(e)


def test_mismatched_gains_is_a_one_line_error(traj, imp):
    w = two_strokes()
    with pytest.raises(DataError) as e:
        ref.build_reference(w, StrokeGains.constant((40, 49), 700, imp), duration_s=2.0,
                            start_m=START, trajectory=traj, impedance=imp)
    assert "[40, 49]" in _one_line(e) and "[40, 50]" in _one_line(e)


def test_bad_recordings_are_one_line_errors(built):
    _, r = built
    good = PenPath((np.array([[0, 0, 0], [1, 0.01, 0]]),))
    with pytest.raises(DataError) as e:
        ref.sample_written_waypoints(good, (5, 5))
    assert "1 strokes but 2" in _one_line(e)
    with pytest.raises(DataError) as e:
        ref.sample_written_waypoints(PenPath((np.array([[0, np.nan, 0]]),)), (5,))
    assert "NaN" in _one_line(e)
    with pytest.raises(DataError) as e:
        ref.sample_written_waypoints(PenPath((np.zeros((0, 3)),)), (5,))
    assert "empty" in _one_line(e)
    with pytest.raises(DataError) as e:
        ref.recorded_pen_path(r, r.x[:-1])
    assert "one row per reference tick" in _one_line(e)
