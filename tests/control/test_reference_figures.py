"""The reference's own figures: the peaks a stroke's timing is judged by, against the
trajectory it samples (differentiated numerically), and the timing record a session keeps."""

from __future__ import annotations

import numpy as np
import pytest

from teachingbot_cli.control.reference import Reference, StrokeTiming, _Stroke


def l_stroke(n=21):
    a = np.linspace(0.0, 1.0, n)
    leg = np.column_stack([0.04 * a, np.zeros(n)])
    up = np.column_stack([np.full(n - 1, 0.04), 0.03 * a[1:]])
    pts = np.vstack([leg, up])
    return pts, np.full((len(pts), 3), 800.0), np.full((len(pts), 3), 40.0)


@pytest.mark.parametrize("corner", [0.0, 0.004])
def test_peaks_are_those_of_the_sampled_trajectory(corner):
    pts, k, b = l_stroke()
    st = _Stroke(pts, k, b, -0.002, corner_length_m=corner, smoothing_m=0.002 if corner else 0)
    assert (st.warp is not None) == (corner > 0)
    T = 0.8
    tau = np.linspace(0.0, 1.0, 8001)
    x, v, a, *_ = st.sample(tau, T)
    dt = T / (len(tau) - 1)
    j = np.gradient(a, dt, axis=0)
    peaks = st.peaks(tau, T)
    assert peaks[0] == pytest.approx(np.linalg.norm(v, axis=1).max(), rel=1e-9)
    assert peaks[1] == pytest.approx(np.linalg.norm(a, axis=1).max(), rel=1e-9)
    # the warp's third derivative jumps (a cubic spline's): differences round its peaks off
    assert peaks[2] == pytest.approx(np.linalg.norm(j[5:-5], axis=1).max(),
                                     rel=0.05 if corner else 0.002)
    np.testing.assert_allclose(np.gradient(x, dt, axis=0)[5:-5], v[5:-5], atol=2e-4)
    # on a fixed grid each peak scales as T⁻¹, T⁻², T⁻³
    half = st.peaks(tau, T / 2)
    np.testing.assert_allclose(np.array(half) / np.array(peaks), [2.0, 4.0, 8.0], rtol=1e-9)


def test_a_dot_has_no_peaks():
    st = _Stroke(np.array([[0.01, 0.02]]), np.full((1, 3), 800.0), np.full((1, 3), 40.0), 0.0)
    assert st.peaks(np.linspace(0, 1, 11), 0.5) == (0.0, 0.0, 0.0)


def test_the_timing_record():
    timing = (StrokeTiming(0, 1.23456789, 1.5123456789, 0.1234567891, 2.3456789123,
                           34.567891234, "speed"),
              StrokeTiming(1, 0.5, 0.5, 0.05, 1.0, 10.0, "share"))
    z = np.zeros((3, 3))
    ref = Reference(0.001, z, z, z, z, np.zeros(3), timing=timing, requested_s=1.7)
    s = ref.timing_summary()
    assert s == {
        "requested_s": 1.7,
        "pen_down_s": round(2.0123456789, 6),
        "stretch": round(2.0123456789 / 1.73456789, 6),
        "strokes": [
            {"stroke": 0, "share_s": 1.234568, "duration_s": 1.512346,
             "stretch": round(1.5123456789 / 1.23456789, 6), "peak_speed_m_s": 0.123457,
             "peak_accel_m_s2": 2.345679, "peak_jerk_m_s3": 34.567891, "limited_by": "speed"},
            {"stroke": 1, "share_s": 0.5, "duration_s": 0.5, "stretch": 1.0,
             "peak_speed_m_s": 0.05, "peak_accel_m_s2": 1.0, "peak_jerk_m_s3": 10.0,
             "limited_by": "share"},
        ],
    }
    bare = Reference(0.001, z, z, z, z, np.zeros(3))
    assert bare.timing_summary() == {"requested_s": None, "pen_down_s": 0.0, "stretch": 1.0,
                                     "strokes": []}


