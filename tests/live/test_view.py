"""``tb view``: a recorded session replayed to the same server, and its bad input."""

from __future__ import annotations

import asyncio
from collections import Counter

import pytest

from tests.conftest import assert_one_line_error
from tests.live.conftest import TB, LiveRun
from tests.live.test_live_session import LIVE_ONLY, clearing, file_messages


@pytest.fixture(scope="module")
def replayed(live_run: LiveRun):
    from teachingbot_cli.live import client

    tb = TB("view", str(live_run.live_folder), "--port", "0", "--speed", "100", "--gap", "0",
            "--once")
    got = asyncio.run(client.watch(tb.url(), seconds=300))
    assert tb.wait() == 0, tb.stderr
    return got, tb.stderr


def test_replay_sends_the_recorded_messages(live_run: LiveRun, replayed):
    got, stderr = replayed
    assert "replayed 15 writing(s)" in stderr
    counts = got.counts()
    assert counts and all(n > 0 for n in counts.values()), counts
    files = file_messages(live_run.live_folder)
    assert set(files) | LIVE_ONLY == set(counts)
    for topic, ch in got.by_topic().items():
        if topic in LIVE_ONLY:
            continue
        name, encoding, data, _ = files[topic]["schema"]
        assert (ch.schema_name, ch.schema) == (name, data), topic
        sent = Counter(m for m in ch.messages if not clearing(m[1]))
        recorded = Counter(files[topic]["messages"])
        if topic == "/control/state":  # every 20th tick of the file, byte for byte
            assert not sent - recorded
            assert sum(sent.values()) * 20 >= sum(recorded.values())
        else:  # every message of the file once, with its time and its bytes
            assert sent == recorded, topic


def test_replay_and_live_stream_the_same_control_samples(live_run: LiveRun, replayed):
    got, _ = replayed
    live = {m for m in live_run.watcher.by_topic()["/control/state"].messages}
    # the replay sends every 20th tick; live, a simulated loop faster than real time is thinned
    assert live and live <= set(got.by_topic()["/control/state"].messages)


def test_view_refuses_bad_input(tb, tmp_path, live_run: LiveRun):
    res = tb("view", str(tmp_path / "nowhere"), "--port", "0", "--once", "--no-wait")
    assert_one_line_error(res, "nowhere", "no such session folder")
    (tmp_path / "empty").mkdir()
    res = tb("view", str(tmp_path / "empty"), "--port", "0", "--once", "--no-wait")
    assert_one_line_error(res, "manifest")
    res = tb("view", str(live_run.live_folder), "--from", "木/teaching/9", "--port", "0",
             "--once", "--no-wait")
    assert_one_line_error(res, "木/teaching/9", "no such writing")
