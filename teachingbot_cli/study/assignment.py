"""Which characters each participant learns with which method, and in what order.

Paper §IV-B: each participant's characters are split into groups — one per method — each group
holding one character of every stroke count; groups are assigned to methods and taught in a
random order. Here the split and the character order are random per participant (seeded by the
study seed and the participant's id), and the order of the method blocks is counterbalanced
across participants by a Williams design (first-order carry-over balanced; for an odd number of
methods it needs two squares, i.e. 2·n sequences), a cyclic Latin square, or drawn at random.
"""

from __future__ import annotations

import itertools
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from teachingbot_cli.errors import ConfigError
from teachingbot_cli.seeding import stream


def williams_sequences(n: int) -> list[list[int]]:
    """Rows of a Williams design for ``n`` treatments (2n rows when n is odd)."""
    if n < 1:
        raise ValueError("need at least one treatment")
    first = [0]
    lo, hi = 1, n - 1
    take_low = True
    while len(first) < n:
        if take_low:
            first.append(lo)
            lo += 1
        else:
            first.append(hi)
            hi -= 1
        take_low = not take_low
    rows = [[(x + i) % n for x in first] for i in range(n)]
    if n % 2 == 1 and n > 1:
        rows += [list(reversed(r)) for r in rows]
    return rows


def latin_sequences(n: int) -> list[list[int]]:
    """Rows of a cyclic Latin square."""
    return [[(i + j) % n for j in range(n)] for i in range(n)]


@dataclass(frozen=True)
class Assignment:
    """One participant's plan: blocks of characters per method, and the teaching order."""

    participant: str
    slot: int
    method_order: tuple[str, ...]
    groups: Mapping[str, tuple[str, ...]]
    schedule: tuple[tuple[str, str], ...]

    def method_of(self, char: str) -> str:
        for c, m in self.schedule:
            if c == char:
                return m
        raise KeyError(char)

    def to_json(self) -> dict:
        return {
            "participant": self.participant,
            "slot": self.slot,
            "method_order": list(self.method_order),
            "groups": {m: list(cs) for m, cs in self.groups.items()},
            "schedule": [{"char": c, "method": m} for c, m in self.schedule],
        }


def stroke_groups(
    characters: Sequence[str], stroke_counts: Mapping[str, int], n_groups: int
) -> dict[int, list[str]]:
    """Characters by stroke count; each count must have exactly ``n_groups`` characters."""
    by_count: dict[int, list[str]] = defaultdict(list)
    for c in characters:
        by_count[stroke_counts[c]].append(c)
    for k, cs in sorted(by_count.items()):
        if len(cs) != n_groups:
            raise ConfigError(
                f"characters.set: {len(cs)} character(s) with {k} stroke(s) ({''.join(cs)}), "
                f"but each of the {n_groups} method groups needs one of every stroke count: "
                f"list exactly {n_groups} per stroke count"
            )
    return dict(sorted(by_count.items()))


def assign(
    participant: str,
    slot: int,
    characters: Sequence[str],
    stroke_counts: Mapping[str, int],
    methods: Sequence[str],
    seed: int,
    counterbalance: str = "williams",
    block_order: str = "blocked",
) -> Assignment:
    """The plan for one participant; ``slot`` is its place in the counterbalancing order."""
    n = len(methods)
    by_count = stroke_groups(characters, stroke_counts, n)
    rng = stream(seed, "assignment", participant)
    groups: list[list[str]] = [[] for _ in range(n)]
    for _, cs in by_count.items():
        for g, c in zip(range(n), rng.permutation(cs).tolist(), strict=True):
            groups[g].append(c)
    if counterbalance == "williams":
        rows = williams_sequences(n)
        order = rows[slot % len(rows)]
    elif counterbalance == "latin":
        rows = latin_sequences(n)
        order = rows[slot % len(rows)]
    elif counterbalance == "random":
        order = rng.permutation(n).tolist()
    else:
        raise ConfigError(f"study.counterbalance = {counterbalance!r}: unknown")
    method_order = tuple(methods[i] for i in order)
    by_method = {methods[g]: tuple(groups[g]) for g in range(n)}
    if block_order == "blocked":
        schedule = []
        for m in method_order:
            schedule += [(c, m) for c in rng.permutation(by_method[m]).tolist()]
    else:
        pairs = [(c, m) for m in method_order for c in by_method[m]]
        schedule = [pairs[i] for i in rng.permutation(len(pairs))]
    return Assignment(participant, slot, method_order, by_method, tuple(schedule))


