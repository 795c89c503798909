"""A tiny protocol for session tests: three one-stroke characters, L = 2, M = 2."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.conftest import one_stroke_protocol

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def tiny_protocol_path(tmp_path_factory) -> Path:
    return one_stroke_protocol(tmp_path_factory.mktemp("protocols") / "tiny.toml", "tiny",
                               "Session tests: three one-stroke characters, L = 2, M = 2.")


@pytest.fixture(scope="session")
def participants_dir() -> Path:
    return ROOT / "participants"
