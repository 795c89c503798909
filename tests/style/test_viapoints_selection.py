"""Via-point selection in the cases the study reaches less often: without endpoints, on strokes
with fewer corners than H, on very short strokes, ranked by the learner's deviation; and every
refusal with its message."""

from __future__ import annotations

import numpy as np
import pytest

from teachingbot_cli.errors import DataError, TBError
from teachingbot_cli.style.viapoints import curvature, select_viapoints
from tests.style.test_viapoints import cfg, zigzag


def straight(n):
    return np.column_stack([np.linspace(0.0, 0.1, n), np.zeros(n)])


def test_corners_without_endpoints():
    v = select_viapoints(zigzag(201), 3, cfg(include_endpoints=False))
    np.testing.assert_array_equal(v.indices, [50, 100, 150])
    assert v.kinds == ("curvature",) * 3
    assert v.score[0] == v.score[-1] == 0.0


def test_a_straight_stroke_without_endpoints_is_spaced_half_a_gap_from_its_ends():
    v = select_viapoints(straight(101), 4, cfg(include_endpoints=False))
    np.testing.assert_array_equal(v.indices, [12, 38, 62, 88])  # (k + ½)/4 of 100, rounded
    assert v.kinds == ("fill",) * 4
    v = select_viapoints(straight(101), 3, cfg(include_endpoints=True))
    np.testing.assert_array_equal(v.indices, [0, 50, 100])
    assert v.kinds == ("endpoint", "fill", "endpoint")


def test_fill_after_corners_without_endpoints_keeps_half_gaps_at_the_ends():
    """One corner at ½, two fill points: each farthest from the corner and from its end
    (which counts at half distance), t = 1/6 and 5/6 — a gap to the end half the gap to the
    corner."""
    pts = resample_l(201)
    v = select_viapoints(pts, 3, cfg(include_endpoints=False))
    assert v.kinds.count("curvature") == 1 and 100 in v.indices.tolist()
    np.testing.assert_array_equal(v.indices, [33, 100, 166])
    assert v.kinds == ("fill", "curvature", "fill")


def test_fill_after_corners_with_endpoints():
    pts = resample_l(201)
    v = select_viapoints(pts, 4, cfg(include_endpoints=True))
    np.testing.assert_array_equal(v.indices, [0, 50, 100, 200])
    assert v.kinds == ("endpoint", "fill", "curvature", "endpoint")


def resample_l(n):
    """An L: one corner, exactly half way."""
    from tests.style.conftest import resample

    return resample(np.array([[0.0, 0.0], [0.05, 0.0], [0.05, 0.05]]), n)


def test_rounding_collisions_on_a_short_stroke_still_give_h_distinct_points():
    v = select_viapoints(straight(5), 4, cfg(include_endpoints=False))
    assert len(set(v.indices.tolist())) == 4
    np.testing.assert_array_equal(v.indices, [0, 2, 3, 4])
    v = select_viapoints(straight(3), 3, cfg(include_endpoints=True))
    np.testing.assert_array_equal(v.indices, [0, 1, 2])


def test_h_of_one_without_endpoints():
    v = select_viapoints(zigzag(201), 1, cfg(include_endpoints=False))
    assert len(v) == 1 and v.kinds == ("curvature",) and v.indices[0] in (50, 100, 150)
    v = select_viapoints(straight(11), 1, cfg(include_endpoints=False))
    np.testing.assert_array_equal(v.indices, [5])


def test_min_curvature_keeps_gentle_bends_out():
    """A circle arc of radius 4 cm has κ = 25 /m everywhere: above the threshold it ranks,
    at or below it is straight and the via-points are spread evenly."""
    a = np.linspace(0.0, 1.5, 151)
    arc = np.column_stack([0.04 * np.cos(a), 0.04 * np.sin(a)])
    v = select_viapoints(arc, 3, cfg(min_curvature=30.0))
    assert v.kinds == ("endpoint", "fill", "endpoint")
    np.testing.assert_array_equal(v.indices, [0, 75, 150])
    assert np.all(v.score == 0.0)
    v = select_viapoints(arc, 3, cfg(min_curvature=20.0))
    assert v.kinds == ("endpoint", "curvature", "endpoint")
    assert np.all(v.score[1:-1] > 20.0)


