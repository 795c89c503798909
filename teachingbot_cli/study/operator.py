"""The experimenter's controls during a session with a person.

Between writings the operator may pause, skip the next writing (with a reason), or abort the
session safely; every such action is logged. At the end the participant answers the
questionnaire. :class:`ConsoleOperator` asks on the terminal; :class:`ScriptedOperator` replays
a list of answers (tests, rehearsals); :class:`AutoOperator` never intervenes (simulated
participants).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Protocol

from teachingbot_cli.errors import TBError
from teachingbot_cli.study.capture import WritingRequest
from teachingbot_cli.study.config import QuestionnaireConfig

ActionKind = Literal["continue", "skip", "abort"]


@dataclass(frozen=True)
class Action:
    kind: ActionKind
    reason: str = ""
    paused_s: float = 0.0


class SessionAborted(TBError):
    """The operator aborted the session; everything recorded so far is kept."""

    exit_code = 4


class Operator(Protocol):
    def before_writing(self, request: WritingRequest, guided: bool) -> Action: ...

    def image_for(self, request: WritingRequest) -> Path: ...

    def questionnaire(self, cfg: QuestionnaireConfig, groups: Sequence[str]) -> dict[str, dict[str, int]]: ...


class AutoOperator:
    """No operator: every writing goes ahead; no questionnaire (nobody to ask)."""

    def before_writing(self, request: WritingRequest, guided: bool) -> Action:
        return Action("continue")

    def image_for(self, request: WritingRequest) -> Path:
        raise TBError("no operator to provide writing images: use --capture simulated or run "
                      "the session interactively")

    def questionnaire(self, cfg: QuestionnaireConfig, groups: Sequence[str]) -> dict[str, dict[str, int]]:
        return {}


class ScriptedOperator:
    """Answers from a script: actions consumed in order (default continue), image paths, Likert."""

    def __init__(self, actions: Iterable[Action] = (), images: Iterable[Path] = (),
                 answers: dict[str, dict[str, int]] | None = None):
        self._actions = list(actions)
        self._images = list(images)
        self._answers = answers or {}

    def before_writing(self, request: WritingRequest, guided: bool) -> Action:
        return self._actions.pop(0) if self._actions else Action("continue")

    def image_for(self, request: WritingRequest) -> Path:
        if not self._images:
            raise TBError(f"no image scripted for writing {request.key}")
        return Path(self._images.pop(0))

    def questionnaire(self, cfg: QuestionnaireConfig, groups: Sequence[str]) -> dict[str, dict[str, int]]:
        return self._answers


def typed_path(text: str) -> Path:
    """The file a path typed, pasted or dropped onto the terminal names: a file manager's drop
    may come quoted (``'/data/My scans/a.jpg' ``), with backslash-escaped spaces
    (``/data/My\\ scans/a.jpg``, macOS) or as a ``file://`` URI with %-escapes; ``~`` is the
    home folder. The text as typed wins when it names a file."""
    import shlex
    from urllib.parse import unquote, urlparse

    raw = text.strip()
    candidates = [raw.strip("'\"")]
    if raw.startswith("file://"):
        candidates.insert(0, unquote(urlparse(raw).path))
    try:
        words = shlex.split(raw)
    except ValueError:  # an unbalanced quote
        words = []
    if len(words) == 1:
        candidates.append(words[0])
    paths = [Path(c).expanduser() for c in candidates if c]
    return next((p for p in paths if p.is_file()), paths[0] if paths else Path(raw))


def escape(text: str) -> str:
    """``rich.markup.escape``: rich is imported only by a session with a terminal operator (a
    simulated participant's session has none and need not load it)."""
    from rich.markup import escape as rich_escape

    return rich_escape(text)


class ConsoleOperator:
    """Prompts on the terminal (rich). Enter continues; p pauses; s skips; a aborts.

    Text from outside (keys, file names, questionnaire items) is escaped, so that brackets are
    shown, not read as markup. When the terminal's input is closed (end of file: the runner was
    started without one, or it went away) nobody can answer: the session stops as aborted, with
    what was recorded kept, and says so."""

    #: the keys, escaped as ``rich.markup.escape`` does (tested)
    KEYS = r"[Enter] go, \[p]ause, \[s]kip, \[a]bort"

    def __init__(self, console=None):
        from rich.console import Console

        self.console = console or Console(stderr=True)

    def _ask(self, prompt_cls, text: str, key: str, **kwargs):
        try:
            return prompt_cls.ask(text, console=self.console, **kwargs)
        except EOFError:
            raise SessionAborted(f"the operator's input is closed (end of file) at {key}: "
                                 "nobody can answer, so the session stops here; what was "
                                 "recorded is kept — run it again from a terminal with "
                                 "--resume") from None

    def tell(self, message: str) -> None:
        """A line for the operator (e.g. what the runner waits for)."""
        self.console.print(escape(message), highlight=False)

    def before_writing(self, request: WritingRequest, guided: bool) -> Action:
        import time

        from rich.prompt import Prompt

        what = "guided writing" if guided else "writing"
        paused = 0.0
        while True:
            ans = self._ask(
                Prompt, f"next: {what} [bold]{escape(request.key)}[/] — {self.KEYS}",
                request.key, choices=["", "p", "s", "a"], default="", show_choices=False,
                show_default=False,
            )
            if ans == "":
                return Action("continue", paused_s=paused)
            if ans == "p":
                t0 = time.monotonic()
                self._ask(Prompt, "paused — press Enter to resume", request.key, default="",
                          show_default=False)
                paused += time.monotonic() - t0
            elif ans == "s":
                reason = self._ask(Prompt, "reason for skipping", request.key).strip()
                return Action("skip", reason or "no reason given", paused)
            elif ans == "a":
                reason = self._ask(Prompt, "reason for aborting", request.key).strip()
                return Action("abort", reason or "no reason given", paused)

    def image_for(self, request: WritingRequest) -> Path:
        from rich.prompt import Prompt

        while True:
            text = self._ask(Prompt, f"image of writing {escape(request.key)} (file path)",
                             request.key)
            p = typed_path(text)
            if p.is_file():
                return p
            self.console.print(f"[red]no such file:[/] {escape(str(p))}")

    def questionnaire(self, cfg: QuestionnaireConfig, groups: Sequence[str]) -> dict[str, dict[str, int]]:
        from rich.prompt import IntPrompt

        lo, hi = cfg.scale
        self.console.print(escape(f"Questionnaire: {lo} = {cfg.anchors[0]}, "
                                  f"{hi} = {cfg.anchors[1]}"))
        answers: dict[str, dict[str, int]] = {}
        for group in groups if cfg.per_method else ["all"]:
            if cfg.per_method:
                self.console.print(f"[bold]About the characters of group {escape(group)}:[/]")
            answers[group] = {}
            for item in cfg.items:
                while True:
                    v = self._ask(IntPrompt, escape(f"{item.text} [{lo}-{hi}]"),
                                  "the questionnaire")
                    if lo <= v <= hi:
                        answers[group][item.id] = v
                        break
        return answers
