"""Shared fixtures: the vendored character data, the protocols, and a CLI runner."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import pytest

os.environ.setdefault("OMP_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]
FIXTURE_DATA = ROOT / "tests" / "data" / "hanzi-writer-data-2.0.1"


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

    from teachingbot_cli.cli import app

    monkeypatch.setenv("TB_CHARACTER_DATA", str(FIXTURE_DATA))
    monkeypatch.setenv("COLUMNS", "200")

    def run(*args: str, input: str | None = None) -> CliResult:
        result = CliRunner().invoke(app, list(args), input=input, catch_exceptions=False)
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