def test_spacing_at_exactly_the_minimum_is_allowed():
    v = select_viapoints(zigzag(201), 5, cfg(min_spacing=0.25))
    np.testing.assert_array_equal(v.indices, [0, 50, 100, 150, 200])
    assert v.kinds.count("curvature") == 3


def test_deviation_ranking_without_deviation_anywhere_is_curvature_ranking():
    z = zigzag(201)
    by_k = select_viapoints(z, 5, cfg())
    v = select_viapoints(z, 5, cfg(ranking="curvature_x_deviation"), np.zeros(201))
    np.testing.assert_array_equal(v.indices, by_k.indices)
    np.testing.assert_array_equal(v.score, by_k.score)


def test_deviation_scales_the_score_by_its_maximum():
    z = zigzag(201)
    dev = np.linspace(0.0, 0.004, 201)
    v = select_viapoints(z, 5, cfg(ranking="curvature_x_deviation"), dev)
    k = curvature(z)
    want = k * dev / 0.004
    want[k < 5.0] = 0.0
    want[[0, -1]] = 0.0
    np.testing.assert_allclose(v.score, want)
    np.testing.assert_array_equal(v.curvature, k)


def test_ties_in_score_go_to_the_higher_curvature_then_the_earlier_phase():
    z = zigzag(201)
    dev = np.zeros(201)
    dev[[50, 150]] = 0.002  # the same deviation at two corners
    v = select_viapoints(z, 3, cfg(ranking="curvature_x_deviation", min_spacing=0.0), dev)
    assert v.kinds == ("endpoint", "curvature", "endpoint")
    assert v.indices[1] == 50


@pytest.mark.parametrize("dev, needle", [
    (np.ones(10), "deviation must be 201 finite non-negative distances"),
    (np.full(201, np.nan), "deviation must be 201 finite non-negative distances"),
    (-np.ones(201), "deviation must be 201 finite non-negative distances"),
    (None, "ranking 'curvature_x_deviation' needs the learner's deviation"),
])
def test_bad_deviations_are_refused(dev, needle):
    with pytest.raises((DataError, TBError), match=needle):
        select_viapoints(zigzag(201), 5, cfg(ranking="curvature_x_deviation"), dev)


def test_a_deviation_of_nested_lists_is_flattened():
    v = select_viapoints(zigzag(201), 5, cfg(ranking="curvature_x_deviation"),
                         [[d] for d in np.linspace(0.0, 0.004, 201)])
    assert len(v) == 5


@pytest.mark.parametrize("h, err, needle", [
    (0, TBError, "H = 0: at least one via-point is needed"),
    (2.0, TBError, "H = 2.0: at least one via-point is needed"),
    (202, DataError, "H = 202 via-points asked of a stroke with 201 waypoints"),
])
def test_impossible_h(h, err, needle):
    with pytest.raises(err, match=needle):
        select_viapoints(zigzag(201), h, cfg())


def test_h_may_be_numpy_and_may_equal_the_waypoint_count():
    assert len(select_viapoints(zigzag(201), np.int64(5), cfg())) == 5
    v = select_viapoints(straight(6), 6, cfg(include_endpoints=False))
    np.testing.assert_array_equal(v.indices, np.arange(6))


def test_endpoints_need_two():
    with pytest.raises(TBError, match="include_endpoints needs H >= 2"):
        select_viapoints(zigzag(201), 1, cfg(include_endpoints=True))


def test_curvature_edges():
    np.testing.assert_array_equal(curvature(np.array([[0.0, 0.0], [0.01, 0.0]])), [0.0, 0.0])
    assert curvature(np.array([[0.0, 0.0], [0.01, 0.0], [0.01, 0.01]])).shape == (3,)
    still = np.zeros((5, 2))
    np.testing.assert_array_equal(curvature(still), np.zeros(5))
    # a stroke that stops half way: κ = 0 where it does not move
    pause = np.vstack([straight(11)[:6], np.tile(straight(11)[5], (5, 1)), straight(11)[6:]])
    k = curvature(pause)
    assert np.all(np.isfinite(k))


def test_three_waypoints_have_a_curvature():
    """Three points on a circle of radius r: κ = 1/r at the middle one."""
    r = 0.02
    a = np.array([0.0, 0.1, 0.2])
    k = curvature(np.column_stack([r * np.cos(a), r * np.sin(a)]))
    assert k[1] == pytest.approx(1 / r, rel=0.02)


