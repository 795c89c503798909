"""Engagement and learning in the steady state of one guide, from the learner's own mechanisms.

Used to explain what the simulated study can show (docs/consistency.md): quasi-statically,
across its path, a hand of active stiffness a = ε·K_h that means the pen to be a distance D
from a guide of stiffness K holds the handle where the two springs balance, and feels the
override

    O = D·K / (K + ε·K_h)                                                      (1)

(the part of its course the robot did not let it have). Its engagement follows eq. (3) of
:mod:`.learning`, ε ← f_ε·ε + (1 − f_ε)·a(O), so under a guide that stays put it settles where
ε = a(O(ε)); what it learns per writing is the felt discrepancy O, relevance-weighted and
scaled by engagement (eq. (2) and the guidance update):

    L = (π_p + (1 − π_p)·ε)·w(O)·O / D                                          (2)

as a fraction of D (the layout and shape gains are left out: they scale every guide alike).
Eq. (1) is the crux: the yield ε·K_h/(K + ε·K_h) that lets a compliant guide keep the learner
engaged is the same yield that keeps the guide's course out of what the learner feels. The
robot's own tracking (lag, friction, inertia) and the timing are not in this model; the study
measures them.
"""

from __future__ import annotations

from dataclasses import dataclass

from teachingbot_cli.learner import learning
from teachingbot_cli.learner.config import LearnerParams


@dataclass(frozen=True)
class SteadyState:
    """Engagement ε, override O (m) and learning per writing L (fraction of D) under one guide."""

    engagement: float
    override_m: float
    learning: float


def override(distance_m: float, k_guide: float, engagement: float, k_hand: float) -> float:
    """O of eq. (1): what is left of a disagreement ``distance_m`` between hand and guide."""
    return distance_m * k_guide / (k_guide + engagement * k_hand)


def steady_state(distance_m: float, k_guide: float, params: LearnerParams,
                 engagement: float | None = None, writings: int = 200) -> SteadyState:
    """The state after ``writings`` guided writings at a fixed disagreement and stiffness,
    starting from the character's initial engagement; ``engagement`` fixes ε instead (e.g. to
    ask what a learner engaged by some other cue would learn)."""
    if not distance_m > 0 or not k_guide > 0:
        raise ValueError("distance_m and k_guide must be positive")
    lp, k_hand = params.learning, params.hand.stiffness_n_m
    eps = lp.engagement_initial if engagement is None else float(engagement)
    if engagement is None:
        for _ in range(writings):
            eps = learning.next_engagement(eps, override(distance_m, k_guide, eps, k_hand), lp)
    o = override(distance_m, k_guide, eps, k_hand)
    weight = lp.passive_share + (1.0 - lp.passive_share) * eps
    return SteadyState(eps, o, float(weight * learning.relevance(o, lp) * o / distance_m))
