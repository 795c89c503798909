"""The session manifest: atomic saves, validation with one-line errors, file checks, folders."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from teachingbot_cli.errors import DataError
from teachingbot_cli.record import manifest as mf
from teachingbot_cli.record.reader import read_session
from teachingbot_cli.record.writer import WritingMeta, WritingRecorder, writing_filename
from tests.record.conftest import make_samples


def new(**over):
    kw = dict(protocol_name="paper", protocol_digest="0123456789ab", participant_id="P1-2",
              participant_kind="simulated", participant_level=1,
              plan_characters=["一", "木"], plan_methods={"一": "fc", "木": "teachingbot"},
              plan_extra={"seed": 3, "groups": [["一"], ["木"]]})
    kw.update(over)
    return mf.new_manifest(**kw)


def record(folder, index, key, n=50):
    rng = np.random.default_rng(index)
    s = make_samples(n, rng, optional=False)
    meta = WritingMeta("P1-2", key.split("/")[0], "fc", "pretest", index, key, "paper",
                       "0123456789ab")
    path = folder / writing_filename(index, key)
    with WritingRecorder(path, meta) as rec:
        rec.samples(s.pop("t"), s)
    return path


def one_line(err: Exception) -> str:
    text = str(err)
    assert "\n" not in text and text, text
    return text


def test_save_load_round_trip(tmp_path):
    m = new()
    p = record(tmp_path, 0, "一/pretest/0")
    entry = mf.commit_writing(tmp_path, m, "一/pretest/0", p, "completed", {"m1": 12.5},
                              source_snapshot={"rng": [1, 2, 3], "skill": {"一": 0.4}})
    m.add_operator_event("skip", key="木/pretest/0", reason="participant tired")
    m.save(tmp_path)
    back = mf.load_manifest(tmp_path)
    assert back == m
    assert entry.file == p.name and entry.sha256 == mf.sha256_file(p)
    assert back.source_snapshot == {"rng": [1, 2, 3], "skill": {"一": 0.4}}
    assert back.completed_keys() == ["一/pretest/0"]
    assert back.operator_events[0].reason == "participant tired"
    assert json.loads((tmp_path / "manifest.json").read_text())["format"] == mf.FORMAT
    assert mf.check_files(tmp_path, back) == []


def test_the_recorders_hash_is_the_files_and_the_manifest_takes_it(tmp_path, monkeypatch):
    rng = np.random.default_rng(7)
    s = make_samples(3000, rng, optional=True)  # several chunks
    meta = WritingMeta("P1-2", "木", "fc", "pretest", 1, "木/pretest/1", "paper", "0123456789ab")
    path = tmp_path / writing_filename(1, "木/pretest/1")
    with WritingRecorder(path, meta, chunk_size=1 << 14) as rec:
        rec.event("writing_start", t=0.0)
        rec.samples(s.pop("t"), s)
    assert rec.sha256 == mf.sha256_file(path)
    monkeypatch.setattr(mf, "sha256_file", lambda p: pytest.fail("the file was read back"))
    entry = mf.commit_writing(tmp_path, new(), "木/pretest/1", path, "completed",
                              sha256=rec.sha256)
    assert entry.sha256 == rec.sha256 and entry.size == path.stat().st_size


def test_recording_a_writing_again_replaces_its_entry(tmp_path):
    m = new()
    p = record(tmp_path, 0, "一/pretest/0")
    mf.commit_writing(tmp_path, m, "一/pretest/0", p, "aborted")
    p = record(tmp_path, 0, "一/pretest/0", n=80)
    mf.commit_writing(tmp_path, m, "一/pretest/0", p, "completed")
    assert [(w.key, w.status) for w in mf.load_manifest(tmp_path).writings] == [
        ("一/pretest/0", "completed")]


def test_a_crash_mid_write_leaves_the_old_manifest(tmp_path):
    """A process that dies after writing the new manifest's temp file but before the rename
    (os._exit: no cleanup, like a kill) leaves the old manifest intact and loadable."""
    m = new()
    m.save(tmp_path)
    old = (tmp_path / "manifest.json").read_text()
    script = textwrap.dedent(f"""
        import os
        from teachingbot_cli.record import manifest as mf
        m = mf.load_manifest({str(tmp_path)!r})
        m.source_snapshot = {{"big": "x" * 2_000_000}}
        real_fsync = os.fsync
        def crash(fd):
            real_fsync(fd)
            os._exit(9)
        os.fsync = crash
        m.save({str(tmp_path)!r})
    """)
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert res.returncode == 9, res.stderr
    assert (tmp_path / "manifest.json").read_text() == old
    assert mf.load_manifest(tmp_path) == m
    leftovers = [p.name for p in tmp_path.iterdir() if p.name != "manifest.json"]
    assert all(n.startswith(".manifest.json.") and n.endswith(".tmp") for n in leftovers)


def test_an_exception_mid_write_leaves_the_old_manifest(tmp_path, monkeypatch):
    m = new()
    m.save(tmp_path)
    old = (tmp_path / "manifest.json").read_text()
    import teachingbot_cli.config as cfg

    def boom(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(cfg.os, "replace", boom)
    m.source_snapshot = {"changed": True}
    with pytest.raises(OSError):
        m.save(tmp_path)
    assert (tmp_path / "manifest.json").read_text() == old
    assert [p.name for p in tmp_path.iterdir()] == ["manifest.json"]  # temp file removed


def test_manifest_text_is_what_pydantic_writes_read_back(tmp_path):
    """The manifest's own layout (a line per field and per writing) holds what pydantic's
    indented JSON holds: the same document once read, numbers bit for bit, NaN and ±inf as
    null, an integer beyond 64 bits kept; an entry's line is made once and is not part of it."""
    m = new()
    snapshot = {"x": [0.1, 1e-5, -2.5e300, 5e-324, float("nan"), float("inf")], "n": 2 ** 70,
                "字": {"k": [[1, 2], [3, 4]]}}
    for i, key in enumerate(["一/pretest/0", "一/pretest/1", "木/pretest/0"]):
        p = record(tmp_path, i, key)
        summary = {"m1": 0.1 * i, **({"bad": float("nan")} if i == 2 else {})}
        mf.commit_writing(tmp_path, m, key, p, "completed", summary, source_snapshot=snapshot)
    m.add_operator_event("skip", key="木/pretest/1", reason="tired", data={"v": 1e-7})
    m.save(tmp_path)
    text = (tmp_path / "manifest.json").read_text(encoding="utf-8")
    assert json.loads(text) == json.loads(m.model_dump_json(indent=1))
    assert len(text.splitlines()) == len(type(m).model_fields) + 2 + len(m.writings) + 1
    back = mf.load_manifest(tmp_path)
    assert back == mf.SessionManifest.model_validate_json(m.model_dump_json(indent=1))
    assert back.to_json() == text
    assert back.source_snapshot["n"] == 2 ** 70 and back.source_snapshot["x"][4] is None
    assert [w.json_line for w in back.writings] == [w.json_line for w in m.writings]
    assert back.writings[0] == m.writings[0] and back.writings[2].summary["bad"] is None
    with pytest.raises(ValueError):  # frozen: its line cannot go stale
        m.writings[0].status = "skipped"


