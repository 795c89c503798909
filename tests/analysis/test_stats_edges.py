"""Every field of the statistics on the inputs a study produces at its edges: no, one and two
participants, differences that are all equal, missing values (NaN or None), integers, p-values
past 1 after Holm's scaling, names carried through, and the JSON form."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from teachingbot_cli.analysis.stats import PairedTest, Summary, describe, holm, paired_test

FIELDS = ("sd_diff", "t", "p", "d_z", "ci_low", "ci_high")


# ----------------------------------------------------------------------------- describe
@pytest.mark.filterwarnings("error")  # one value: no "degrees of freedom <= 0" on the way
def test_describe_one_two_and_no_values():
    s = describe([4.0])
    assert (s.mean, s.n) == (4.0, 1) and math.isnan(s.sd)
    s = describe([4.0, 6.0])
    assert (s.mean, s.sd, s.n) == (5.0, pytest.approx(math.sqrt(2.0)), 2)
    for empty in ([], [np.nan, np.inf]):
        s = describe(empty)
        assert s.n == 0 and isinstance(s.mean, float) and isinstance(s.sd, float)
        assert math.isnan(s.mean) and math.isnan(s.sd)


def test_describe_skips_missing_values_given_as_none_or_nan():
    s = describe([1.0, None, 3.0, np.nan, -np.inf])
    assert (s.mean, s.sd, s.n) == (2.0, pytest.approx(math.sqrt(2.0)), 2)


def test_describe_of_integers_and_of_pandas():
    import pandas as pd

    assert describe([1, 2, 3, 4]) == Summary(2.5, pytest.approx(np.std([1, 2, 3, 4], ddof=1)), 4)
    s = describe(pd.Series([1.0, None, 5.0], dtype=object))
    assert (s.mean, s.n) == (3.0, 2)


def test_summary_json_has_null_for_what_is_not_a_number():
    assert describe([2.0]).to_json() == {"mean": 2.0, "sd": None, "n": 1}
    assert describe([]).to_json() == {"mean": None, "sd": None, "n": 0}
    assert describe([1.0, 3.0]).to_json() == {"mean": 2.0, "sd": pytest.approx(math.sqrt(2)),
                                              "n": 2}
    assert Summary(np.inf, -np.inf, 3).to_json() == {"mean": None, "sd": None, "n": 3}


# ----------------------------------------------------------------------------- paired tests
def nan_fields(r, names=FIELDS):
    return [n for n in names if math.isnan(getattr(r, n))]


def test_two_participants_are_enough():
    r = paired_test([3.0, 5.0], [1.0, 2.0])
    assert r.n == 2 and r.df == 1 and r.note == ""
    assert nan_fields(r) == []
    assert r.mean_diff == 2.5 and r.sd_diff == pytest.approx(math.sqrt(0.5))


@pytest.mark.parametrize("n", [0, 1])
def test_fewer_than_two_participants_give_nan_with_a_note(n):
    a, b = [3.0, 5.0][:n], [1.0, 2.0][:n]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "mean of empty slice" on the way
        r = paired_test(a, b, metric="m1", names=("IRL", "RGW"), participants=("P1", "P2")[:n])
    assert (r.metric, r.a, r.b, r.n, r.df) == ("m1", "IRL", "RGW", n, 0)
    assert nan_fields(r) == list(FIELDS)
    assert all(isinstance(getattr(r, f), float) for f in FIELDS)
    assert r.note == f"{n} participant(s) with both methods: a paired test needs 2"
    assert r.participants == ("P1", "P2")[:n]
    if n:
        assert (r.mean_a, r.mean_b, r.mean_diff) == (3.0, 1.0, 2.0)
    else:
        assert math.isnan(r.mean_a) and math.isnan(r.mean_b) and math.isnan(r.mean_diff)


def test_equal_differences_give_a_zero_width_interval_and_no_t():
    r = paired_test([3.0, 4.0, 6.0], [1.0, 2.0, 4.0], names=("A", "B"))
    assert (r.n, r.df, r.sd_diff, r.ci_low, r.ci_high) == (3, 2, 0.0, 2.0, 2.0)
    assert isinstance(r.sd_diff, float) and isinstance(r.df, int)
    assert nan_fields(r, ("t", "p", "d_z")) == ["t", "p", "d_z"]
    assert r.note == "all differences are equal: t is undefined"
    assert (r.mean_a, r.mean_b, r.mean_diff) == (pytest.approx(13 / 3), pytest.approx(7 / 3), 2.0)
    assert (r.a, r.b) == ("A", "B")


def test_names_and_means_are_carried_through():
    r = paired_test([3.0, 5.0, 4.0], [1.0, 2.0, 4.0], metric="m2", names=("IRL", "VMG"))
    assert (r.metric, r.a, r.b) == ("m2", "IRL", "VMG")
    assert (r.mean_a, r.mean_b, r.mean_diff) == (4.0, pytest.approx(7 / 3), pytest.approx(5 / 3))
    assert paired_test([1.0, 2.0], [0.0, 0.5]).metric == ""
    assert (paired_test([1.0, 2.0], [0.0, 0.5]).a, paired_test([1.0, 2.0], [0.0, 0.5]).b) == \
        ("a", "b")


def test_missing_members_given_as_none_drop_their_pair():
    r = paired_test([3.0, None, 5.0, 4.0], [1.0, 2.0, None, 3.0], participants=("P1", "P2", "P3", "P4"))
    assert r.n == 2 and r.participants == ("P1", "P4") and r.mean_diff == 1.5


def test_integer_scores():
    r = paired_test([3, 5, 4], [1, 2, 4])
    f = paired_test([3.0, 5.0, 4.0], [1.0, 2.0, 4.0])
    assert (r.t, r.p, r.ci_low) == (f.t, f.p, f.ci_low)


@pytest.mark.parametrize("a, b", [
    (np.ones((2, 2)), np.ones((2, 2))),  # equal shapes but not 1-D
    (np.ones(3), np.ones(4)),
    (np.ones(3), np.ones((3, 1))),
])
def test_unpaired_shapes_are_refused(a, b):
    with pytest.raises(ValueError, match=r"paired samples need equal 1-D shapes, got \("):
        paired_test(a, b)


def test_participant_names_must_match_the_samples():
    with pytest.raises(ValueError, match="3 participant names for 2 pairs"):
        paired_test([1.0, 2.0], [0.0, 1.5], participants=("P1", "P2", "P3"))


def test_json_of_a_degenerate_test_has_nulls():
    d = paired_test([1.0], [0.5], participants=("P1",)).to_json()
    assert d["participants"] == ["P1"] and d["n"] == 1 and d["df"] == 0
    assert [d[f] for f in FIELDS] == [None] * 6 and d["mean_diff"] == 0.5
    assert d["p_holm"] is None and d["note"].startswith("1 participant(s)")
    full = paired_test([3.0, 5.0, 4.0], [1.0, 2.0, 4.0]).to_json()
    assert isinstance(full["t"], float) and full["participants"] == []
    assert set(full) == {f.name for f in PairedTest.__dataclass_fields__.values()}


# ----------------------------------------------------------------------------- Holm
def test_holm_caps_at_one():
    np.testing.assert_allclose(holm([0.6, 0.7]), [1.0, 1.0])
    np.testing.assert_allclose(holm([0.01, 0.6, 0.3]), [0.03, 0.6, 0.6])  # 2 × 0.3, then kept


def test_holm_ties_and_missing_values():
    np.testing.assert_allclose(holm([0.02, 0.02, 0.04]), [0.06, 0.06, 0.06])
    out = holm([0.01, None, 0.04, np.nan])
    np.testing.assert_allclose(out[[0, 2]], [0.02, 0.04])
    assert np.isnan(out[1]) and np.isnan(out[3])
    assert np.all(np.isnan(holm([None, np.nan]))) and holm([]).shape == (0,)
