"""Damaged, missing, unfinished and unlisted files; incomplete and aborted sessions; mixed
protocols; bad input — the analysis names what it skipped and never crashes."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import assert_one_line_error, assert_usage_error, fail_mkdir_under


def manifest(session: Path) -> dict:
    return json.loads((session / "manifest.json").read_text(encoding="utf-8"))


def save_manifest(session: Path, doc: dict) -> None:
    (session / "manifest.json").write_text(json.dumps(doc, ensure_ascii=False), encoding="utf-8")


def entry(session: Path, pred) -> dict:
    return next(w for w in manifest(session)["writings"] if pred(w))


def data_end(raw: bytes) -> int:
    """Where an MCAP file's data section ends (its summary starts), from the footer record:
    opcode, length, summary_start (u64), summary_offset_start (u64), CRC, then the magic."""
    import struct

    footer = raw[-8 - 29:-8]
    assert footer[0] == 0x02, "not an MCAP footer"
    return struct.unpack_from("<Q", footer, 9)[0]


def cell(results, participant: str, char: str):
    c = results.cells
    return c[(c["participant"] == participant) & (c["char"] == char)].iloc[0]


@pytest.fixture
def damaged(study_copy):
    """P0-1: an evaluation file cut in half. P2-3: a guided file with flipped bytes, a pre-test
    file deleted, a stray .partial and an unlisted copy."""
    p01, p23 = study_copy / "tiny" / "P0-1", study_copy / "tiny" / "P2-3"
    cut = entry(p01, lambda w: w["key"].endswith("/evaluation/2"))
    raw = (p01 / cut["file"]).read_bytes()
    (p01 / cut["file"]).write_bytes(raw[: data_end(raw) // 2])  # half of the recorded data
    guided = entry(p23, lambda w: "/teaching/" in w["key"] and "ticks" in w["summary"])
    raw = bytearray((p23 / guided["file"]).read_bytes())
    mid = len(raw) // 2
    raw[mid : mid + 64] = bytes(b ^ 0xFF for b in raw[mid : mid + 64])
    (p23 / guided["file"]).write_bytes(bytes(raw))
    gone = entry(p23, lambda w: w["key"].endswith("/pretest/1"))
    shutil.copy(p23 / gone["file"], p23 / "098_extra.mcap")
    (p23 / gone["file"]).unlink()
    (p23 / "099_stray_pretest_1.mcap.partial").write_bytes(b"\x89MCAP0\r\n")
    return study_copy, {"cut": cut, "guided": guided, "gone": gone}


def test_damaged_files_are_named_and_what_they_cost_is_said(damaged, tiny_results):
    from teachingbot_cli.analysis.results import analyse

    runs, info = damaged
    results = analyse([runs], jobs=1)  # must not raise
    by_kind: dict[str, list] = {}
    for f in results.flags:
        by_kind.setdefault(f.kind, []).append(f)

    cut, guided, gone = info["cut"], info["guided"], info["gone"]
    damaged_files = {f.file for f in by_kind["file_damaged"]}
    assert {cut["file"], guided["file"]} <= damaged_files
    assert any("cut" in f.message for f in by_kind["file_damaged"] if f.file == cut["file"])
    assert any(f.file == cut["file"] for f in by_kind["file_changed"])
    # the cut evaluation lost its waypoints: that trial is left out, the other one counts
    assert any(f.key == cut["key"] for f in by_kind["trial_unreadable"])
    char = cut["key"].split("/")[0]
    c = cell(results, "P0-1", char)
    assert (c["n_pre"], c["n_eval"]) == (2, 1) and c["status"] == "incomplete"
    assert np.isfinite(c["improvement_m1"])
    # the flipped guided writing lost its samples: out of the force, with the file named
    assert any(f.key == guided["key"] and guided["file"] in f.message
               for f in by_kind["samples_incomplete"])
    gchar = guided["key"].split("/")[0]
    assert cell(results, "P2-3", gchar)["n_guided_counted"] == 0
    assert not np.isfinite(cell(results, "P2-3", gchar)["force_n"])
    # the deleted pre-test file, the stray .partial and the unlisted copy
    assert [f.file for f in by_kind["file_missing"]] == [gone["file"]]
    assert cell(results, "P2-3", gone["key"].split("/")[0])["n_pre"] == 1
    assert [f.file for f in by_kind["file_unfinished"]] == ["099_stray_pretest_1.mcap.partial"]
    assert [f.file for f in by_kind["file_unlisted"]] == ["098_extra.mcap"]
    # every other cell is what the undamaged study gives
    hit = {("P0-1", char), ("P2-3", gchar), ("P2-3", gone["key"].split("/")[0])}
    cols = ["d_pre_m1", "d_eval_m1", "d_pre_m2", "d_eval_m2", "force_n"]
    for _, ref in tiny_results.cells.iterrows():
        if (ref["participant"], ref["char"]) in hit:
            continue
        got = cell(results, ref["participant"], ref["char"])
        np.testing.assert_allclose(got[cols].to_numpy(float), ref[cols].to_numpy(float),
                                   rtol=1e-12)


def test_cli_reports_damage_and_still_writes_everything(tb, damaged, tmp_path):
    runs, info = damaged
    out = tmp_path / "out"
    res = tb("analyze", str(runs), "--out", str(out), "--jobs", "1", "--no-figures")
    assert res.exit_code == 0, res.stderr
    assert info["cut"]["file"] in res.stderr and info["guided"]["file"] in res.stderr
    assert "Traceback" not in res.stderr
    doc = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert any(f["kind"] == "file_damaged" for f in doc["flags"])
    assert "file_damaged" in (out / "report.html").read_text(encoding="utf-8")


def test_export_of_a_damaged_study_keeps_what_is_readable(damaged, tmp_path):
    from teachingbot_cli.analysis.export import export

    runs, info = damaged
    written = export([runs], tmp_path / "x", format="csv")
    import pandas as pd

    wr = pd.read_csv(tmp_path / "x" / "writings.csv")
    row = wr[(wr["participant"] == "P0-1") & (wr["key"] == info["cut"]["key"])].iloc[0]
    assert "cut" in row["problems"] and pd.isna(row["counted"])
    assert written["samples"]["rows"] == wr.loc[wr["guided"], "ticks"].fillna(0).sum()


def test_incomplete_and_aborted_sessions_are_flagged_and_analysed(study_copy):
    from teachingbot_cli.analysis.results import analyse

    p01, p23 = study_copy / "tiny" / "P0-1", study_copy / "tiny" / "P2-3"
    doc = manifest(p01)
    last_char = doc["plan"]["characters"][-1]
    dropped = [w for w in doc["writings"] if w["key"].startswith(f"{last_char}/evaluation")]
    doc["writings"] = [w for w in doc["writings"] if w not in dropped]
    doc["status"] = "in_progress"
    save_manifest(p01, doc)
    for w in dropped:
        (p01 / w["file"]).unlink()
    doc = manifest(p23)
    doc["status"] = "aborted"
    doc["operator_events"].append({"time": "2000-01-01T00:00:00.000+00:00", "kind": "abort",
                                   "key": "", "reason": "participant asked to stop", "data": {}})
    save_manifest(p23, doc)

    results = analyse([study_copy], jobs=1)
    kinds = {(f.kind, f.participant) for f in results.flags}
    assert ("session_incomplete", "P0-1") in kinds
    assert any(f.kind == "session_aborted" and "participant asked to stop" in f.message
               for f in results.flags)
    c = cell(results, "P0-1", last_char)
    assert c["status"] == "incomplete" and c["n_eval"] == 0 and np.isnan(c["improvement_m1"])
    doc = results.to_json()
    assert {p["id"]: p["status"] for p in doc["participants"]} == {"P0-1": "in_progress",
                                                                   "P2-3": "aborted"}
    method = c["method"]
    row = next(r for r in doc["table3"] if r["method"] == method)
    assert row["m1"]["n"] == 1  # the other participant's cell only


def test_mixed_protocols_are_refused_unless_allowed(tb, study_copy):
    p23 = study_copy / "tiny" / "P2-3"
    doc = manifest(p23)
    original = doc["protocol"]["digest"]
    doc["protocol"]["digest"] = "0123456789ab"
    save_manifest(p23, doc)
    res = tb("analyze", str(study_copy))
    assert_one_line_error(res, original, "0123456789ab", "P0-1", "P2-3",
                          "--allow-mixed-protocols")
    res = tb("export", str(study_copy), "--out", str(study_copy / "x"))
    assert_one_line_error(res, "0123456789ab")
    res = tb("analyze", str(study_copy), "--allow-mixed-protocols", "--json", "--jobs", "1")
    assert res.exit_code == 0, res.stderr
    got = json.loads(res.stdout)
    assert got["protocol"]["digest"] is None
    assert got["protocol"]["digests"] == {"P0-1": original, "P2-3": "0123456789ab"}
    assert any(f["kind"] == "mixed_protocols" for f in got["flags"])


def test_bad_input_is_a_one_line_error(tb, tiny_study, study_copy, tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert_one_line_error(tb("analyze", str(empty)), "no session folders")
    assert_one_line_error(tb("analyze", str(tmp_path / "nope")), "no such folder")
    assert_usage_error(tb("analyze", str(tiny_study), "--unit", "inch"), "--unit")
    assert_one_line_error(tb("analyze", str(tiny_study), "--participant-figure", "P9-9"),
                          "P9-9", "P0-1")
    fc_char = next(c for c, m in manifest(tiny_study / "tiny" / "P0-1")["plan"]["methods"].items()
                   if m == "FC")
    assert_one_line_error(tb("analyze", str(tiny_study), "--participant-figure", "P0-1",
                             "--char", fc_char), fc_char)
    assert_usage_error(tb("export", str(tiny_study), "--format", "xls",
                          "--out", str(tmp_path / "e")), "--format", "csv")
    assert_one_line_error(tb("export", str(tiny_study), "--tables", "writings,bogus",
                             "--out", str(tmp_path / "e")), "bogus")
    (study_copy / "tiny" / "P2-3" / "manifest.json").write_text("{not json", encoding="utf-8")
    assert_one_line_error(tb("analyze", str(study_copy)), "manifest")
    shutil.copytree(study_copy / "tiny" / "P0-1", study_copy / "again" / "P0-1")
    (study_copy / "tiny" / "P2-3" / "manifest.json").unlink()
    assert_one_line_error(tb("analyze", str(study_copy)), "P0-1", "two sessions")


def test_lean_reader_agrees_with_the_robust_reader(tiny_study, tmp_path):
    from teachingbot_cli.analysis.fastread import NOT_ANALYSED, read_intact
    from teachingbot_cli.record.reader import read_writing

    files = sorted(tiny_study.rglob("*.mcap"))
    assert files
    for f in files:
        fast, slow = read_intact(f), read_writing(f)
        assert fast.finished and slow.finished, f
        assert set(fast.messages) == set(slow.messages) - set(NOT_ANALYSED)
        for topic, msgs in fast.messages.items():
            ref = slow.messages[topic]
            assert [(m.log_time, m.publish_time, m.data) for m in msgs] == [
                (m.log_time, m.publish_time, m.data) for m in ref], (f, topic)
        assert set(fast.samples) == set(slow.samples)
        for k, v in fast.samples.items():
            assert v.dtype == slow.samples[k].dtype
            assert np.array_equal(v, slow.samples[k], equal_nan=True), (f, k)
        assert fast.metadata == slow.metadata
    raw = files[0].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(raw[: len(raw) - 20])
    with pytest.raises(ValueError):
        read_intact(cut)


def test_questionnaire_answers_are_summarised_per_method(study_copy):
    from teachingbot_cli.analysis.results import analyse

    answers = {"P0-1": {"TeachingBot (一)": {"confidence": 4, "comfort": 5},
                        "FC (丨)": {"confidence": 2}},
               "P2-3": {"TeachingBot (乙)": {"confidence": 2}}}
    for pid, a in answers.items():
        doc = manifest(study_copy / "tiny" / pid)
        doc["plan"]["extra"]["questionnaire"] = a
        save_manifest(study_copy / "tiny" / pid, doc)
    rows = analyse([study_copy], jobs=1).to_json()["questionnaire"]
    got = {(r["method"], r["item"]): (r["mean"], r["n"]) for r in rows}
    assert got == {("TeachingBot", "comfort"): (5.0, 1), ("TeachingBot", "confidence"): (3.0, 2),
                   ("FC", "confidence"): (2.0, 1)}
    assert [r["method"] for r in rows][0] == "TeachingBot"  # the protocol's method order


def test_file_system_errors_of_the_outputs_name_the_path(tb, tiny_study, tmp_path, monkeypatch):
    import errno
    import os

    import pandas as pd

    out = tmp_path / "analysis"
    with monkeypatch.context() as m:
        fail_mkdir_under(m, out, errno.EACCES)
        assert_one_line_error(tb("analyze", str(tiny_study), "--out", str(out),
                                 "--no-figures"), str(out), "permission denied")

    def full(self, *args, **kwargs):  # a full disk: the write fails and names no file
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(pd.DataFrame, "to_csv", full)
    res = tb("export", str(tiny_study), "--tables", "writings", "--out", str(tmp_path / "e"))
    assert_one_line_error(res, str(tmp_path / "e" / "writings.csv"), "no space left")
