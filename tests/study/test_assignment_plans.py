"""Assignment plans by hand: the Williams square's rows, slots past one cycle, the other
counterbalancing and block orders, what a plan stores and says, and each refusal."""

from __future__ import annotations

import itertools
from collections import Counter

import pytest

from teachingbot_cli.errors import ConfigError
from teachingbot_cli.study.assignment import (
    Assignment,
    Balance,
    assign,
    balance,
    cycle_length,
    design_orders,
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


# ----------------------------------------------------------------- block orders per slot
ABC = ["A", "B", "C"]


def test_design_orders_name_the_methods_in_slot_order():
    """Williams for three methods: the cyclic square and its reverse, every ordered pair of
    neighbours twice; Latin: the cyclic square; random: no fixed orders."""
    rows = design_orders(ABC, "williams")
    assert rows == [("A", "B", "C"), ("B", "C", "A"), ("C", "A", "B"),
                    ("C", "B", "A"), ("A", "C", "B"), ("B", "A", "C")]
    pairs = Counter((r[i], r[i + 1]) for r in rows for i in range(2))
    assert set(pairs.values()) == {2} and len(pairs) == 6
    assert design_orders(["x", "y"], "williams") == [("x", "y"), ("y", "x")]
    assert design_orders(ABC, "latin") == [("A", "B", "C"), ("B", "C", "A"), ("C", "A", "B")]
    assert design_orders(ABC, "random") is None
    assert balance({"p1": 0}, ABC, "random") is None


def test_balance_counts_participants_per_order_and_picks_the_next_slot():
    empty = balance({}, ABC, "latin")
    assert empty.counts == [0, 0, 0] and empty.balanced and empty.next_slot == 0
    assert empty.duplicates == ()
    in_order = balance({"p1": 0, "p2": 1, "p3": 2}, ABC, "latin")
    assert in_order.counts == [1, 1, 1] and in_order.balanced and in_order.next_slot == 3
    # slot 4 is order 1 again: the next enrolment evens order 0 out at slot 3, not slot 5
    ahead = balance({"p1": 0, "p2": 1, "p3": 2, "p4": 4}, ABC, "latin")
    assert ahead.counts == [1, 2, 1] and ahead.balanced and ahead.next_slot == 3
    # slot 3 is order 0's second: orders 1 and 2 are short, and slot 1 is the lowest free one
    skewed = balance({"p2": 3, "p1": 0}, ABC, "latin")
    assert skewed.counts == [2, 0, 0] and not skewed.balanced and skewed.next_slot == 1
    # six Williams orders: slot 6 is order 0's second; order 1 (slot 1) is the first short one
    wil = balance({f"p{s}": s for s in (0, 2, 3, 4, 5, 6)}, ABC, "williams")
    assert wil.counts == [2, 0, 1, 1, 1, 1] and not wil.balanced and wil.next_slot == 1


def test_balance_names_slots_held_twice_and_lists_members_by_slot():
    b = balance({"p2": 3, "p1": 0, "p4": 1, "p3": 1}, ABC, "latin")
    assert b == Balance(
        ((("A", "B", "C"), ("p1", "p2"), (0, 3)),
         (("B", "C", "A"), ("p3", "p4"), (1, 1)),
         (("C", "A", "B"), (), ())),
        2, ((1, ("p3", "p4")),))
    assert not b.balanced  # counts 2, 2, 0 and a slot held twice
    assert not balance({"p1": 0, "p2": 0, "p3": 1, "p4": 2}, ABC, "latin").balanced
    # members by slot, not by id; slot 0 held four times leaves order 1 the short one, and its
    # slots 1, 3, 5 are taken: the next is 7
    assert balance({"b": 0, "a": 3}, ABC, "latin").orders[0][1:] == (("b", "a"), (0, 3))
    held = balance({"a": 0, "b": 0, "c": 0, "d": 0, "e": 1, "f": 3, "g": 5}, ["A", "B"],
                   "williams")
    assert held.counts == [4, 3] and held.next_slot == 7
    assert held.duplicates == ((0, ("a", "b", "c", "d")),)
    assert balance({"a": 0, "b": 0, "c": 1}, ["A", "B"], "williams").next_slot == 3
    assert b.to_json() == {
        "cycle": 3, "balanced": False, "next_slot": 2,
        "orders": [{"order": ["A", "B", "C"], "participants": 2, "ids": ["p1", "p2"],
                    "slots": [0, 3]},
                   {"order": ["B", "C", "A"], "participants": 2, "ids": ["p3", "p4"],
                    "slots": [1, 1]},
                   {"order": ["C", "A", "B"], "participants": 0, "ids": [], "slots": []}],
        "duplicate_slots": [{"slot": 1, "ids": ["p3", "p4"]}]}
    assert balance({"p1": 0, "p2": 1, "p3": 2}, ABC, "latin").to_json()["balanced"] is True