@pytest.mark.parametrize("damage, needle", [
    (lambda t: t[: len(t) // 2], "not valid JSON"),
    (lambda t: "", "not valid JSON"),
    (lambda t: "[1, 2]", "expected a JSON object"),
    (lambda t: t.replace('"teachingbot-session/1"', '"other/9"'), "is not 'teachingbot-session/1'"),
    (lambda t: re.sub(r'"kind":\s*"simulated"', '"kind": "robot"', t), "participant.kind"),
    (lambda t: re.sub(r'"digest":\s*"0123456789ab"', '"digest": ""', t), "protocol.digest"),
    (lambda t: re.sub(r'"characters":\s*\[', '"characters": ["王", ', t), "no method for"),
    (lambda t: t.replace('"created"', '"created_by": 1, "created"'), "created_by: unknown key"),
])
def test_damaged_manifest_is_a_one_line_error(tmp_path, damage, needle):
    new().save(tmp_path)
    p = tmp_path / "manifest.json"
    p.write_text(damage(p.read_text()))
    with pytest.raises(DataError) as e:
        mf.load_manifest(tmp_path)
    text = one_line(e.value)
    assert needle in text and str(p) in text


def test_bad_writing_entries_are_one_line_errors(tmp_path):
    m = new()
    p = record(tmp_path, 0, "一/pretest/0")
    m.add_writing(tmp_path, "一/pretest/0", p, "completed")
    m.save(tmp_path)
    data = json.loads((tmp_path / "manifest.json").read_text())
    data["writings"][0]["sha256"] = "xyz"
    (tmp_path / "manifest.json").write_text(json.dumps(data))
    with pytest.raises(DataError) as e:
        mf.load_manifest(tmp_path)
    assert "writings.0.sha256" in one_line(e.value)
    data["writings"][0]["sha256"] = mf.sha256_file(p)
    data["writings"].append(data["writings"][0])
    (tmp_path / "manifest.json").write_text(json.dumps(data))
    with pytest.raises(DataError) as e:
        mf.load_manifest(tmp_path)
    assert "listed twice" in one_line(e.value)
    with pytest.raises(DataError) as e:
        mf.load_manifest(tmp_path / "nowhere")
    assert "no session manifest" in one_line(e.value)
    with pytest.raises(DataError) as e:
        new(plan_methods={"一": "fc"})
    assert "no method for character(s) 木" in one_line(e.value)


def test_partial_and_outside_files_cannot_be_listed(tmp_path):
    m = new()
    partial = tmp_path / "x.mcap.partial"
    partial.write_bytes(b"x")
    with pytest.raises(DataError) as e:
        m.add_writing(tmp_path, "k", partial, "completed")
    assert ".partial" in one_line(e.value)
    outside = tmp_path.parent / "elsewhere.mcap"
    outside.write_bytes(b"x")
    with pytest.raises(DataError) as e:
        m.add_writing(tmp_path / "sub", "k", outside, "completed")
    assert "inside the session folder" in one_line(e.value)


def test_missing_and_changed_files_are_reported(tmp_path):
    m = new()
    paths = [record(tmp_path, i, f"一/pretest/{i}") for i in range(3)]
    for i, p in enumerate(paths):
        m.add_writing(tmp_path, f"一/pretest/{i}", p, "completed")
    m.save(tmp_path)
    paths[0].unlink()
    raw = bytearray(paths[1].read_bytes())
    raw[100] ^= 1
    paths[1].write_bytes(bytes(raw))
    with open(paths[2], "ab") as f:
        f.write(b"\0")
    problems = mf.check_files(tmp_path, mf.load_manifest(tmp_path))
    assert problems == [
        f"一/pretest/0: file {paths[0].name} is missing",
        f"一/pretest/1: file {paths[1].name} differs from the recorded one (SHA-256)",
        f"一/pretest/2: file {paths[2].name} has {paths[2].stat().st_size} bytes, the "
        f"manifest says {paths[2].stat().st_size - 1}",
    ]


def test_resume_refuses_another_protocol(tmp_path):
    m = new()
    m.check_protocol("paper", "0123456789ab")
    with pytest.raises(DataError) as e:
        m.check_protocol("paper", "ffffffffffff")
    assert "digest 0123456789ab" in one_line(e.value)


def test_read_session_reads_listed_and_reports_the_rest(tmp_path):
    m = new()
    done = record(tmp_path, 0, "一/pretest/0")
    mf.commit_writing(tmp_path, m, "一/pretest/0", done, "completed")
    stray = record(tmp_path, 1, "一/pretest/1")  # finished but never listed
    meta = WritingMeta("P1-2", "木", "teachingbot", "pretest", 0, "木/pretest/0", "paper", "d")
    rec = WritingRecorder(tmp_path / writing_filename(2, "木/pretest/0"), meta)
    rec.event("trial_start", t=0.0)
    rec.abandon("interrupted")
    s = read_session(tmp_path)
    assert list(s.writings) == ["一/pretest/0"] and s.writings["一/pretest/0"].finished
    assert len(s.writings["一/pretest/0"].samples["t"]) == 50
    assert [p.name for p in s.unfinished] == [writing_filename(2, "木/pretest/0") + ".partial"]
    assert any("unfinished writing" in p for p in s.problems)
    assert any(stray.name in p and "not listed" in p for p in s.problems)
    assert len(s.problems) == 2