def cycle_length(n_methods: int, counterbalance: str) -> int:
    """How many participants complete one balanced cycle of block orders."""
    if counterbalance == "williams":
        return len(williams_sequences(n_methods))
    if counterbalance == "latin":
        return n_methods
    return 1


def design_orders(methods: Sequence[str], counterbalance: str) -> list[tuple[str, ...]] | None:
    """The block orders of the counterbalancing design, in slot order (slot s gets row
    s mod len); None for ``random`` (orders are drawn per participant)."""
    n = len(methods)
    if counterbalance == "williams":
        rows = williams_sequences(n)
    elif counterbalance == "latin":
        rows = latin_sequences(n)
    else:
        return None
    return [tuple(methods[i] for i in r) for r in rows]


@dataclass(frozen=True)
class Balance:
    """How many participants have each block order of the design, and which slot a new
    enrolment should take to keep them balanced."""

    orders: tuple[tuple[tuple[str, ...], tuple[str, ...], tuple[int, ...]], ...]
    """Per design order: (order, participant ids, their slots)."""
    next_slot: int
    duplicates: tuple[tuple[int, tuple[str, ...]], ...] = ()

    @property
    def counts(self) -> list[int]:
        return [len(ids) for _, ids, _ in self.orders]

    @property
    def balanced(self) -> bool:
        """No order has two more participants than another, and no slot is held twice."""
        c = self.counts
        return (not c or max(c) - min(c) <= 1) and not self.duplicates

    def to_json(self) -> dict:
        return {"cycle": len(self.orders), "balanced": self.balanced,
                "next_slot": self.next_slot,
                "orders": [{"order": list(o), "participants": len(ids), "ids": list(ids),
                            "slots": list(slots)} for o, ids, slots in self.orders],
                "duplicate_slots": [{"slot": s, "ids": list(ids)} for s, ids in self.duplicates]}


def balance(slots: Mapping[str, int], methods: Sequence[str], counterbalance: str
            ) -> Balance | None:
    """The balance of block orders over participants (id → slot); None for ``random``.

    ``next_slot`` is the lowest free slot among those whose order has the fewest participants:
    the lowest free slot overall when the slots were given in order (as ``tb participants new``
    does), and the one that evens the orders out when they were not."""
    orders = design_orders(methods, counterbalance)
    if orders is None:
        return None
    n = len(orders)
    members: list[list[tuple[str, int]]] = [[] for _ in range(n)]
    by_slot: dict[int, list[str]] = defaultdict(list)
    for pid, slot in sorted(slots.items(), key=lambda kv: (kv[1], kv[0])):
        members[slot % n].append((pid, slot))
        by_slot[slot].append(pid)
    counts = [len(m) for m in members]
    fewest = min(counts)
    taken = set(by_slot)
    # the slots of a fewest order are endless and finitely many are taken: the search ends
    # (bounding it by len(taken) + n fails when slots are held twice, as they may be here)
    next_slot = next(s for s in itertools.count()
                     if s not in taken and counts[s % n] == fewest)
    return Balance(
        tuple((orders[r], tuple(p for p, _ in members[r]), tuple(s for _, s in members[r]))
              for r in range(n)),
        next_slot,
        tuple((s, tuple(ids)) for s, ids in sorted(by_slot.items()) if len(ids) > 1))
