"""M1, M2, improvement and force per waypoint on hand-computed cases and invariances."""

from __future__ import annotations

import numpy as np
import pytest

from teachingbot_cli.analysis import metrics as M
from teachingbot_cli.characters.types import Waypoints
from teachingbot_cli.errors import DataError


def wp(*strokes, unit="px") -> Waypoints:
    return Waypoints(tuple(np.asarray(s, dtype=float) for s in strokes), unit)


def naive_dtw(a: np.ndarray, b: np.ndarray) -> float:
    """Textbook DTW on squared distances, then the square root (the project's definition)."""
    n, m = len(a), len(b)
    acc = np.full((n + 1, m + 1), np.inf)
    acc[0, 0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            cost = float(np.sum((a[i - 1] - b[j - 1]) ** 2))
            acc[i, j] = cost + min(acc[i - 1, j], acc[i, j - 1], acc[i - 1, j - 1])
    return float(np.sqrt(acc[n, m]))


@pytest.fixture
def character(char_source):
    """木 from the data: medians in pixels of a 128 px image, resampled to ~200 points."""
    data = char_source.get("木")
    strokes = []
    for med in data.medians:
        px = np.column_stack([med[:, 0] * 128 / 1024, (900 - med[:, 1]) * 128 / 1024])
        seg = np.r_[0, np.cumsum(np.linalg.norm(np.diff(px, axis=0), axis=1))]
        s = np.linspace(0, seg[-1], 50)
        strokes.append(np.column_stack([np.interp(s, seg, px[:, 0]), np.interp(s, seg, px[:, 1])]))
    return Waypoints(tuple(strokes), "px")


# -- hand-computed values -----------------------------------------------------------------------


def test_m1_on_a_pair_computed_by_hand():
    # written: 2 points 2 px apart; reference: 3 points 1 px apart on the same line. Both centres
    # are (11, 10) after the written is moved: path (0,0) (0|1,1) (1,2) costs 0 + 1 + 0 → √1.
    written = wp([[20, 30], [22, 30]])
    reference = wp([[10, 10], [11, 10], [12, 10]])
    assert M.m1(written, reference) == pytest.approx(1.0, abs=1e-12)
    assert M.m1(written, reference, centre_by="bbox") == pytest.approx(1.0, abs=1e-12)


def test_dtw_is_root_of_summed_squares_not_sum_of_distances():
    # two unit mismatches along the path: √(1 + 1), where a sum-of-distances DTW gives 2
    written = wp([[5, 5], [6, 6], [7, 6]])
    reference = wp([[0, 0], [1, 0], [2, 0]])
    assert M.m2(written, reference) == pytest.approx(np.sqrt(2), abs=1e-12)


def test_m2_weights_strokes_by_reference_length():
    reference = wp([[0, 0], [1, 0], [2, 0]], [[0, 5], [0, 6]])  # lengths 2 and 1
    written = wp([[3, 3], [5, 3]], [[7, 7], [7, 10]])
    # stroke 0: [[0,0],[2,0]] vs the reference → 1 (as in the M1 case); stroke 1: moved to
    # start at (0,5): [[0,5],[0,8]] vs [[0,5],[0,6]] → √(0 + 2²) = 2
    assert M.m2_per_stroke(written, reference) == pytest.approx([1.0, 2.0])
    assert M.m2(written, reference) == pytest.approx((2 * 1 + 1 * 2) / 3)
    assert M.m2(written, reference, weight="equal") == pytest.approx(1.5)
    assert M.m2(written, reference, weight="points") == pytest.approx((3 * 1 + 2 * 2) / 5)


def test_metrics_agree_with_a_naive_dtw(character):
    rng = np.random.default_rng(0)
    written = character.map(lambda s: s + rng.normal(0, 2, s.shape) + rng.normal(0, 5, 2))
    shift = M.centre(character) - M.centre(written)
    assert M.m1(written, character) == pytest.approx(
        naive_dtw(written.concatenated() + shift, character.concatenated()), rel=1e-12)
    per = [naive_dtw(w - w[0] + r[0], r) for w, r in zip(written, character, strict=True)]
    lam = M.stroke_lengths(character)
    assert M.m2(written, character) == pytest.approx(np.dot(lam, per) / lam.sum(), rel=1e-12)


# -- invariances and zero ------------------------------------------------------------------------


def test_identical_writing_scores_zero(character):
    assert M.m1(character, character) == 0.0
    assert M.m2(character, character) == 0.0


def test_m1_is_invariant_to_translating_the_whole_writing(character):
    rng = np.random.default_rng(1)
    written = character.map(lambda s: s + rng.normal(0, 1.5, s.shape))
    base = M.m1(written, character)
    assert base > 0
    for how in ("mean", "bbox"):
        ref = M.m1(written, character, centre_by=how)
        for d in rng.normal(0, 30, (5, 2)):
            moved = written.map(lambda s, d=d: s + d)
            assert M.m1(moved, character, centre_by=how) == pytest.approx(ref, rel=1e-9)
    # ... but not to moving one stroke away from the others (structure changed)
    strokes = list(written.strokes)
    strokes[0] = strokes[0] + [10.0, 0.0]
    assert M.m1(Waypoints(tuple(strokes)), character) > base + 1


def test_m2_is_invariant_to_translating_each_stroke(character):
    rng = np.random.default_rng(2)
    written = character.map(lambda s: s + rng.normal(0, 1.5, s.shape))
    base = M.m2(written, character)
    moved = Waypoints(tuple(s + rng.normal(0, 30, 2) for s in written.strokes))
    assert M.m2(moved, character) == pytest.approx(base, rel=1e-9)
    assert M.m1(moved, character) > M.m1(written, character)  # M1 sees the moved strokes


def test_distance_grows_with_the_error(character):
    rng = np.random.default_rng(3)
    small = [character.map(lambda s: s + rng.normal(0, 1, s.shape)) for _ in range(3)]
    large = [character.map(lambda s: s + rng.normal(0, 4, s.shape)) for _ in range(3)]
    for name in ("m1", "m2"):
        d_pre = M.phase_distance(name, large, character)
        d_eval = M.phase_distance(name, small, character)
        assert d_pre > 2 * d_eval
        assert M.phase_distance(name, large, character) == pytest.approx(
            np.mean([M.metric(name, w, character) for w in large]))
        assert 50 < M.improvement(d_pre, d_eval) < 100


# -- improvement -------------------------------------------------------------------------------


@pytest.mark.parametrize("d_pre, d_eval, expected", [
    (10.0, 5.0, 50.0), (10.0, 10.0, 0.0), (10.0, 15.0, -50.0), (10.0, 0.0, 100.0),
    (4.0, 3.0, 25.0),
])
def test_improvement_sign_and_zero(d_pre, d_eval, expected):
    assert M.improvement(d_pre, d_eval) == pytest.approx(expected)


@pytest.mark.parametrize("d_pre, d_eval, needle", [
    (0.0, 1.0, "undefined"), (0.0, 0.0, "undefined"), (-1.0, 1.0, "≥ 0"),
    (float("nan"), 1.0, "finite"),
])
def test_improvement_bad_input(d_pre, d_eval, needle):
    with pytest.raises(DataError, match=needle):
        M.improvement(d_pre, d_eval)


# -- interaction force ---------------------------------------------------------------------------


def hand_made_ticks():
    #           pen-up   stroke 0 (4 ticks)            pen-up  stroke 1 (3 ticks)     pen-up
    stroke = np.array([-1, -1, 0, 0, 0, 0, -1, 1, 1, 1, -1])
    f = np.array([[100, 0, 0], [0, 100, 0],                     # pen up: ignored
                  [1, 0, 0], [0, 2, 0], [0, 0, 3], [0, 4, 0],   # |F| = 1, 2, 3, 4
                  [50, 0, 0],                                   # pen up: ignored
                  [0, 3, 4], [6, 8, 0], [0, 0, 2],              # |F| = 5, 10, 2
                  [0, 70, 0]], dtype=float)
    return f, stroke


def test_force_per_waypoint_by_hand():
    f, stroke = hand_made_ticks()
    # stroke 0, 2 waypoints: tick phases 0, ⅓, ⅔, 1 → waypoints 0, 0, 1, 1 → means 1.5, 3.5
    # stroke 1, 2 waypoints: phases 0, ½, 1 → 0, 1 (tie to the later), 1 → means 5, 6
    per = M.force_per_waypoint(f, stroke, (2, 2))
    assert np.allclose(per[0], [1.5, 3.5]) and np.allclose(per[1], [5.0, 6.0])
    assert M.mean_interaction_force(f, stroke, (2, 2)) == pytest.approx((1.5 + 3.5 + 5 + 6) / 4)


def test_force_per_waypoint_with_contact_mask_and_empty_waypoints():
    f, stroke = hand_made_ticks()
    contact = np.ones(len(f), bool)
    contact[9] = False  # |F| = 2 tick: pen lifted
    assert M.mean_interaction_force(f, stroke, (2, 2), contact) == pytest.approx(
        (1.5 + 3.5 + 5 + 10) / 4)
    # 3 ticks for 5 waypoints: phases 0, ½, 1 → waypoints 0, 2, 4; 1 and 3 get none
    per = M.force_per_waypoint(f, stroke, (2, 5))
    assert np.allclose(per[1], [5, np.nan, 10, np.nan, 2], equal_nan=True)
    assert M.mean_interaction_force(f, stroke, (2, 5)) == pytest.approx(
        (1.5 + 3.5 + 5 + 10 + 2) / 5)


def test_each_waypoint_counts_once_however_long_the_stay():
    # 1 000 ticks at 1 N on waypoint 0, 10 ticks at 9 N on waypoint 1: mean of means = 5 N
    stroke = np.zeros(1010, int)
    f = np.zeros((1010, 3))
    f[:505, 0] = 1.0
    f[505:, 0] = 9.0
    assert M.mean_interaction_force(f, stroke, (2,)) == pytest.approx(5.0)


def test_force_bad_input():
    f, stroke = hand_made_ticks()
    with pytest.raises(DataError, match="stroke index"):
        M.force_per_waypoint(f, stroke, (2,))
    with pytest.raises(DataError, match=r"got \(10, 3\) and \(11,\)"):
        M.force_per_waypoint(f[:-1], stroke, (2, 2))
    with pytest.raises(DataError, match="pen_down has shape"):
        M.force_per_waypoint(f, stroke, (2, 2), np.ones(3, bool))
    with pytest.raises(DataError, match="no pen-down"):
        M.mean_interaction_force(f, np.full(len(f), -1), (2, 2))


# -- input checks ---------------------------------------------------------------------------------


def test_bad_waypoints_are_one_line_errors(character):
    metres = character.map(lambda s: s / 640, unit="m")
    with pytest.raises(DataError, match="same unit"):
        M.m1(metres, character)
    with pytest.raises(DataError, match="one written stroke per reference stroke"):
        M.m2(Waypoints(character.strokes[:2]), character)
    with pytest.raises(DataError, match="no waypoints"):
        M.m1(Waypoints((np.zeros((0, 2)),)), character)
    with pytest.raises(DataError, match="at least one writing"):
        M.phase_distance("m1", [], character)


@pytest.mark.parametrize("ticks, waypoints", [(23, 12), (27, 14), (45, 23), (201, 51)])
def test_a_tick_halfway_between_two_waypoints_goes_to_the_later_one(ticks, waypoints):
    """The documented rule in exact arithmetic: tick j of T has phase j/(T − 1) and belongs to
    the nearest waypoint phase i/(n − 1), ties to the later one. (With these sizes some tick
    lies exactly halfway, where floating point rounding would pick the earlier waypoint.)"""
    from fractions import Fraction

    f = np.zeros((ticks, 3))
    f[:, 0] = np.arange(ticks) + 1.0  # |F| tells the ticks apart
    want: list[list[float]] = [[] for _ in range(waypoints)]
    ties = 0
    for j in range(ticks):
        pos = Fraction(j * (waypoints - 1), ticks - 1)
        i = int(pos) + (1 if pos - int(pos) >= Fraction(1, 2) else 0)
        ties += pos - int(pos) == Fraction(1, 2)
        want[min(i, waypoints - 1)].append(j + 1.0)
    assert ties, "the case must hold a tie"
    per = M.force_per_waypoint(f, np.zeros(ticks, int), (waypoints,))[0]
    assert np.allclose(per, [np.mean(w) if w else np.nan for w in want], equal_nan=True)
