"""The whole generated photo set on held-out seeds (slow: ~10 minutes on 2 cores).

The seeds the pipeline was developed on (``photoset.DEV_SEEDS``) are not used here. Figures
per family, with and without markers, as ``tb bench --only photos`` reports them.
"""

from __future__ import annotations

import pytest

from teachingbot_cli.characters import photoset

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def held_out():
    from teachingbot_cli.bench.photos import evaluate

    return photoset.summarise(evaluate(list(photoset.HELD_OUT_SEEDS[:3])))


@pytest.mark.parametrize("family", photoset.FAMILIES)
def test_strokes_are_found_right_way_round_and_within_3_percent(held_out, family):
    """Must show: ≥ 95 % without markers, ≥ 99 % with markers."""
    plain, marked = held_out[f"{family}/plain"], held_out[f"{family}/markers"]
    assert marked["strokes_passed"] >= 0.99, marked
    assert plain["strokes_passed"] >= 0.95, plain


@pytest.mark.parametrize("family", photoset.FAMILIES)
def test_blank_missing_and_extra_are_reported(held_out, family):
    for mk in ("plain", "markers"):
        row = held_out[f"{family}/{mk}"]
        for key in ("blank_no_ink", "missing_reported", "extra_reported"):
            got, of = map(int, row[key].split("/"))
            assert got >= 0.9 * of, (family, mk, key, row[key])
        got, of = map(int, row["false_extra"].split("/"))
        assert got <= 0.1 * of, (family, mk, row["false_extra"])
