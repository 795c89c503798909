"""Table III of the paper against the simulated paper study (docs/consistency.md).

The study is the cached one of the benchmarks: ``bench._paper_study.paper_study(jobs=2)`` makes
it under ``.cache/bench/paper-15`` (the paper protocol, the 15 default participants; about 5
minutes on two free cores) or reuses it while the protocol, code and participants are
unchanged. The simulated learner is built from the hypotheses the paper's ordering rests on,
so this is a consistency check of the simulator, not evidence about people.

What the simulation gives, and these tests keep: guided practice (RGW and TeachingBot)
improves M1 and M2 more than font copy. What it does not give — the paper's TeachingBot >
RGW in M1, M2 and interaction force — is kept as a strict expected failure: with the real
planner TeachingBot guides almost along the reference at low stiffness, and under the
learner's hypotheses the yield that would keep a learner engaged under a compliant guide is
the yield that keeps the guide's course out of what it feels (docs/consistency.md, "Why").
If the ordering starts to appear, the strict xfail fails and the document must be redone.
"""

from __future__ import annotations

import pytest

pytestmark = [pytest.mark.slow, pytest.mark.timeout(3600)]


@pytest.fixture(scope="module")
def study():
    from teachingbot_cli.analysis.results import analyse
    from teachingbot_cli.bench._paper_study import paper_study

    folder = paper_study(jobs=2)  # made again whenever the code, participants or protocol changed
    doc = analyse([folder], jobs=2).to_json()
    table = {row["method"]: row for row in doc["table3"]}
    tests = {(t["metric"], t["a"], t["b"]): t for t in doc["tests"]["results"]}
    return doc, table, tests


def mean(table, method, metric):
    return table[method][metric]["mean"]


def paired(tests, metric, a, b):
    """(mean difference a − b, p) of the paired test across participants, either order."""
    if (metric, a, b) in tests:
        t = tests[(metric, a, b)]
        return t["mean_diff"], t["p"]
    t = tests[(metric, b, a)]
    return -t["mean_diff"], t["p"]


def test_the_whole_study_is_analysed(study):
    doc, table, _ = study
    assert len(doc["participants"]) == 15
    assert set(table) == {"TeachingBot", "FC", "RGW"}
    for method in table:  # 15 participants x 5 characters (a session may exclude one)
        assert table[method]["m1"]["n"] >= 70, (method, table[method]["m1"]["n"])
    for method in ("TeachingBot", "RGW"):
        assert table[method]["force"]["n"] >= 70


@pytest.mark.parametrize("metric", ["m1", "m2"])
def test_guided_practice_improves_more_than_font_copy(study, metric):
    _, table, tests = study
    for guided in ("RGW", "TeachingBot"):
        assert mean(table, guided, metric) > mean(table, "FC", metric), (guided, metric)
    diff, p = paired(tests, metric, "RGW", "FC")
    assert diff > 0 and p < 0.01, (metric, diff, p)


@pytest.mark.xfail(strict=True, reason="TeachingBot guides almost along the reference at low "
                   "stiffness; under the learner's hypotheses that teaches no more than RGW "
                   "(docs/consistency.md)")
def test_the_paper_ordering_teachingbot_over_rgw_over_font_copy(study):
    _, table, _ = study
    for metric in ("m1", "m2"):
        assert mean(table, "TeachingBot", metric) > mean(table, "RGW", metric) > \
            mean(table, "FC", metric), metric
    assert mean(table, "TeachingBot", "force") > mean(table, "RGW", "force")
