"""The simulated participant: a ``WritingSource`` for unguided writings, a ``Hand`` for guided ones.

It stands in for a person and reaches the study only through what a person gives: images of
the paper and pen paths (``write``), forces on the robot's handle (``hand``). Everything it
remembers — the plan deviation of each character it has practised, its engagement, how many
writings it has made — is in ``snapshot()``; the prior plans are redrawn from the seed.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from teachingbot_cli.characters.page import Page
from teachingbot_cli.characters.source import CharacterSource, open_source
from teachingbot_cli.characters.types import PenPath
from teachingbot_cli.errors import DataError
from teachingbot_cli.learner import learning
from teachingbot_cli.learner.config import LearnerParams, default_population, params_for
from teachingbot_cli.learner.geometry import seen_model
from teachingbot_cli.learner.hand import GuidedHand
from teachingbot_cli.learner.ink import render
from teachingbot_cli.learner.motor import durations, noisy, pen_path
from teachingbot_cli.learner.rng import stream
from teachingbot_cli.learner.style import Hand, prior_plan
from teachingbot_cli.study.capture import CapturedWriting, WritingRequest

SNAPSHOT_FORMAT = "teachingbot-simulated-learner/1"


@dataclass
class CharacterState:
    """What the learner knows about one character."""

    model: list[np.ndarray]
    prior: list[np.ndarray]
    deviation: list[np.ndarray]
    engagement: float
    writings: int = 0
    history: list[dict[str, Any]] = field(default_factory=list)
    #: (the deviation list, its lists): what the snapshot of an unchanged deviation reuses
    _listed: tuple[list[np.ndarray], list] | None = field(default=None, repr=False,
                                                           compare=False)

    def plan(self) -> list[np.ndarray]:
        """P_s = P_s^prior + D_s."""
        return [p + d for p, d in zip(self.prior, self.deviation, strict=True)]

    def deviation_lists(self) -> list:
        """D_s as nested lists (JSON), made again only when ``deviation`` is a new list: every
        update assigns one (a session snapshots all its characters after each writing, and
        all but one are unchanged)."""
        if self._listed is None or self._listed[0] is not self.deviation:
            self._listed = (self.deviation, [d.tolist() for d in self.deviation])
        return self._listed[1]


@dataclass(frozen=True)
class Writing:
    """One writing as the learner produced it (before rendering choices are taken away)."""

    strokes: list[np.ndarray]
    pen_path: PenPath
    image: np.ndarray


class SimulatedLearner:
    """A simulated participant (see docs/learner.md).

    Construct with :meth:`from_participant` (participant file + protocol); hand the object to
    the study as its ``WritingSource`` and ``learner.hand`` as the robot's ``Hand``.
    """

    def __init__(self, participant_id: str, level: int, seed: int, params: LearnerParams,
                 page: Page, source: CharacterSource | None = None):
        self.participant_id = participant_id
        self.level = level
        self.seed = int(seed)
        self.params = params
        self._params_digest: tuple[Any, str] | None = None
        self.page = page
        self._source = source
        self._hand_style = Hand.draw(self.seed, params.style)
        self._chars: dict[str, CharacterState] = {}
        self.hand = GuidedHand(self)

    @classmethod
    def from_participant(cls, participant: Any, protocol: Any,
                         source: CharacterSource | None = None,
                         population: str | os.PathLike[str] | None = None) -> SimulatedLearner:
        """The learner of a simulated participant file (``study.participants.Participant``)
        under ``protocol`` (its page and image size). ``population`` defaults to the
        ``population.toml`` beside the participant file, else ``participants/population.toml``."""
        if participant.kind != "simulated":
            raise DataError(f"participant {participant.id} is {participant.kind}: only "
                            "simulated participants have a simulated learner")
        pop = population
        if pop is None:
            beside = participant.path.parent / "population.toml" if participant.path else None
            pop = beside if beside is not None and beside.is_file() else default_population()
        params = params_for(participant.level, pop, participant.learner, participant.path)
        page = Page.from_config(protocol.page, protocol.characters.image_size)
        return cls(participant.id, participant.level, participant.seed, params, page, source)

    # -- what the learner knows ----------------------------------------------------------------
    def character(self, char: str) -> CharacterState:
        """The state of ``char`` (created from the seed the first time it is met)."""
        st = self._chars.get(char)
        if st is None:
            if self._source is None:
                self._source = open_source()
            data = self._source.get(char)
            p = self.params
            model = seen_model(data, self.page, p.plan.grid_points, p.plan.smoothing_m)
            prior = prior_plan(model, self._hand_style, self.seed, char, p.style,
                               self.page.char_box_m)
            st = CharacterState(model, prior, [np.zeros_like(s) for s in prior],
                                p.learning.engagement_initial)
            self._chars[char] = st
        return st

    def plan(self, char: str) -> list[np.ndarray]:
        """The current motor plan of ``char`` (per stroke, metres, phase grid)."""
        return self.character(char).plan()

    # -- WritingSource ---------------------------------------------------------------------------
    def produce(self, char: str, key: str, sees_reference: bool = False) -> Writing:
        """One writing of ``char`` drawn from the stream of ``key``, without learning from it."""
        st = self.character(char)
        p = self.params
        rng = stream(self.seed, "write", key)
        target = st.plan()
        if sees_reference:
            target = [learning.copy_target(pl, m, p.learning)
                      for pl, m in zip(target, st.model, strict=True)]
        strokes = noisy(target, rng, p.motor, self.page.char_box_m)
        write_s, pen_up_s = durations(strokes, rng, p.motor)
        path = pen_path(strokes, write_s, pen_up_s, p.motor, p.timing)
        image = render(path, self.page, p.render, rng)
        return Writing(strokes, path, image)

    def write(self, request: WritingRequest) -> CapturedWriting:
        if request.participant != self.participant_id:
            raise DataError(f"writing {request.key} is for participant {request.participant}, "
                            f"but this learner is {self.participant_id}")
        st = self.character(request.char)
        plan = st.plan()
        w = self.produce(request.char, request.key, request.sees_reference)
        lp = self.params.learning
        st.deviation = [lp.retention * d for d in st.deviation]
        if request.sees_reference:
            for s, (pl, m, wr) in enumerate(zip(plan, st.model, w.strokes, strict=True)):
                st.deviation[s] = st.deviation[s] + learning.visual_update(pl, m, wr, lp)
        st.writings += 1
        st.history.append({"key": request.key, "kind": "visual" if request.sees_reference
                           else "unguided"})
        return CapturedWriting(w.image, w.pen_path, w.pen_path.duration,
                               {"writer": "simulated"})

    def _learn_from_guidance(self, char: str, key: str, felt: dict[int, np.ndarray],
                             override_m: float, engagement: float) -> None:
        st = self.character(char)
        plan = st.plan()
        lp = self.params.learning
        st.deviation = [lp.retention * d for d in st.deviation]
        for s, x in felt.items():
            st.deviation[s] = st.deviation[s] + learning.haptic_update(plan[s], x, engagement, lp)
        st.engagement = learning.next_engagement(engagement, override_m, lp)
        st.writings += 1
        st.history.append({"key": key, "kind": "guided", "override_m": override_m,
                           "engagement": engagement, "strokes_felt": sorted(felt)})

    # -- resume -----------------------------------------------------------------------------------
    def params_digest(self) -> str:
        """A digest of the parameters, in every snapshot: made once per parameters object
        (frozen models; a session snapshots after every writing)."""
        if self._params_digest is None or self._params_digest[0] is not self.params:
            blob = json.dumps(self.params.model_dump(mode="json"), sort_keys=True)
            self._params_digest = (self.params, hashlib.sha256(blob.encode()).hexdigest()[:12])
        return self._params_digest[1]

    def snapshot(self) -> dict[str, Any]:
        """JSON-able state; ``restore`` of it continues bit for bit. Take it between writings."""
        if self.hand.active:
            raise RuntimeError("snapshot taken during a guided writing (call it after end())")
        return {
            "format": SNAPSHOT_FORMAT,
            "participant": self.participant_id,
            "seed": self.seed,
            "params": self.params_digest(),
            "characters": {
                c: {"deviation": st.deviation_lists(),
                    "engagement": st.engagement, "writings": st.writings,
                    "history": st.history}
                for c, st in self._chars.items()
            },
        }

    def restore(self, snapshot: dict[str, Any]) -> None:
        where = f"learner snapshot of {snapshot.get('participant', '?')}"
        if snapshot.get("format") != SNAPSHOT_FORMAT:
            raise DataError(f"{where}: format {snapshot.get('format')!r} is not "
                            f"{SNAPSHOT_FORMAT!r}; the session was made by another version")
        if snapshot.get("participant") != self.participant_id or snapshot.get("seed") != self.seed:
            raise DataError(f"{where}: made for participant {snapshot.get('participant')} seed "
                            f"{snapshot.get('seed')}, not {self.participant_id} seed {self.seed}")
        if snapshot.get("params") != self.params_digest():
            raise DataError(f"{where}: the learner's parameters changed since the session "
                            "started (participant or population file edited); restore them "
                            "or start a new session")
        self._chars = {}
        for c, doc in snapshot["characters"].items():
            st = self.character(c)
            dev = [np.asarray(d, dtype=float).reshape(-1, 2) for d in doc["deviation"]]
            if [d.shape for d in dev] != [s.shape for s in st.prior]:
                raise DataError(f"{where}: character {c} does not match the character data")
            st.deviation = dev
            st.engagement = float(doc["engagement"])
            st.writings = int(doc["writings"])
            st.history = list(doc.get("history", []))
