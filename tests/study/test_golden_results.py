"""A small study's results are what they were (tests/study/golden.py says what is kept and how
to regenerate it when a change is meant to move them).

The tolerance, relative 1e-9 (absolute 1e-12 near zero), lets the last bits of a float move
with a numerical library's build; everything else — the writings there are, their status, what
they count for, tick counts, the tests' participants and notes — must be equal. Speed-ups of
the session are checked against it: on this project's machines they leave every number equal
bit for bit.
"""

from __future__ import annotations

import json
import math

import pytest

from tests.study.golden import GOLDEN, study_results

REL, ABS = 1e-9, 1e-12


def _differences(want, got, where="") -> list[str]:
    if isinstance(want, dict) and isinstance(got, dict):
        out = [f"{where}/{k}: missing" for k in want.keys() - got.keys()]
        out += [f"{where}/{k}: not expected" for k in got.keys() - want.keys()]
        for k in want.keys() & got.keys():
            out += _differences(want[k], got[k], f"{where}/{k}")
        return out
    if isinstance(want, list) and isinstance(got, list):
        if len(want) != len(got):
            return [f"{where}: {len(got)} items, expected {len(want)}"]
        return [d for i, (a, b) in enumerate(zip(want, got, strict=True))
                for d in _differences(a, b, f"{where}[{i}]")]
    if isinstance(want, float) and isinstance(got, (int, float)) and not isinstance(got, bool):
        if math.isnan(want) and math.isnan(got):
            return []
        return [] if math.isclose(want, got, rel_tol=REL, abs_tol=ABS) else \
            [f"{where}: {got!r}, expected {want!r}"]
    return [] if want == got and type(want) is type(got) else [f"{where}: {got!r}, expected {want!r}"]


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    return study_results(tmp_path_factory.mktemp("golden"))


def test_the_small_study_gives_the_kept_results(fresh):
    want = json.loads(GOLDEN.read_text(encoding="utf-8"))
    # the kept file is not trivially satisfied: both participants, every phase, guided writings
    keys = list(want["writings"])
    assert {k.split()[0] for k in keys} == {"P1-1", "P0-2"}
    assert sum(w["guided"] == "True" and w["force_n"] is not None
               for w in want["writings"].values()) >= 8
    assert all(w["m1"] is not None for w in want["writings"].values() if w["usable"] == "True")
    diffs = _differences(want, json.loads(json.dumps(fresh)))
    assert not diffs, (f"{len(diffs)} results differ from {GOLDEN.name} (if the change is meant "
                       "to move them: python -m tests.study.golden):\n" + "\n".join(diffs[:20]))


def test_the_comparison_sees_a_changed_number():
    """The check itself: one metric moved by more than the tolerance is a difference."""
    want = {"a": [{"m1": 12.5, "status": "completed"}]}
    assert _differences(want, {"a": [{"m1": 12.5 * (1 + 1e-8), "status": "completed"}]})
    assert not _differences(want, {"a": [{"m1": 12.5 * (1 + 1e-12), "status": "completed"}]})
    assert _differences(want, {"a": [{"m1": 12.5, "status": "stopped"}]})
    assert _differences(want, {"a": []})
