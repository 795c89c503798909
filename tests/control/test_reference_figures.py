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
