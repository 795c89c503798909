"""The metrics' choices and refusals one by one: both centres, every stroke weight, the
protocol's configuration, D over writings, and each bad input with its full message."""

from __future__ import annotations

import numpy as np
import pytest

from teachingbot_cli import dtw
from teachingbot_cli.analysis import metrics as M
from teachingbot_cli.errors import DataError
from tests.analysis.test_metrics import hand_made_ticks, naive_dtw, wp

# an L and a bar: the mean of the waypoints and the centre of the box differ
REF = wp([[0, 0], [4, 0], [8, 0], [8, 2]], [[2, 6], [2, 8]])
WRITTEN = wp([[1, 1], [5, 0], [9, 1], [9, 4]], [[3, 6], [2, 9], [2, 10]])


def test_centres():
    pts = REF.concatenated()
    np.testing.assert_allclose(M.centre(REF), pts.mean(axis=0))
    np.testing.assert_allclose(M.centre(REF, "mean"), [24 / 6, 16 / 6])
    np.testing.assert_allclose(M.centre(REF, "bbox"), [4.0, 4.0])
    with pytest.raises(ValueError, match="^centre 'median': use 'mean' or 'bbox'$"):
        M.centre(REF, "median")


@pytest.mark.parametrize("how", ["mean", "bbox"])
def test_m1_moves_the_written_centre_onto_the_references(how):
    w = WRITTEN.concatenated()
    r = REF.concatenated()
    moved = w - M.centre(WRITTEN, how) + M.centre(REF, how)
    assert M.m1(WRITTEN, REF, centre_by=how) == pytest.approx(naive_dtw(moved, r))
    other = "bbox" if how == "mean" else "mean"
    assert M.m1(WRITTEN, REF, centre_by=how) != pytest.approx(M.m1(WRITTEN, REF, centre_by=other))


def test_m2_per_stroke_starts_each_written_stroke_at_the_references_start():
    d = M.m2_per_stroke(WRITTEN, REF)
    for s, (w, r) in enumerate(zip(WRITTEN.strokes, REF.strokes, strict=True)):
        assert d[s] == pytest.approx(naive_dtw(w - w[0] + r[0], r))
    assert d.shape == (2,)


def test_stroke_lengths_and_weights():
    np.testing.assert_allclose(M.stroke_lengths(REF), [10.0, 2.0])
    np.testing.assert_allclose(M.stroke_weights(REF), [10.0, 2.0])
    np.testing.assert_allclose(M.stroke_weights(REF, "length"), [10.0, 2.0])
    w = M.stroke_weights(REF, "points")
    assert w.dtype == float and w.tolist() == [4.0, 2.0]
    assert M.stroke_weights(REF, "equal").tolist() == [1.0, 1.0]
    dots = wp([[1, 1]], [[2, 2], [2, 2]])
    assert M.stroke_weights(dots, "length").tolist() == [1.0, 1.0]  # no length anywhere
    with pytest.raises(ValueError, match="^stroke weight 'ink': use 'length', 'points' or "
                                         "'equal'$"):
        M.stroke_weights(REF, "ink")


@pytest.mark.parametrize("weight, lam", [("length", [10, 2]), ("points", [4, 2]),
                                         ("equal", [1, 1])])
def test_m2_is_the_weighted_mean(weight, lam):
    d = M.m2_per_stroke(WRITTEN, REF)
    assert M.m2(WRITTEN, REF, weight=weight) == pytest.approx(np.dot(lam, d) / sum(lam))
    assert M.m2(WRITTEN, REF) == pytest.approx(np.dot([10, 2], d) / 12)


def test_metric_by_name_with_and_without_a_configuration():
    assert M.metric("m1", WRITTEN, REF) == M.m1(WRITTEN, REF, centre_by="mean")
    assert M.metric("m2", WRITTEN, REF) == M.m2(WRITTEN, REF, weight="length")
    cfg = M.MetricsConfig(centre="bbox", stroke_weight="points")
    assert M.metric("m1", WRITTEN, REF, cfg) == M.m1(WRITTEN, REF, centre_by="bbox")
    assert M.metric("m2", WRITTEN, REF, cfg) == M.m2(WRITTEN, REF, weight="points")
    with pytest.raises(ValueError, match="^metric 'm3': use 'm1' or 'm2'$"):
        M.metric("m3", WRITTEN, REF)


def test_phase_distance_is_the_mean_over_writings():
    other = wp([[0, 1], [4, 1], [8, 1], [8, 3]], [[2, 6], [3, 8]])
    cfg = M.MetricsConfig(centre="bbox", stroke_weight="equal")
    for name in ("m1", "m2"):
        want = np.mean([M.metric(name, w, REF, cfg) for w in (WRITTEN, other)])
        assert M.phase_distance(name, [WRITTEN, other], REF, cfg) == pytest.approx(want)
    d = M.phase_distance("m1", [WRITTEN], REF)
    assert isinstance(d, float) and d == pytest.approx(M.m1(WRITTEN, REF))
    with pytest.raises(DataError, match="^no writings to average: D needs at least one writing$"):
        M.phase_distance("m2", [], REF)


def test_refusals_name_what_and_where():
    metres = wp(*REF.strokes, unit="m")
    with pytest.raises(DataError, match="^written waypoints are in m, the reference in px: "
                                        "convert one so both use the same unit$"):
        M.m1(metres, REF)
    with pytest.raises(DataError, match="^written character has no strokes$"):
        M.m1(wp(), REF)
    with pytest.raises(DataError, match="^reference character has no strokes$"):
        M.m2(WRITTEN, wp())
    with pytest.raises(DataError, match="^reference stroke 1 has no waypoints$"):
        M.m1(WRITTEN, wp([[0, 0]], np.zeros((0, 2))))
    with pytest.raises(DataError, match="^written stroke 1 has non-finite waypoints$"):
        M.m1(wp([[0, 0]], [[np.nan, 1]]), REF)
    with pytest.raises(DataError, match="^M2 needs one written stroke per reference stroke: got "
                                        "1 written for 2 reference strokes$"):
        M.m2_per_stroke(wp([[0, 0]]), REF)


