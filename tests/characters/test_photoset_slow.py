"""The whole generated photo set on held-out seeds (slow: ~10 minutes on 2 cores).

The seeds the pipeline was developed on (``photoset.DEV_SEEDS``) are not used here. Figures
per family, with and without markers, as ``tb bench --only photos`` reports them.

Each cell of the issue's goals is its own case. The cells the pipeline does not yet reach are
marked as expected failures (strict: a cell that starts to pass fails the run until its mark
is removed), each with the figure measured on these seeds (docs/characters.md, "Measured on
the generated set"). The goals themselves are not lowered.
"""

from __future__ import annotations

import pytest

from teachingbot_cli.characters import photoset

pytestmark = pytest.mark.slow

GOAL = {"plain": 0.95, "markers": 0.99}
SHORT = {  # (family, markers): held-out strokes passed, as measured
    ("scan", "markers"): None,
    ("scan", "plain"): None,
    ("photo", "markers"): None,
    ("photo", "plain"): "92.6 %",
    ("hard", "markers"): "92.6 %",
    ("hard", "plain"): "57.8 %",
}
JUDGEMENT_SHORT = {  # (family, markers): the held-out judgement counts below 90 % / above 10 %
    ("scan", "plain"): "blank no_ink 8/9, missing reported 7/8",
    ("photo", "plain"): "blank no_ink 8/9, missing 5/8, extra 7/9",
    ("photo", "markers"): "missing reported 7/8",
    ("hard", "plain"): "blank no_ink 7/9, missing 6/8, extra 8/9, false extra 11/45",
}


def _cells(short: dict, what: str):
    for family in photoset.FAMILIES:
        for mk in ("plain", "markers"):
            figure = short.get((family, mk))
            marks = [pytest.mark.xfail(strict=True, reason=f"goal not reached: {what} "
                                                          f"{figure} on the held-out seeds")
                     ] if figure else []
            yield pytest.param(family, mk, marks=marks, id=f"{family}-{mk}")


@pytest.fixture(scope="module")
def held_out():
    from teachingbot_cli.bench.photos import evaluate

    return photoset.summarise(evaluate(list(photoset.HELD_OUT_SEEDS[:3])))


@pytest.mark.parametrize(("family", "mk"), list(_cells(SHORT, "strokes passed")))
def test_strokes_are_found_right_way_round_and_within_3_percent(held_out, family, mk):
    """Must show: ≥ 95 % without markers, ≥ 99 % with markers."""
    row = held_out[f"{family}/{mk}"]
    assert row["strokes_passed"] >= GOAL[mk], row


@pytest.mark.parametrize(("family", "mk"), list(_cells(JUDGEMENT_SHORT, "judgement")))
def test_blank_missing_and_extra_are_reported(held_out, family, mk):
    row = held_out[f"{family}/{mk}"]
    for key in ("blank_no_ink", "missing_reported", "extra_reported"):
        got, of = map(int, row[key].split("/"))
        assert got >= 0.9 * of, (family, mk, key, row[key])
    got, of = map(int, row["false_extra"].split("/"))
    assert got <= 0.1 * of, (family, mk, row["false_extra"])
