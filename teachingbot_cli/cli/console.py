"""Shared rich consoles: results on stdout, messages and progress on stderr."""

from __future__ import annotations

import json
import sys
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rich.console import Console


class LazyConsole:
    """A rich ``Console`` made on first use. A command whose output is JSON (``--json``, the
    machine-readable calls a script makes per photo) never imports rich (~25 ms of every
    such call)."""

    def __init__(self, **options: Any) -> None:
        self._options = options
        self._console: Console | None = None

    @property
    def real(self) -> Console:
        if self._console is None:
            from rich.console import Console

            self._console = Console(**self._options)
        return self._console

    def __getattr__(self, name: str) -> Any:
        return getattr(self.real, name)


console = LazyConsole()
err_console = LazyConsole(stderr=True)


def escape(text: str) -> str:
    """``rich.markup.escape``: ``text`` printed as it is, never read as markup."""
    from rich.markup import escape as rich_escape

    return rich_escape(text)


def print_json(doc: Any) -> None:
    """Machine-readable output: plain JSON on stdout, nothing else."""
    sys.stdout.write(json.dumps(doc, ensure_ascii=False, indent=2, default=_default) + "\n")
    sys.stdout.flush()


def number(v: float | None, fmt: str = ".2f") -> str:
    """A number in a terminal table: ``—`` where there is none."""
    return "—" if v is None else format(v, fmt)


def progress_bars(label_width: int):
    """The progress display of long commands, on stderr: label, bar, done/total, elapsed."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    return Progress(TextColumn(f"{{task.description:<{label_width}}}"), BarColumn(),
                    MofNCompleteColumn(), TimeElapsedColumn(), console=err_console.real,
                    transient=True)


def _default(o: Any) -> Any:
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
