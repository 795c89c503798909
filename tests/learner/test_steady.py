"""The steady-state analysis of docs/consistency.md against the learner's own mechanisms."""

from __future__ import annotations

import numpy as np
import pytest

from teachingbot_cli.learner import learning
from teachingbot_cli.learner.steady import override, steady_state
from tests.learner.scripted import Guide, run_guided
from tests.learner.test_hand import QUIET, shifted_plan


def test_override_is_what_the_two_springs_leave():
    assert override(0.01, 1200.0, 0.0, 400.0) == pytest.approx(0.01)       # a limp hand
    assert override(0.01, 300.0, 1.0, 300.0) == pytest.approx(0.005)       # equal springs
    assert override(0.01, 1e9, 1.0, 400.0) == pytest.approx(0.01, rel=1e-6)  # a rigid guide
    assert override(0.01, 1e-6, 1.0, 400.0) < 1e-10                       # no guide at all
    with pytest.raises(ValueError):
        steady_state(0.0, 300.0, None)


@pytest.mark.parametrize("level_pid", ["P0-1", "P1-1", "P2-1"])
@pytest.mark.parametrize("distance_mm", [2.0, 5.0, 10.0])
@pytest.mark.parametrize("k", [200.0, 1200.0])
def test_the_engagement_reached_is_a_fixed_point_of_eq3(make_learner, level_pid, distance_mm, k):
    p = make_learner(level_pid).params
    s = steady_state(distance_mm * 1e-3, k, p)
    o = override(distance_mm * 1e-3, k, s.engagement, p.hand.stiffness_n_m)
    assert s.override_m == pytest.approx(o)
    assert learning.next_engagement(s.engagement, o, p.learning) == pytest.approx(
        s.engagement, abs=1e-9)
    w = p.learning.passive_share + (1 - p.learning.passive_share) * s.engagement
    assert s.learning == pytest.approx(w * float(learning.relevance(o, p.learning)) * o /
                                       (distance_mm * 1e-3))


@pytest.mark.parametrize("k", [300.0, 1200.0])
def test_eq1_is_the_override_the_hand_feels_against_a_guide(make_learner, paper_protocol, k):
    """Closed loop (point-mass handle under the protocol's reference builder, a slow 一): the
    override the hand records is D·K/(K + ε·K_h) for a plan D = 4 mm off the guide."""
    lr = make_learner("P1-1", QUIET)
    model = shifted_plan(lr, "一", np.array([0.0, 0.004]))
    eps = 0.8
    lr.character("一").engagement = eps
    guide = Guide([m.copy() for m in model], [np.full(len(m), k) for m in model])
    run_guided(paper_protocol, lr.hand, "一", "一/teaching/1", guide, 6.0)
    felt = lr.character("一").history[-1]["override_m"]
    expect = override(0.004, k, eps, lr.params.hand.stiffness_n_m)
    assert felt == pytest.approx(expect, rel=0.08), (felt, expect)


def test_under_the_default_population_compliance_buys_little_learning(make_learner):
    """The claim of docs/consistency.md: with eq. (1)-(3) and the default parameters, no
    stiffness in [K_min, K_max] teaches more than ~12 % more per writing than K_max, for any
    disagreement of 1-15 mm; with passive share 0.1 the best band gains up to ~2.4x."""
    grid = np.arange(1.0, 15.5, 0.5) * 1e-3
    for pid in ("P0-1", "P1-1", "P2-1"):
        for share, bound in ((None, 1.13), (0.1, 2.5)):
            over = None if share is None else {"learning": {"passive_share": share}}
            p = make_learner(pid, over).params
            ratio = max(steady_state(d, k, p).learning / steady_state(d, 1200.0, p).learning
                        for d in grid for k in (200.0, 300.0, 400.0, 600.0, 800.0))
            assert 1.0 < ratio < bound, (pid, share, ratio)