# ----------------------------------------------------------------------------- built arrays
def test_a_built_reference_is_read_only_and_labels_every_tick(paper_protocol):
    from teachingbot_cli.control import reference as ref
    from tests.control.test_reference import START, two_strokes, varying_gains

    imp = paper_protocol.impedance
    w = two_strokes()
    r = ref.build_reference(w, varying_gains(w, imp), duration_s=2.0, start_m=START,
                            trajectory=paper_protocol.trajectory, impedance=imp)
    for name in ("x", "v", "a", "stiffness", "damping", "stroke", "phase"):
        arr = getattr(r, name)
        assert not arr.flags.writeable, name
        with pytest.raises(ValueError):
            arr[0] = 0
    assert r.stroke.dtype == np.int32 and set(np.unique(r.stroke)) == {-1, 0, 1}
    for seg in r.segments:
        assert seg.stroke in (-1, 0, 1) and seg.start < seg.stop
        if seg.kind == "stroke":
            assert r.phase[seg.start] == 0.0 and r.phase[seg.stop] == 1.0
            assert np.all(r.stroke[seg.start:seg.stop + 1] == seg.stroke)
    assert r.segments[-1].stop == r.n - 1
    assert [s.kind for s in r.segments].count("stroke") == 2


def test_a_stroke_defaults_to_no_corner_warp_and_a_dot_holds_its_gains():
    pts, k, b = l_stroke()
    assert _Stroke(pts, k, b, 0.0).warp is None
    dot = _Stroke(np.array([[0.01, 0.02], [0.01, 0.02]]), np.array([[500.0, 600, 700]] * 2),
                  np.array([[30.0, 40, 50]] * 2), -0.001)
    assert dot.spline is None and dot.length == 0.0
    x, v, a, kk, bb, s = dot.sample(np.linspace(0, 1, 5), 0.2)
    np.testing.assert_array_equal(x, [[0.01, 0.02, -0.001]] * 5)
    np.testing.assert_array_equal(kk, [[500.0, 600, 700]] * 5)
    np.testing.assert_array_equal(bb, [[30.0, 40, 50]] * 5)
    assert np.all(v == 0) and np.all(a == 0)


def test_two_waypoints_make_a_line_and_repeated_ones_are_dropped():
    k, b = np.full((3, 3), 800.0), np.full((3, 3), 40.0)
    st = _Stroke(np.array([[0.0, 0.0], [0.0, 0.0], [0.03, 0.04]]), k, b, 0.0,
                 corner_length_m=0.004)
    assert len(st.points) == 2 and st.length == pytest.approx(0.05)
    assert st.spline is not None and st.warp is None  # no corner on a line
    x, *_ = st.sample(np.array([0.0, 1.0]), 0.5)
    np.testing.assert_allclose(x[:, :2], [[0.0, 0.0], [0.03, 0.04]], atol=1e-12)


def test_recordings_refused_with_their_reason():
    from teachingbot_cli.characters.types import PenPath
    from teachingbot_cli.control.reference import (
        pen_down_duration,
        recorded_pen_path,
        sample_written_waypoints,
    )
    from teachingbot_cli.errors import DataError

    with pytest.raises(DataError, match="^pen path has no strokes$"):
        pen_down_duration(PenPath(()))
    one = PenPath((np.array([[0.1, 0.0, 0.0], [0.4, 0.01, 0.0]]),))
    assert pen_down_duration(one) == pytest.approx(0.3)
    with pytest.raises(DataError, match="^stroke 0: cannot resample to 0 points$"):
        sample_written_waypoints(one, [0])
    single = sample_written_waypoints(one, [1])
    assert single.strokes[0].shape == (1, 2)
    two = sample_written_waypoints(one, [3])
    np.testing.assert_allclose(two.strokes[0], [[0.0, 0.0], [0.005, 0.0], [0.01, 0.0]])
    z = np.zeros((4, 3))
    r = Reference(0.001, z, z, z, z, np.array([-1, 0, 0, -1]))
    with pytest.raises(DataError, match=r"^recorded positions have shape \(4, 1\); expected "
                                        r"\(4, ≥2\), one row per reference tick$"):
        recorded_pen_path(r, np.zeros((4, 1)))
    (stroke,) = recorded_pen_path(r, np.array([[0, 0], [1, 2], [3, 4], [5, 6]])).strokes
    np.testing.assert_allclose(stroke, [[0.001, 1, 2], [0.002, 3, 4]])


def test_share_duration_edges():
    from teachingbot_cli.control.reference import share_duration

    np.testing.assert_allclose(share_duration([1.0, 1.0], 1.0, 0.5), [0.5, 0.5])  # exactly n·min
    np.testing.assert_allclose(share_duration([1.0, 0.0], 2.0, 0.5), [1.5, 0.5])  # a dot
    np.testing.assert_allclose(share_duration([3.0, 1.0], 2.0, 0.5), [1.5, 0.5])  # exactly min
    np.testing.assert_allclose(share_duration([1, 3], 4, 0.5), [1.0, 3.0])  # integers
