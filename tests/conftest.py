"""Shared fixtures: the vendored character data, the protocols, and a CLI runner."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import pytest

os.environ.setdefault("OMP_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]
FIXTURE_DATA = ROOT / "tests" / "data" / "hanzi-writer-data-2.0.1"


SHARED_SESSION_FIXTURES = ("tiny_study", "tiny_results", "live_run")
"""The session-scoped fixtures of the folders' conftests that take seconds to make (a simulated
study, a live session); the others there (protocol files, participant folders) are cheap to
make once per worker."""


def shared_fixtures(item: pytest.Item) -> list[str]:
    """The fixtures ``item`` shares with other tests and that are worth making once: those of
    module, class or package scope, and the ``SHARED_SESSION_FIXTURES``; each named by where it
    is defined."""
    out = []
    for name, defs in item._fixtureinfo.name2fixturedefs.items():
        fixture = defs[-1]
        if fixture.scope in ("module", "class", "package") or (
                fixture.scope == "session" and name in SHARED_SESSION_FIXTURES):
            out.append(f"{fixture.baseid}::{name}")
    return out


def pytest_collection_modifyitems(config, items):
    """``make test`` runs the suite in two worker processes (pytest-xdist, ``--dist
    loadgroup``). Tests that share a fixture wider than a test — a study, a sweep or a live
    session made once for several tests — are put in one group, which runs on one worker, so
    that it is made once, not once per worker; every other test goes to whichever worker is
    free. Only in an xdist worker of ``--dist loadgroup``."""
    if not getattr(config.option, "loadgroup", False):
        return
    parent: dict[str, str] = {}

    def root(key: str) -> str:
        while parent.setdefault(key, key) != key:
            key = parent[key]
        return key

    uses = {item.nodeid: shared_fixtures(item) for item in items}
    for keys in uses.values():
        for other in keys[1:]:  # fixtures used by one test belong together
            a, b = root(keys[0]), root(other)
            parent[max(a, b)] = min(a, b)
    for item in items:
        if uses[item.nodeid]:
            item.add_marker(pytest.mark.xdist_group(root(uses[item.nodeid][0])))


def one_stroke_protocol(path: Path, name: str, description: str, study: str = "") -> Path:
    """Write to ``path`` a protocol extending ``quick.toml`` with the three one-stroke
    characters (一 乙 丨); ``study`` holds the lines of its ``[study]`` table, if any."""
    text = (f'extends = "{(ROOT / "protocols" / "quick.toml").as_posix()}"\n\n'
            f'[protocol]\nname = "{name}"\ndescription = "{description}"\n\n'
            '[characters]\nset = ["一", "乙", "丨"]\n')
    if study:
        text += f"\n[study]\n{study}"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture(scope="session")
def char_source():
    """The study characters' JSON files, copied unmodified from hanzi-writer-data 2.0.1."""
    from teachingbot_cli.characters.source import DirectorySource

    return DirectorySource(FIXTURE_DATA)


@pytest.fixture(scope="session")
def paper_protocol():
    from teachingbot_cli.study.protocol import load_protocol

    return load_protocol(ROOT / "protocols" / "paper.toml")


@pytest.fixture(scope="session")
def quick_protocol():
    from teachingbot_cli.study.protocol import load_protocol

    return load_protocol(ROOT / "protocols" / "quick.toml")


@dataclass
class CliResult:
    exit_code: int
    stdout: str
    stderr: str


@pytest.fixture
def tb(monkeypatch):
    """Run ``tb`` in-process: ``tb("characters", "list")`` → CliResult."""
    from typer.testing import CliRunner

    from teachingbot_cli.cli import app_for
    from teachingbot_cli.cli import console as consoles

    monkeypatch.setenv("TB_CHARACTER_DATA", str(FIXTURE_DATA))
    monkeypatch.setenv("COLUMNS", "200")

    def run(*args: str, input: str | None = None) -> CliResult:
        for lazy in (consoles.console, consoles.err_console):  # made in the call, as in a process
            monkeypatch.setattr(lazy, "_console", None)
        result = CliRunner().invoke(app_for(list(args)), list(args), input=input,
                                    catch_exceptions=False)
        return CliResult(result.exit_code, result.stdout, result.stderr)

    return run


def assert_one_line_error(res: CliResult, *needles: str) -> None:
    """A user error: non-zero exit, one line on stderr starting with 'error:', no traceback."""
    assert res.exit_code != 0, res.stdout
    lines = [ln for ln in res.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("error:"), lines[0]
    assert "Traceback" not in res.stderr + res.stdout
    for n in needles:
        assert n in lines[0], lines[0]


def assert_usage_error(res: CliResult, *needles: str) -> None:
    """A usage mistake: click's own error (exit 2, usage line, what is wrong), no traceback."""
    assert res.exit_code == 2, (res.stdout, res.stderr)
    text = res.stderr + res.stdout
    assert "Usage:" in text and "internal error" not in text and "Traceback" not in text, text
    for n in needles:
        assert n in text, text


def fail_mkdir_under(monkeypatch, folder: Path, code: int) -> None:
    """Make ``os.mkdir`` fail with errno ``code`` for ``folder`` and anything below it (a
    read-only or forbidden output folder), through ``monkeypatch``."""
    real_mkdir = os.mkdir

    def mkdir(path, *args, **kwargs):
        if str(path).startswith(str(folder)):
            raise OSError(code, os.strerror(code), str(path))
        return real_mkdir(path, *args, **kwargs)

    monkeypatch.setattr(os, "mkdir", mkdir)


def imported_in_a_fresh_process(code: str, modules: tuple[str, ...]) -> list[bool]:
    """Run ``code`` in a fresh interpreter and say which of ``modules`` it left imported (what
    an entry point pays for, which this process, with the suite's imports, cannot show)."""
    import subprocess
    import sys

    probe = f"{code}\nimport sys\nprint(*[m in sys.modules for m in {modules!r}])\n"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    return [w == "True" for w in out.stdout.split()]
