"""One runner per session: two real processes on one session folder — the second is refused in
one line naming the first, the first completes untouched; a lock left by a killed runner is
recognised and taken over."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from teachingbot_cli.record.manifest import check_files, load_manifest
from tests.conftest import FIXTURE_DATA

ROOT = Path(__file__).resolve().parents[2]
PARTICIPANT = ROOT / "participants" / "P1-3.toml"


def _env(**extra):
    return {**os.environ, "TB_CHARACTER_DATA": str(FIXTURE_DATA), "OMP_NUM_THREADS": "1",
            **extra}


def _first_runner(protocol, out, go):
    """A runner (its own process) that holds the session before its second writing until
    ``go`` exists."""
    code = ("from teachingbot_cli.study.runner import plan_jobs, run_session\n"
            f"jobs = plan_jobs({str(protocol)!r}, [{str(PARTICIPANT)!r}], {str(out)!r}, "
            "resume=False, robot='sim', capture=None, "
            "factory='tests.study.factories:wait_for_go')\n"
            "print(run_session(jobs[0]).status)\n")
    return subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, env=_env(TB_TEST_GO=str(go)),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_holder(lock: Path, pid: int, proc) -> dict:
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            doc = json.loads(lock.read_text(encoding="utf-8"))
            if doc["pid"] == pid:
                return doc
        except (OSError, ValueError, KeyError):
            pass
        time.sleep(0.05)
    raise AssertionError(f"the first runner never took the lock: {proc.communicate()}")


def test_a_second_runner_is_refused_and_the_first_completes(tb, tmp_path, tiny_protocol_path):
    out, go = tmp_path / "runs", tmp_path / "go"
    folder = out / "tiny" / PARTICIPANT.stem
    first = _first_runner(tiny_protocol_path, out, go)
    try:
        holder = _wait_for_holder(folder / "session.lock", first.pid, first)
        assert holder["host"] == socket.gethostname()
        # the second runner: `tb session run` in this process, on the same session
        second = tb("session", "run", "--protocol", str(tiny_protocol_path), "--participant",
                    str(PARTICIPANT), "--out", str(out), "--resume")
        lines = [ln for ln in second.stderr.splitlines() if ln.strip()]
        assert second.exit_code == 6, second.stderr
        assert len(lines) == 1 and lines[0].startswith("error:"), second.stderr
        assert f"pid {first.pid}" in lines[0] and socket.gethostname() in lines[0], lines[0]
    finally:
        go.touch()
    stdout, stderr = first.communicate(timeout=300)
    assert first.returncode == 0, stderr
    assert stdout.strip() == "complete"
    manifest = load_manifest(folder)
    assert manifest.status == "complete" and check_files(folder, manifest) == []
    assert not list(folder.glob("*.interrupted")) and not list(folder.glob("*.partial"))
    assert not any(e.kind == "lock_taken_over" for e in manifest.operator_events)


def test_the_lock_of_a_killed_runner_is_taken_over_and_logged(tmp_path, tiny_protocol_path):
    from teachingbot_cli.study.operator import SessionAborted
    from teachingbot_cli.study.runner import plan_jobs, run_session
    from tests.study.factories import PLAN_ONLY

    out = tmp_path / "runs"
    folder = out / "tiny" / PARTICIPANT.stem
    code = ("import sys, time\n"
            "from teachingbot_cli.study.lock import SessionLock\n"
            "SessionLock(sys.argv[1]).acquire()\n"
            "print('locked', flush=True)\n"
            "time.sleep(120)\n")
    holder = subprocess.Popen([sys.executable, "-c", code, str(folder)], cwd=ROOT, env=_env(),
                              stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "locked"
    holder.send_signal(signal.SIGKILL)  # dies holding the lock: the OS releases it
    holder.wait()
    job = plan_jobs(tiny_protocol_path, [PARTICIPANT], out, resume=True, robot="sim",
                    capture=None, factory=PLAN_ONLY)[0]
    with pytest.raises(SessionAborted):  # the plan-only operator stops before the first writing
        run_session(job)
    events = [e for e in load_manifest(folder).operator_events if e.kind == "lock_taken_over"]
    assert len(events) == 1 and events[0].data["pid"] == holder.pid, events
    assert "no longer running" in events[0].reason
    assert json.loads((folder / "session.lock").read_text())["pid"] == os.getpid()


def test_a_lock_taken_over_for_a_dask_worker_is_logged_in_the_session(tb, tmp_path,
                                                                        tiny_protocol_path):
    """With --scheduler the client takes the lock over, the worker runs the session: the
    manifest still says whose lock was taken over, as a local run's does."""
    pytest.importorskip("distributed", reason="needs the [cluster] extra (in [dev])")
    out = tmp_path / "runs"
    folder = out / "tiny" / PARTICIPANT.stem
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    dead = int(gone.stdout)
    folder.mkdir(parents=True)
    (folder / "session.lock").write_text(json.dumps(
        {"pid": dead, "host": socket.gethostname(), "since": "2026-01-01T00:00:00+00:00",
         "command": "tb session run"}) + "\n", encoding="utf-8")
    res = tb("session", "run", "--protocol", str(tiny_protocol_path), "--participant",
             str(PARTICIPANT), "--out", str(out), "--resume", "--scheduler", "local:1")
    assert res.exit_code == 0, res.stderr
    manifest = load_manifest(folder)
    assert manifest.status == "complete" and check_files(folder, manifest) == []
    events = [e for e in manifest.operator_events if e.kind == "lock_taken_over"]
    assert len(events) == 1 and events[0].data["pid"] == dead, events
    assert "no longer running" in events[0].reason
