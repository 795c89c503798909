"""What the analysis reads and how it counts: recordings without a manifest and manifest entries
outside their folder are flagged (never silently skipped or followed), an incomplete cell is
left out of the improvements and the force alike, exports spell an empty text cell one way, and
terminal tables keep method names whole at 80 columns."""

from __future__ import annotations

import hashlib
import shutil

import numpy as np
import pandas as pd

from tests.analysis.test_robustness import cell, manifest, save_manifest


def _flags(results, kind):
    return [f for f in results.flags if f.kind == kind]


def test_recordings_without_a_manifest_are_flagged(tb, study_copy):
    from teachingbot_cli.analysis.results import analyse

    orphan = study_copy / "tiny" / "P2-3"
    (orphan / "manifest.json").rename(study_copy / "manifest.json.bak")
    results = analyse([study_copy], jobs=1)
    assert [s.participant for s in results.study.sessions] == ["P0-1"]
    flags = _flags(results, "manifest_missing")
    assert len(flags) == 1 and str(orphan) in flags[0].message, results.flags
    assert f"{len(list(orphan.glob('*.mcap')))} recording" in flags[0].message
    res = tb("analyze", str(study_copy))
    assert res.exit_code == 0 and "manifest_missing" in res.stderr and str(orphan) in res.stderr


def test_a_manifest_entry_outside_its_folder_is_flagged_and_not_read(study_copy):
    from teachingbot_cli.analysis.results import analyse
    from teachingbot_cli.record.manifest import check_files, load_manifest

    p01 = study_copy / "tiny" / "P0-1"
    doc = manifest(p01)
    w = next(w for w in doc["writings"] if w["key"].endswith("/pretest/1"))
    outside = study_copy / "elsewhere.mcap"
    shutil.copy(p01 / w["file"], outside)
    w["file"] = "../../elsewhere.mcap"  # what a hand-edited or hostile manifest may say
    w["sha256"] = hashlib.sha256(outside.read_bytes()).hexdigest()
    save_manifest(p01, doc)
    flags = [f for f in analyse([study_copy], jobs=1).flags if f.kind == "file_outside"]
    assert len(flags) == 1 and flags[0].key == w["key"] and "outside" in flags[0].message
    problems = check_files(p01, load_manifest(p01))
    assert any("outside the session folder" in p for p in problems), problems


def test_an_incomplete_cell_counts_for_neither_improvement_nor_force(study_copy, tiny_results):
    from teachingbot_cli.analysis.results import analyse

    p01 = study_copy / "tiny" / "P0-1"
    doc = manifest(p01)
    guided = next(c for c, m in doc["plan"]["methods"].items() if m in ("RGW", "TeachingBot"))
    dropped = [w for w in doc["writings"] if w["key"].startswith(f"{guided}/evaluation")]
    doc["writings"] = [w for w in doc["writings"] if w not in dropped]
    save_manifest(p01, doc)
    results = analyse([study_copy], jobs=1)
    c = cell(results, "P0-1", guided)
    assert c["status"] == "incomplete" and c["n_eval"] == 0
    assert np.isnan(c["improvement_m1"]) and np.isnan(c["force_n"])
    assert np.isfinite(cell(tiny_results, "P0-1", guided)["force_n"])  # before: counted
    row = next(r for r in results.table3 if r["method"] == c["method"])
    assert row["m1"]["n"] == row["force"]["n"] == 1  # the other participant's cell only
    flags = [f for f in results.flags if f.kind == "force_uncounted"]
    assert len(flags) == 1 and flags[0].char == guided
    w = results.writings
    assert not (w[(w["participant"] == "P0-1") & (w["char"] == guided)]["counted"]
                == "force").any()


def test_empty_text_cells_are_spelled_the_same_in_csv_and_parquet(tiny_study, tmp_path):
    from teachingbot_cli.analysis import columns
    from teachingbot_cli.analysis.export import export

    tables = ["writings", "metrics"]
    export([tiny_study], tmp_path / "csv", format="csv", tables=tables)
    export([tiny_study], tmp_path / "pq", format="parquet", tables=tables)
    for t in tables:
        a = pd.read_csv(tmp_path / "csv" / f"{t}.csv")
        b = pd.read_parquet(tmp_path / "pq" / f"{t}.parquet")
        for col in (c.name for c in columns.TABLES[t] if c.type == "string"):
            assert (a[col].isna() == b[col].isna()).all(), (t, col)
            assert (b[col].dropna() != "").all(), (t, col)
        if t == "writings":  # a completed writing has no stop reason: missing, not ""
            assert b["stop_reason"].isna().any()


def test_terminal_tables_keep_method_names_whole_at_80_columns(tb, tiny_study, monkeypatch):
    monkeypatch.setenv("COLUMNS", "80")
    res = tb("analyze", str(tiny_study))
    assert res.exit_code == 0, res.stderr
    lines = res.stdout.splitlines()
    assert max(len(ln) for ln in lines) <= 80
    words = set(res.stdout.split())
    for method in ("TeachingBot", "RGW", "FC"):
        assert method in words, res.stdout
        assert not [w for w in words if w != method and len(w) > 2 and method.startswith(w)]
    assert "…" not in res.stdout  # no number is cut off either
