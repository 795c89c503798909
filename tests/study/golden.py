"""A small study's results, kept to check that a change meant to make the code faster (or
cleaner) leaves them as they were.

Two simulated participants (P1-1, P0-2) run the session tests' protocol (three one-stroke
characters, L = 2, M = 2, every method), then ``tb analyze``. What is kept
(``tests/data/golden/tiny.json``): every writing's status, usability and what it counts for,
its duration, M1, M2, force and ticks; the analysis's Table III and paired tests.
``tests/study/test_golden_results.py`` compares a fresh run with it. When a change is *meant*
to move the results (a better segmentation, a new learner hypothesis), regenerate the file
with ``python -m tests.study.golden`` and say in the commit what moved and why.
"""

from __future__ import annotations

import csv
import json
import os
import sys
from pathlib import Path
from unittest import mock

from tests.conftest import FIXTURE_DATA, ROOT, one_stroke_protocol

GOLDEN = ROOT / "tests" / "data" / "golden" / "tiny.json"
PARTICIPANTS = ("P1-1", "P0-2")
NUMBERS = ("duration_s", "m1", "m2", "force_n", "force_true_n", "ticks")
WORDS = ("status", "stop_reason", "usable", "counted", "guided", "method")


def _tb(*args: str):
    """``tb`` in this process (typer's runner), as a test calls it."""
    from typer.testing import CliRunner

    from teachingbot_cli.cli import app_for

    return CliRunner().invoke(app_for(list(args)), list(args), catch_exceptions=False)


def study_results(work: Path) -> dict:
    """Run the small study under ``work`` on the tests' character data; what is kept."""
    protocol = one_stroke_protocol(work / "tiny.toml", "tiny",
                                   "Session tests: three one-stroke characters, L = 2, M = 2.")
    args = ["session", "run", "--protocol", str(protocol), "--out", str(work / "runs")]
    for p in PARTICIPANTS:
        args += ["--participant", str(ROOT / "participants" / f"{p}.toml")]
    with mock.patch.dict(os.environ, {"TB_CHARACTER_DATA": str(FIXTURE_DATA)}):
        res = _tb(*args)
        assert res.exit_code == 0, res.stderr
        res = _tb("analyze", str(work / "runs" / "tiny"), "--out", str(work / "analysis"))
        assert res.exit_code == 0, res.stderr
    writings = {}
    with open(work / "analysis" / "writings.csv", encoding="utf-8", newline="") as f:
        for row in csv.DictReader(f):
            writings[f"{row['participant']} {row['key']} {row['attempt']}"] = {
                **{k: row[k] for k in WORDS},
                **{k: (float(row[k]) if row[k] else None) for k in NUMBERS}}
    results = json.loads((work / "analysis" / "results.json").read_text(encoding="utf-8"))
    return {"writings": writings, "table3": results["table3"], "tests": results["tests"]}


def main() -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        got = study_results(Path(tmp))
    GOLDEN.parent.mkdir(parents=True, exist_ok=True)
    GOLDEN.write_text(json.dumps(got, indent=1, ensure_ascii=False, sort_keys=True) + "\n",
                      encoding="utf-8")
    print(f"wrote {GOLDEN.relative_to(ROOT)}: {len(got['writings'])} writings", file=sys.stderr)


if __name__ == "__main__":
    main()
