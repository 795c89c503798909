"""A small study's results are what they were (tests/study/golden.py says what is kept and how
to regenerate it when a change is meant to move them).

The tolerance, relative 1e-7 (absolute 1e-12 near zero), lets the last bits of a float move
with a numerical library's build: between two installs of the same requirements (newer
releases of the numerical libraries) the writings' M1, M2 and force moved by up to 1e-9
relative. A change of the code that moves a result moves it by far more. A paired test's difference of
means, its interval, t and d_z are differences of nearly equal numbers, which magnify such a
move (there a 0.47 N difference of 3.6 N means moved 1.5e-9 relative): they are held to the
tolerance of the means they are the difference of (:func:`_paired_tolerances`). Speed-ups are
checked bit for bit besides (two quick-protocol participants' recordings and analysis,
docs/benchmarks.md). Everything else — the writings there are, their status, what
they count for, tick counts, the tests' participants and notes — must be equal.
"""

from __future__ import annotations

import json
import math

import pytest

from tests.study.golden import GOLDEN, study_results

REL, ABS = 1e-7, 1e-12


def _paired_tolerances(test: dict) -> dict[str, float]:
    """Absolute tolerances for a paired test's figures that are differences of its means: the
    means' relative tolerance times their size, carried through ``t = mean_diff / (sd_diff /
    √n)`` and ``d_z = mean_diff / sd_diff``."""
    scale = REL * max(abs(test["mean_a"]), abs(test["mean_b"]))
    sd = test.get("sd_diff")
    out = {"mean_diff": scale, "ci_low": scale, "ci_high": scale}
    if isinstance(sd, float) and sd > 0:
        out["d_z"] = scale / sd
        out["t"] = scale / sd * math.sqrt(test["n"])
    return out


def _differences(want, got, where="", atol: float = ABS) -> list[str]:
    if isinstance(want, dict) and isinstance(got, dict):
        out = [f"{where}/{k}: missing" for k in want.keys() - got.keys()]
        out += [f"{where}/{k}: not expected" for k in got.keys() - want.keys()]
        tol = _paired_tolerances(want) if {"mean_a", "mean_b", "mean_diff"} <= want.keys() \
            and all(isinstance(want[k], float) for k in ("mean_a", "mean_b")) else {}
        for k in want.keys() & got.keys():
            out += _differences(want[k], got[k], f"{where}/{k}", max(ABS, tol.get(k, 0.0)))
        return out
    if isinstance(want, list) and isinstance(got, list):
        if len(want) != len(got):
            return [f"{where}: {len(got)} items, expected {len(want)}"]
        return [d for i, (a, b) in enumerate(zip(want, got, strict=True))
                for d in _differences(a, b, f"{where}[{i}]")]
    if isinstance(want, float) and isinstance(got, (int, float)) and not isinstance(got, bool):
        if math.isnan(want) and math.isnan(got):
            return []
        return [] if math.isclose(want, got, rel_tol=REL, abs_tol=atol) else \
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
    assert _differences(want, {"a": [{"m1": 12.5 * (1 + 1e-6), "status": "completed"}]})
    assert not _differences(want, {"a": [{"m1": 12.5 * (1 + 1e-9), "status": "completed"}]})
    assert _differences(want, {"a": [{"m1": 12.5, "status": "stopped"}]})
    assert _differences(want, {"a": []})
    # a paired test's difference of means is held to 1e-9 of the means, not of itself
    test = {"mean_a": 3.6, "mean_b": 3.1, "mean_diff": 0.5, "sd_diff": 1.0, "n": 2, "t": 0.7,
            "d_z": 0.5, "p": 0.6}
    moved = dict(test, mean_diff=0.5 + 2e-7, t=0.7 + 2e-7, d_z=0.5 + 2e-7)
    assert not _differences(test, moved)
    assert _differences(test, dict(test, mean_diff=0.5 + 1e-6))
    assert _differences(test, dict(test, t=0.7 + 1e-6))
    assert _differences(test, dict(test, p=0.6 * (1 + 1e-6)))
