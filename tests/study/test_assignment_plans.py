"""Assignment plans by hand: the Williams square's rows, slots past one cycle, the other
counterbalancing and block orders, what a plan stores and says, and each refusal."""

from __future__ import annotations

import itertools
from collections import Counter

import pytest

from teachingbot_cli.errors import ConfigError
from teachingbot_cli.study.assignment import (
    Assignment,
    assign,
    cycle_length,
    latin_sequences,
    stroke_groups,
    williams_sequences,
)
from tests.study.test_assignment import CHARS, COUNTS, METHODS


def test_williams_rows_by_hand():
    assert williams_sequences(1) == [[0]]
    assert williams_sequences(2) == [[0, 1], [1, 0]]
    assert williams_sequences(3) == [[0, 1, 2], [1, 2, 0], [2, 0, 1],
                                     [2, 1, 0], [0, 2, 1], [1, 0, 2]]
    assert williams_sequences(4) == [[0, 1, 3, 2], [1, 2, 0, 3], [2, 3, 1, 0], [3, 0, 2, 1]]
    assert williams_sequences(5)[0] == [0, 1, 4, 2, 3]
    with pytest.raises(ValueError, match="^need at least one treatment$"):
        williams_sequences(0)


def test_latin_rows_by_hand():
    assert latin_sequences(3) == [[0, 1, 2], [1, 2, 0], [2, 0, 1]]
    assert latin_sequences(1) == [[0]]


@pytest.mark.parametrize("how, n, cycle", [("williams", 3, 6), ("williams", 4, 4),
                                           ("williams", 1, 1), ("latin", 3, 3),
                                           ("latin", 4, 4), ("random", 3, 1)])
def test_cycle_length(how, n, cycle):
    assert cycle_length(n, how) == cycle


@pytest.mark.parametrize("how, rows", [("williams", williams_sequences(3)),
                                       ("latin", latin_sequences(3))])
def test_the_slot_picks_the_row_and_wraps_after_a_cycle(how, rows):
    for slot in range(2 * len(rows) + 1):
        a = assign("P", slot, CHARS, COUNTS, METHODS, seed=3, counterbalance=how)
        assert a.method_order == tuple(METHODS[i] for i in rows[slot % len(rows)])
        assert a.slot == slot and a.participant == "P"


def test_random_counterbalancing_is_a_permutation_fixed_by_the_seed():
    orders = {assign(f"P{i}", 0, CHARS, COUNTS, METHODS, seed=5,
                     counterbalance="random").method_order for i in range(12)}
    assert all(sorted(o) == sorted(METHODS) for o in orders)
    assert len(orders) > 1  # it depends on the participant, not on the slot
    a = assign("P1", 0, CHARS, COUNTS, METHODS, seed=5, counterbalance="random")
    b = assign("P1", 4, CHARS, COUNTS, METHODS, seed=5, counterbalance="random")
    assert (a.method_order, a.schedule) == (b.method_order, b.schedule)


def test_interleaved_order_mixes_the_methods():
    a = assign("P0-1", 0, CHARS, COUNTS, METHODS, seed=7, block_order="interleaved")
    assert sorted(a.schedule) == sorted((c, m) for m, cs in a.groups.items() for c in cs)
    runs = [m for m, _ in itertools.groupby(m for _, m in a.schedule)]
    assert len(runs) > len(METHODS)  # not three blocks
    assert a.schedule != assign("P0-1", 0, CHARS, COUNTS, METHODS, seed=7).schedule


def test_blocked_order_permutes_within_each_block():
    seen = Counter()
    for seed in range(8):
        a = assign("P0-1", 0, CHARS, COUNTS, METHODS, seed=seed)
        first_block = [c for c, m in a.schedule if m == a.method_order[0]]
        assert sorted(first_block) == sorted(a.groups[a.method_order[0]])
        seen[tuple(first_block)] += 1
    assert len(seen) > 1


def test_groups_differ_between_participants_but_not_between_slots():
    a = assign("P0-1", 0, CHARS, COUNTS, METHODS, seed=7)
    b = assign("P0-1", 1, CHARS, COUNTS, METHODS, seed=7)
    c = assign("P0-2", 0, CHARS, COUNTS, METHODS, seed=7)
    assert a.groups == b.groups and a.groups != c.groups
    assert a.method_order != b.method_order


def test_unknown_counterbalancing_is_a_config_error():
    with pytest.raises(ConfigError, match="^study.counterbalance = 'balanced': unknown$"):
        assign("P0-1", 0, CHARS, COUNTS, METHODS, seed=1, counterbalance="balanced")


def test_stroke_groups_message_and_order():
    g = stroke_groups(list("二一十乙人丨"), COUNTS, 3)
    assert list(g) == [1, 2] and g[1] == ["一", "乙", "丨"] and g[2] == ["二", "十", "人"]
    with pytest.raises(ConfigError, match=r"^characters.set: 2 character\(s\) with 2 stroke\(s\) "
                                          r"\(二十\), but each of the 3 method groups needs one "
                                          r"of every stroke count: list exactly 3 per stroke "
                                          r"count$"):
        stroke_groups(list("一乙丨二十"), COUNTS, 3)


def test_a_plan_says_which_method_teaches_a_character_and_reads_back_as_json():
    a = assign("P0-1", 2, CHARS, COUNTS, METHODS, seed=7)
    for c, m in a.schedule:
        assert a.method_of(c) == m
    with pytest.raises(KeyError):
        a.method_of("我")
    d = a.to_json()
    assert d == {"participant": "P0-1", "slot": 2, "method_order": list(a.method_order),
                 "groups": {m: list(cs) for m, cs in a.groups.items()},
                 "schedule": [{"char": c, "method": m} for c, m in a.schedule]}
    assert isinstance(d["groups"][METHODS[0]], list)
    assert Assignment(**{**a.__dict__}) == a


def test_a_seed_gives_the_plan_it_always_gave():
    """A study resumed or re-analysed with a newer version must find the same plan: the plan
    of one seed is pinned here (a change to how plans are drawn must change this on purpose)."""
    a = assign("P0-1", 0, CHARS, COUNTS, METHODS, seed=7)
    assert a.method_order == ("TeachingBot", "FC", "RGW")
    assert "".join(c for c, _ in a.schedule) == "山一王二田口乙木目十人日白大丨"


def test_an_unknown_character_is_named():
    a = assign("P0-1", 0, CHARS, COUNTS, METHODS, seed=7)
    with pytest.raises(KeyError, match="我"):
        a.method_of("我")