@pytest.mark.parametrize("d_pre, d_eval, expected", [(4.0, 1.0, 75.0), (2.0, 3.0, -50.0),
                                                     (5.0, 0.0, 100.0), (3, 3, 0.0)])
def test_improvement_values(d_pre, d_eval, expected):
    assert M.improvement(d_pre, d_eval) == pytest.approx(expected)


@pytest.mark.parametrize("d_pre, d_eval", [(1.0, -0.5), (np.inf, 1.0), (1.0, np.nan),
                                           (-2.0, 1.0)])
def test_improvement_refuses_distances_that_are_not_distances(d_pre, d_eval):
    with pytest.raises(DataError, match=r"^distances must be finite and ≥ 0, got D_pre = "):
        M.improvement(d_pre, d_eval)
    with pytest.raises(DataError, match="^improvement is undefined when D_pre = 0"):
        M.improvement(0.0, 1.0)


def test_force_refusals_in_full():
    f, stroke = hand_made_ticks()
    with pytest.raises(DataError, match=r"^stroke index per tick must be −1\.\.1 for 2 strokes, "
                                        r"got -2\.\.1$"):
        s = stroke.copy()
        s[0] = -2
        M.force_per_waypoint(f, s, (2, 2))
    with pytest.raises(DataError, match=r"^force per waypoint needs f_h \(T, d\) and stroke "
                                        r"\(T,\), got \(11,\) and \(11,\)$"):
        M.force_per_waypoint(f[:, 0], stroke, (2, 2))
    with pytest.raises(DataError, match=r"^pen_down has shape \(3,\), expected \(11,\)$"):
        M.force_per_waypoint(f, stroke, (2, 2), np.ones(3, bool))
    with pytest.raises(DataError, match="^stroke 1 has 0 waypoints$"):
        M.force_per_waypoint(f, stroke, (2, 0))
    with pytest.raises(DataError, match="^no pen-down ticks in this writing: interaction force "
                                        "is undefined$"):
        M.mean_interaction_force(f, stroke, (2, 2), np.zeros(len(f), bool))


def test_force_of_a_one_tick_stroke_and_of_a_stroke_never_written():
    stroke = np.array([-1, 0, -1])
    f = np.array([[9.0, 0, 0], [3.0, 4.0, 0], [0, 9.0, 0]])
    per = M.force_per_waypoint(f, stroke, (3, 2))
    np.testing.assert_allclose(per[0], [5.0, np.nan, np.nan])  # the one tick is phase 0
    assert np.all(np.isnan(per[1])) and per[1].shape == (2,)
    assert M.mean_interaction_force(f, stroke, (3, 2)) == pytest.approx(5.0)
    assert M.mean_interaction_force(f.tolist(), stroke.tolist(), [1, 1]) == pytest.approx(5.0)


def test_ticks_go_to_the_nearest_waypoint_by_phase():
    """7 ticks over 3 waypoints: phases 0, ⅙, …, 1 → waypoints 0, 0, 1 (⅓·2 = ⅔ rounds up),
    1, 1, 2, 2 (ties to the later one)."""
    stroke = np.zeros(7, int)
    f = np.zeros((7, 3))
    f[:, 0] = [1, 2, 4, 8, 16, 32, 64]
    per = M.force_per_waypoint(f, stroke, (3,))
    np.testing.assert_allclose(per[0], [1.5, (4 + 8 + 16) / 3, 48.0])
    assert dtw.distance(np.zeros((1, 2)), np.zeros((1, 2))) == 0.0


def test_stroke_weights_of_a_character_in_metres():
    """Lengths below one unit (a 3 cm stroke in metres) still weigh by length."""
    ref = wp([[0.0, 0.0], [0.03, 0.0]], [[0.0, 0.01], [0.0, 0.02]], unit="m")
    np.testing.assert_allclose(M.stroke_weights(ref), [0.03, 0.01])


@pytest.mark.filterwarnings("error")  # waypoints without ticks stay NaN, quietly
def test_force_of_a_two_tick_stroke_and_a_mask_of_integers():
    stroke = np.array([0, 0, 1, 1, 1])
    f = np.array([[1.0, 0, 0], [3.0, 0, 0], [2.0, 0, 0], [4.0, 0, 0], [6.0, 0, 0]])
    per = M.force_per_waypoint(f, stroke, (2, 4))
    np.testing.assert_allclose(per[0], [1.0, 3.0])  # phases 0 and 1: one tick each
    wide = M.force_per_waypoint(f[:2], stroke[:2], (3,))  # two ticks over three waypoints
    np.testing.assert_allclose(wide[0], [1.0, np.nan, 3.0])  # the first and the last
    np.testing.assert_allclose(per[1], [2.0, np.nan, 4.0, 6.0])  # phases 0, ½, 1 of 4 points
    masked = M.force_per_waypoint(f, stroke, (2, 4), [1, 0, 1, 1, 0])  # 0/1, not booleans
    np.testing.assert_allclose(masked[0], [1.0, np.nan])
    np.testing.assert_allclose(masked[1], [2.0, np.nan, 4.0, np.nan])


def test_the_improvement_refusal_says_what_to_report():
    with pytest.raises(DataError, match=r"^improvement is undefined when D_pre = 0 \(the pre-test "
                                        r"matched the reference exactly\): report D_eval "
                                        r"instead$"):
        M.improvement(0.0, 0.5)
