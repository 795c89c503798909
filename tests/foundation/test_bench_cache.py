"""The benchmarks' cached paper study is reused only while the code and participants that made
it are unchanged (a change of the robot, planner or learner must not leave stale results)."""

from __future__ import annotations

import json

import pytest

from teachingbot_cli.bench import _paper_study as cache


@pytest.fixture
def tree(tmp_path, monkeypatch):
    pkg = tmp_path / "teachingbot_cli"
    for sub in ("robot", "bench", "analysis"):
        (pkg / sub).mkdir(parents=True)
        (pkg / sub / "m.py").write_text("x = 1\n")
    (pkg / "robot" / "fr3.xml").write_text("<mujoco/>\n")
    parts = tmp_path / "participants"
    parts.mkdir()
    (parts / "P0-1.toml").write_text("id = 'P0-1'\n")
    monkeypatch.setattr(cache, "PACKAGE_DIR", pkg)
    monkeypatch.setattr(cache, "PARTICIPANTS_DIR", parts)
    return pkg, parts


def test_the_digest_follows_what_makes_results(tree):
    pkg, parts = tree
    first = cache.source_digest()
    assert cache.source_digest() == first
    (pkg / "bench" / "m.py").write_text("x = 2\n")  # measuring and reading: not results
    (pkg / "analysis" / "m.py").write_text("x = 2\n")
    assert cache.source_digest() == first
    for changed in (pkg / "robot" / "m.py", pkg / "robot" / "fr3.xml", parts / "P0-1.toml"):
        before = cache.source_digest()
        changed.write_text(changed.read_text() + "# edited\n")
        assert cache.source_digest() != before, changed


def test_a_missing_or_damaged_stamp_never_matches(tmp_path):
    assert not cache._source_matches(tmp_path, "abc")
    (tmp_path / cache.SOURCE_FILE).write_text("{not json")
    assert not cache._source_matches(tmp_path, "abc")
    (tmp_path / cache.SOURCE_FILE).write_text(json.dumps({"digest": "abd"}))
    assert not cache._source_matches(tmp_path, "abc")
    (tmp_path / cache.SOURCE_FILE).write_text(json.dumps({"digest": "abc"}))
    assert cache._source_matches(tmp_path, "abc")
