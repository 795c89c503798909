"""The CI dry run users rely on: the quick protocol, two simulated participants, two processes."""

from __future__ import annotations

import json

from teachingbot_cli.record.reader import read_writing
from tests.foxglove import check_foxglove_messages


def test_quick_protocol_dry_run_with_two_processes(tb, tmp_path, participants_dir):
    res = tb("session", "run", "--protocol", "quick", "--participant",
             str(participants_dir / "P0-1.toml"), "--participant",
             str(participants_dir / "P2-1.toml"), "--out", str(tmp_path), "--jobs", "2", "--json")
    assert res.exit_code == 0, res.stderr
    summary = json.loads(res.stdout)
    assert {s["participant"] for s in summary["sessions"]} == {"P0-1", "P2-1"}
    for s in summary["sessions"]:
        assert s["status"] == "complete"
        folder = tmp_path / "quick" / s["participant"]
        manifest = json.loads((folder / "manifest.json").read_text(encoding="utf-8"))
        assert len(manifest["plan"]["characters"]) == 6
        for w in manifest["writings"]:
            data = read_writing(folder / w["file"])
            assert data.finished, data.report()
        # an independent reader and the official Foxglove schemas: every foxglove.* message
        # of the quick study is valid and every stored schema is the official one
        seen = check_foxglove_messages(folder)
        assert {"foxglove.SceneUpdate", "foxglove.CompressedImage", "foxglove.Log"} <= set(seen)


def test_one_process_gives_the_files_of_two(tb, tmp_path, participants_dir):
    """--jobs 1 and --jobs 2 record the same writings byte for byte. The --jobs 1 run is a
    fresh process with the BLAS thread settings removed from its environment: BLAS with two
    threads sums in another order, and the results moved in the last bits."""
    import hashlib
    import os
    import subprocess
    import sys

    args = ["session", "run", "--protocol", "quick", "--participant",
            str(participants_dir / "P0-1.toml"), "--participant",
            str(participants_dir / "P1-1.toml")]
    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    one = subprocess.run([sys.executable, "-m", "teachingbot_cli", *args, "--out",
                          str(tmp_path / "jobs1"), "--jobs", "1"], env=env, capture_output=True,
                         text=True, timeout=600)
    assert one.returncode == 0, one.stderr
    res = tb(*args, "--out", str(tmp_path / "jobs2"), "--jobs", "2")
    assert res.exit_code == 0, res.stderr
    digests = []
    for out in ("jobs1", "jobs2"):
        folder = tmp_path / out / "quick" / "P0-1"
        manifest = json.loads((folder / "manifest.json").read_text(encoding="utf-8"))
        digests.append({w["key"]: hashlib.sha256((folder / w["file"]).read_bytes()).hexdigest()
                        for w in manifest["writings"]})
    assert digests[0] == digests[1]
