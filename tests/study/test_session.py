"""Sessions end to end in simulation: recording, read-back, resume after SIGKILL, bad input."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import FIXTURE_DATA, assert_one_line_error

ROOT = Path(__file__).resolve().parents[2]


def _run(tb, protocol, out, *participants, extra=()):
    args = ["session", "run", "--protocol", str(protocol), "--out", str(out)]
    for p in participants:
        args += ["--participant", str(p)]
    return tb(*args, *extra)


def _digests(folder: Path) -> dict[str, str]:
    manifest = json.loads((folder / "manifest.json").read_text(encoding="utf-8"))
    return {w["key"]: hashlib.sha256((folder / w["file"]).read_bytes()).hexdigest()
            for w in manifest["writings"]}


def test_session_records_every_writing_and_reads_back(tb, tmp_path, tiny_protocol_path,
                                                       participants_dir):
    from mcap.reader import make_reader

    from teachingbot_cli.record import schemas, topics
    from teachingbot_cli.record.reader import read_writing

    res = _run(tb, tiny_protocol_path, tmp_path, participants_dir / "P2-1.toml")
    assert res.exit_code == 0, res.stderr
    folder = tmp_path / "tiny" / "P2-1"
    manifest = json.loads((folder / "manifest.json").read_text(encoding="utf-8"))
    assert manifest["status"] == "complete"
    keys = [w["key"] for w in manifest["writings"]]
    assert len(keys) == len(set(keys))
    for char in "一乙丨":
        method = manifest["plan"]["methods"][char]
        for phase, n in (("pretest", 2), ("teaching", 2), ("evaluation", 2)):
            for trial in range(1, n + 1):
                assert any(k.startswith(f"{char}/{phase}/{trial}") for k in keys), (char, phase)
        guided = method in ("RGW", "TeachingBot", "VIC")
        entry = next(w for w in manifest["writings"] if w["key"] == f"{char}/teaching/1")
        data = read_writing(folder / entry["file"])
        assert data.finished, data.report()
        assert (len(data.samples.get("t", ())) > 0) == guided
        assert topics.REFERENCE in data.messages and topics.WRITTEN in data.messages
        if guided:
            assert {topics.TRAINING, topics.STIFFNESS} <= set(data.messages)
            assert len(data.samples["t"]) > 1000  # 1 kHz over a writing of seconds
        else:
            assert topics.CAMERA in data.messages

    # every file opens with the mcap package's own reader, every JSON message fits its schema
    for w in manifest["writings"]:
        with open(folder / w["file"], "rb") as f:
            reader = make_reader(f)
            seen = set()
            for schema, channel, message in reader.iter_messages():
                seen.add(channel.topic)
                if channel.message_encoding == "json":
                    errors = schemas.validation_errors(schema.name, json.loads(message.data))
                    assert not errors, (w["file"], channel.topic, errors[:1])
            assert topics.WRITING in seen
    _duration_has_one_meaning(folder, manifest)


def _duration_has_one_meaning(folder, manifest):
    """``duration_s`` is the recording's length wherever it appears (the /writing message, the
    manifest); the writing's own measured time — what the study takes as Δt_c, and what a
    resumed session reads back — is ``writing_s``."""
    from teachingbot_cli.record.reader import read_writing

    guided = 0
    for w in manifest["writings"]:
        message = read_writing(folder / w["file"]).writing
        s = w["summary"]
        assert s["duration_s"] == message["duration_s"], w["key"]
        assert s["duration_s"] == pytest.approx(
            (message["end_time"]["sec"] - message["start_time"]["sec"])
            + (message["end_time"]["nsec"] - message["start_time"]["nsec"]) * 1e-9, abs=1e-6)
        if s.get("usable"):
            assert s["writing_s"] > 0, w["key"]
        if "ticks" in s and s["usable"]:  # guided: the pen-down time, not the recording's
            guided += 1
            pen_down = message["extra"]["timing"]["pen_down_s"]
            assert abs(s["writing_s"] - pen_down) < 0.01, (s["writing_s"], pen_down)
            assert s["writing_s"] < s["duration_s"]
    assert guided


def test_plan_is_balanced_and_printed(tb, participants_dir):
    res = tb("session", "plan", "--protocol", "paper", "--participants", str(participants_dir),
             "--json")
    assert res.exit_code == 0, res.stderr
    doc = json.loads(res.stdout)
    assert len(doc["plans"]) == 15
    for plan in doc["plans"]:
        assert sorted(len(v) for v in plan["groups"].values()) == [5, 5, 5]


def test_existing_session_is_not_overwritten(tb, tmp_path, tiny_protocol_path, participants_dir):
    p = participants_dir / "P2-2.toml"
    assert _run(tb, tiny_protocol_path, tmp_path, p).exit_code == 0
    before = _digests(tmp_path / "tiny" / "P2-2")
    res = _run(tb, tiny_protocol_path, tmp_path, p)
    assert_one_line_error(res, "already holds a session", "--resume")
    assert _digests(tmp_path / "tiny" / "P2-2") == before
    # resuming a complete session changes nothing
    res = _run(tb, tiny_protocol_path, tmp_path, p, extra=("--resume",))
    assert res.exit_code == 0, res.stderr
    assert _digests(tmp_path / "tiny" / "P2-2") == before


@pytest.mark.parametrize("body, needles", [
    ('[study]\nmethods = ["TeachingBot", "Magic", "RGW"]\n', ["unknown method", "Magic"]),
    ('[characters]\nset = ["一", "乙", "\u9fff"]\n', ["is not in"]),
    ('[study]\nrepetitions = 0\n', ["study.repetitions = 0"]),
    ('[impedance]\nk_min = [1300, 1300, 1300]\n', ["k_min"]),
    ('[study\n', ["not valid TOML"]),
])
def test_bad_protocol_is_a_one_line_error(tb, tmp_path, tiny_protocol_path, participants_dir,
                                          body, needles):
    f = tmp_path / "bad.toml"
    f.write_text(f'extends = "{tiny_protocol_path.as_posix()}"\n' + body, encoding="utf-8")
    res = _run(tb, f, tmp_path / "out", participants_dir / "P2-1.toml")
    assert_one_line_error(res, *needles)
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").rglob("*.mcap"))


@pytest.mark.parametrize("body, needles", [
    ('id = "P9-1"\nlevel = 7\nkind = "simulated"\nseed = 1\n', ["level"]),
    ('id = "P9-1"\nlevel = 1\nkind = "simulated"\nseed = 1\ncolour = "red"\n', ["colour"]),
    ('id = "P9-1"\nlevel = 1\n', ["kind"]),
    ("id = [\n", ["TOML"]),
])
def test_bad_participant_is_a_one_line_error(tb, tmp_path, tiny_protocol_path, body, needles):
    f = tmp_path / "P9-1.toml"
    f.write_text(body, encoding="utf-8")
    res = _run(tb, tiny_protocol_path, tmp_path / "out", f)
    assert_one_line_error(res, *needles)


def _tb_subprocess(args, env_extra=None):
    env = {**os.environ, "TB_CHARACTER_DATA": str(FIXTURE_DATA), "OMP_NUM_THREADS": "1",
           **(env_extra or {})}
    return subprocess.Popen([sys.executable, "-m", "teachingbot_cli", *args], cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def test_sigkill_then_resume_gives_the_same_writings(tmp_path, tiny_protocol_path,
                                                     participants_dir):
    import random

    participant = participants_dir / "P1-2.toml"
    base = ["session", "run", "--protocol", str(tiny_protocol_path), "--participant",
            str(participant)]
    straight = tmp_path / "straight"
    proc = _tb_subprocess([*base, "--out", str(straight)])
    assert proc.wait(timeout=600) == 0, proc.stderr.read().decode()
    want = _digests(straight / "tiny" / "P1-2")

    killed = tmp_path / "killed"
    folder = killed / "tiny" / "P1-2"
    stop_after = random.Random(os.getpid()).randint(2, len(want) - 2)
    proc = _tb_subprocess([*base, "--out", str(killed)])
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            done = len(json.loads((folder / "manifest.json").read_text())["writings"])
        except (OSError, ValueError):
            done = 0
        if done >= stop_after:
            break
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    partial = _digests(folder)
    assert 0 < len(partial) < len(want), "the kill should land mid-session"

    proc = _tb_subprocess([*base, "--out", str(killed), "--resume"])
    assert proc.wait(timeout=600) == 0, proc.stderr.read().decode()
    got = _digests(folder)
    assert list(got) == list(want)  # same writings, same order, none missing or doubled
    assert got == want  # byte-identical files
