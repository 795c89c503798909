"""The live view's tests: a short simulated session run twice (with ``--live`` and two clients
watching, and without), shared by the tests of this folder."""

from __future__ import annotations

import asyncio
import json
import os
import re
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from tests.conftest import FIXTURE_DATA, one_stroke_protocol

ROOT = Path(__file__).resolve().parents[2]

pytest.importorskip("foxglove", reason="the live view needs foxglove-sdk (installed by .[dev])")
pytest.importorskip("websockets", reason="the test client needs websockets (installed by .[dev])")

PARTICIPANT = ROOT / "participants" / "P2-1.toml"


@pytest.fixture(scope="session")
def mini_protocol_path(tmp_path_factory) -> Path:
    return one_stroke_protocol(tmp_path_factory.mktemp("protocols") / "mini.toml", "mini",
                               "Live-view tests: three one-stroke characters, L = 2, M = 1.",
                               "iterations = 1\n")


class TB:
    """``tb`` in a subprocess whose stderr is drained by a thread (a full pipe would stall it)."""

    def __init__(self, *args: str):
        env = {**os.environ, "TB_CHARACTER_DATA": str(FIXTURE_DATA), "OMP_NUM_THREADS": "1",
               "COLUMNS": "200"}
        self.proc = subprocess.Popen([sys.executable, "-m", "teachingbot_cli", *args], cwd=ROOT,
                                     env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, encoding="utf-8")
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._drain, daemon=True)
        self._reader.start()

    def _drain(self) -> None:
        for line in self.proc.stderr:
            self.lines.append(line)

    def url(self, timeout: float = 120.0) -> str:
        """The live view's address, once the process has printed it."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for line in list(self.lines):
                m = re.search(r"ws://[0-9.]+:\d+", line)
                if m:
                    return m.group(0)
            if self.proc.poll() is not None:
                break
            time.sleep(0.02)
        self.proc.kill()
        raise AssertionError(f"no live view address printed: {''.join(self.lines)}")

    def wait(self, timeout: float = 600.0) -> int:
        try:
            code = self.proc.wait(timeout)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
        self._reader.join(timeout=5)
        return code

    @property
    def stderr(self) -> str:
        return "".join(self.lines)


@dataclass
class LiveRun:
    """The session run with ``--live`` and the one without, and what the clients saw."""

    live_folder: Path
    plain_folder: Path
    watcher: object  # client.Received of the client that watched to the end
    vanished: object  # client.Received of the client that dropped its connection mid-writing
    running_when_vanished: bool
    stderr: str
    extra: dict = field(default_factory=dict)


@pytest.fixture(scope="session")
def live_run(tmp_path_factory, mini_protocol_path) -> LiveRun:
    from teachingbot_cli.live import client
    from teachingbot_cli.record import topics

    out = tmp_path_factory.mktemp("live")
    base = ["session", "run", "--protocol", str(mini_protocol_path), "--participant",
            str(PARTICIPANT)]
    plain = TB(*base, "--out", str(out / "plain"))
    live = TB(*base, "--out", str(out / "live"), "--live-port", "0")
    url = live.url()
    state = {}

    def mid_writing(received) -> bool:
        """A control sample of a guided writing whose /writing (sent at its close) has not come:
        the loop or the recording of that writing is under way."""
        by_topic = received.by_topic()
        control, progress = by_topic.get(topics.CONTROL), by_topic.get("/session/progress")
        if not (control and control.count and progress and progress.messages):
            return False
        now = json.loads(progress.messages[-1][1])
        closed = {json.loads(p)["key"] for _, p in by_topic[topics.WRITING].messages} \
            if topics.WRITING in by_topic else set()
        if now["state"] != "writing" or not now["current"]["guided"] \
                or now["current"]["key"] in closed:
            return False
        state["running"] = live.proc.poll() is None
        state["progress"] = now
        return True

    async def both():
        return await asyncio.gather(client.watch(url, seconds=600),
                                    client.watch(url, seconds=600, abort_when=mid_writing))

    watcher, vanished = asyncio.run(both())
    assert live.wait() == 0, live.stderr
    assert plain.wait() == 0, plain.stderr
    return LiveRun(out / "live" / "mini" / "P2-1", out / "plain" / "mini" / "P2-1", watcher,
                   vanished, state.get("running", False), live.stderr,
                   {"progress_when_vanished": state.get("progress")})
