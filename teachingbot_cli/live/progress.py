"""Where a session stands, for the operator: ``/session/progress`` (``teachingbot.SessionProgress``).

The files do not need this topic (the manifest says what was recorded), so its schema lives
here, written like those of ``record.schemas``. :class:`ProgressTracker` turns the session's
progress events (``study.session``) and each writing's description into one message per change:
the writing in progress, the one planned next (pre-test 1…L, teaching 1…M, evaluation 1…L,
then the next character), how many of the planned writings are done, and one readable line.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

from teachingbot_cli.characters.sheet import parse_key
from teachingbot_cli.record.schemas import JSON_SCHEMA_DIALECT

PROGRESS = "/session/progress"
SESSION_PROGRESS = "teachingbot.SessionProgress"
STATES = ("starting", "writing", "between", "done")
PHASES = ("pretest", "teaching", "evaluation")

_STR = {"type": "string"}
_COUNT = {"type": "integer", "minimum": 0}
_WRITING_REF = {
    "type": ["object", "null"],
    "properties": {
        "key": _STR, "char": _STR, "phase": _STR, "trial": _COUNT,
        "method": _STR, "guided": {"type": "boolean"},
    },
    "required": ["key", "char", "phase", "trial", "method", "guided"],
    "additionalProperties": False,
}

SCHEMA = {
    "$schema": JSON_SCHEMA_DIALECT,
    "title": SESSION_PROGRESS,
    "description": "Where a running session stands: the writing in progress, the next planned "
                   "one, how many are done (live view only).",
    "type": "object",
    "properties": {
        "participant": _STR,
        "state": {"enum": list(STATES)},
        "done": {**_COUNT, "description": "writings recorded in this session so far"},
        "total": {**_COUNT, "description": "writings the plan holds (retries not counted)"},
        "character_index": {**_COUNT, "description": "0-based place of the character in "
                                                     "the participant's order"},
        "characters": _COUNT,
        "current": {**_WRITING_REF, "description": "the writing being recorded, if any"},
        "next": {**_WRITING_REF, "description": "the writing planned after it (null: the last)"},
        "last": {
            "type": ["object", "null"],
            "properties": {"key": _STR, "status": _STR},
            "required": ["key", "status"],
            "additionalProperties": False,
        },
        "text": {**_STR, "description": "the same in one line"},
    },
    "required": ["participant", "state", "done", "total", "character_index", "characters",
                 "current", "next", "last", "text"],
    "additionalProperties": False,
}


def schema_bytes() -> bytes:
    return json.dumps(SCHEMA, ensure_ascii=False, separators=(",", ":")).encode()


def split_key(key: str) -> tuple[str, str, int]:
    """``木/teaching/2`` (or ``木/pretest/1/retry1``) → ``("木", "teaching", 2)``; a key of
    another form is shown whole, as the character."""
    parts = parse_key(key)
    return (key, "", 0) if parts is None else (parts.char, parts.phase, parts.trial)


class ProgressTracker:
    """Follows a session's events and writings; :meth:`message` is the current state."""

    def __init__(self) -> None:
        self.start({})

    # -- what changes it --------------------------------------------------------------------
    def start(self, event: Mapping[str, Any]) -> None:
        """A session's ``start`` event (``study.session``): forget the session before."""
        self.state = "starting"
        self.current: dict[str, Any] | None = None
        self.last: dict[str, str] | None = None
        self.participant = str(event.get("participant", ""))
        self.characters = list(event.get("characters", []))
        self.methods = dict(event.get("methods", {}))
        self.repetitions = int(event.get("repetitions", 0))
        self.iterations = int(event.get("iterations", 0))
        self.total = int(event.get("total", 0))
        self.done = int(event.get("done", 0))

    def writing_opened(self, key: str, method: str, guided: bool) -> None:
        char, phase, trial = split_key(key)
        self.current = {"key": key, "char": char, "phase": phase, "trial": trial,
                        "method": method, "guided": bool(guided)}
        self.state = "writing"

    def writing_done(self, key: str, status: str, done: int) -> None:
        self.last = {"key": key, "status": status}
        self.done = int(done)
        self.state = "between"

    def finished(self) -> None:
        self.state = "done"
        self.current = None

    # -- what it says -----------------------------------------------------------------------
    def _guided(self, method: str, phase: str) -> bool:
        if phase != "teaching":
            return False
        from teachingbot_cli.study.methods import get_method

        try:
            return bool(get_method(method).guided)
        except Exception:  # a method this version does not know: say unguided
            return False

    def _sequence(self, char: str) -> Sequence[tuple[str, int]]:
        return ([("pretest", i) for i in range(1, self.repetitions + 1)]
                + [("teaching", i) for i in range(1, self.iterations + 1)]
                + [("evaluation", i) for i in range(1, self.repetitions + 1)])

    def next_writing(self) -> dict[str, Any] | None:
        """The writing planned after the current (or last) one; None after the last."""
        ref = self.current or (self.last and dict(zip(("char", "phase", "trial"),
                                                      split_key(self.last["key"]), strict=True)))
        if not self.characters:
            return None
        if not ref:
            char, (phase, trial) = self.characters[0], self._sequence(self.characters[0])[0]
            return self._ref(char, phase, trial)
        char, phase, trial = ref["char"], ref["phase"], ref["trial"]
        seq = list(self._sequence(char))
        if (phase, trial) in seq and seq.index((phase, trial)) + 1 < len(seq):
            phase, trial = seq[seq.index((phase, trial)) + 1]
            return self._ref(char, phase, trial)
        if char in self.characters and self.characters.index(char) + 1 < len(self.characters):
            nxt = self.characters[self.characters.index(char) + 1]
            phase, trial = self._sequence(nxt)[0]
            return self._ref(nxt, phase, trial)
        return None

    def _ref(self, char: str, phase: str, trial: int) -> dict[str, Any]:
        method = self.methods.get(char, "")
        return {"key": f"{char}/{phase}/{trial}", "char": char, "phase": phase, "trial": trial,
                "method": method, "guided": self._guided(method, phase)}

    def _describe(self, w: Mapping[str, Any]) -> str:
        n = {"pretest": self.repetitions, "evaluation": self.repetitions,
             "teaching": self.iterations}.get(w["phase"], 0)
        text = f"{w['char']} {w['phase']} {w['trial']}" + (f"/{n}" if n else "")
        return text + (" (guided)" if w["guided"] else "")

    def message(self) -> dict[str, Any]:
        nxt = None if self.state == "done" else self.next_writing()
        where = self.current or nxt
        char = where["char"] if where else ""
        index = self.characters.index(char) if char in self.characters else 0
        parts = [self.participant or "session"]
        if where and self.characters:
            parts.append(f"character {index + 1}/{len(self.characters)} {char} "
                         f"({self.methods.get(char, '?')})")
        if self.current:
            parts.append(f"now: {self._describe(self.current)}")
        elif self.last:
            parts.append(f"last: {self.last['key']} {self.last['status']}")
        if nxt:
            parts.append(f"next: {self._describe(nxt)}")
        parts.append(f"{self.done}/{self.total} done" if self.state != "done"
                     else f"session done ({self.done}/{self.total})")
        return {
            "participant": self.participant, "state": self.state, "done": self.done,
            "total": self.total, "character_index": index, "characters": len(self.characters),
            "current": self.current, "next": nxt, "last": self.last, "text": " · ".join(parts),
        }