def test_curvature_at_the_ends_of_a_circle():
    """Second-order differences at the ends too: the ends of an arc are as curved as its
    middle."""
    r = 0.04
    a = np.linspace(0.2, 2.5, 300)
    k = curvature(np.column_stack([r * np.cos(a), r * np.sin(a)]))
    np.testing.assert_allclose(k[[0, -1]], 1 / r, rtol=1e-3)


def test_curvature_of_a_microscopic_arc():
    """The 'not moving' threshold is relative to the stroke's own speed."""
    r = 1e-7
    a = np.linspace(0.0, 2.0, 50)
    k = curvature(np.column_stack([r * np.cos(a), r * np.sin(a)]))
    np.testing.assert_allclose(k[1:-1], 1 / r, rtol=1e-3)


def test_smoothing_is_a_gaussian_of_sigma_in_phase_held_at_the_ends():
    from scipy.ndimage import gaussian_filter1d

    z = zigzag(101)
    n = len(z)
    p = gaussian_filter1d(z, 0.03 * (n - 1), axis=0, mode="nearest")
    dt = 1.0 / (n - 1)
    d1 = np.gradient(p, dt, axis=0, edge_order=2)
    d2 = np.gradient(d1, dt, axis=0, edge_order=2)
    want = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.hypot(d1[:, 0], d1[:, 1]) ** 3
    np.testing.assert_allclose(curvature(z, smoothing=0.03), want, rtol=1e-9)


def test_selection_uses_the_configured_smoothing():
    rng = np.random.default_rng(4)
    noisy = zigzag(201) + rng.normal(size=(201, 2)) * 1e-4
    v = select_viapoints(noisy, 5, cfg(smoothing=0.01))
    np.testing.assert_allclose(v.curvature, curvature(noisy, 0.01))
    assert v.indices[1:-1] == pytest.approx([50, 100, 150], abs=4)


def test_every_interior_waypoint_of_an_arc_can_be_a_candidate_but_no_endpoint():
    """An arc is curved at every waypoint, its ends included: with no spacing, H = n − 1
    without endpoints takes all n − 2 interior waypoints by curvature and one fill."""
    a = np.linspace(0.0, 1.5, 11)
    arc = np.column_stack([0.04 * np.cos(a), 0.04 * np.sin(a)])
    v = select_viapoints(arc, 10, cfg(include_endpoints=False, min_spacing=0.0))
    assert v.kinds.count("curvature") == 9 and v.kinds.count("fill") == 1
    assert v.kinds[1:-1] == ("curvature",) * 8
    assert v.score[0] == v.score[-1] == 0.0 and v.curvature[0] > 5.0


def test_with_no_curvature_threshold_every_interior_waypoint_ranks():
    v = select_viapoints(straight(11), 4, cfg(min_curvature=0.0, min_spacing=0.0))
    assert v.kinds == ("endpoint", "curvature", "curvature", "endpoint")


def test_endpoints_with_h_of_two_are_just_the_ends():
    v = select_viapoints(zigzag(201), 2, cfg(include_endpoints=True))
    np.testing.assert_array_equal(v.indices, [0, 200])
    assert v.kinds == ("endpoint", "endpoint")


def test_equal_scores_go_to_the_sharper_bend():
    """With the deviation zero at every bend, all candidates score 0: the sharpest first."""
    z = zigzag(201)
    dev = np.zeros(201)
    dev[25] = 0.003  # on a straight part: straight waypoints never rank
    v = select_viapoints(z, 3, cfg(ranking="curvature_x_deviation", min_spacing=0.0), dev)
    k = curvature(z)
    assert v.kinds[1] == "curvature" and k[v.indices[1]] == k[1:-1].max()


@pytest.mark.parametrize("points, needle", [
    (np.zeros((3, 3)), r"via-points: reference stroke must be an \(n, 2\) array"),
    (np.zeros((1, 2)), r"via-points: reference stroke has 1 waypoint\(s\)"),
])
def test_a_bad_reference_is_named(points, needle):
    with pytest.raises(DataError, match="^" + needle):
        select_viapoints(points, 1, cfg(include_endpoints=False))
    with pytest.raises(DataError, match="^" + needle.replace("via-points: reference stroke",
                                                             "curvature")):
        curvature(points)


def test_the_endpoint_refusal_says_why():
    with pytest.raises(TBError, match=r"^via-points: include_endpoints needs H >= 2 \(both ends "
                                      r"count\)$"):
        select_viapoints(zigzag(201), 1, cfg(include_endpoints=True))
