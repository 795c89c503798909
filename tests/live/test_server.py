"""The server: late subscribers get the current writing, a stalled client holds nobody up,
a port in use and ``--live`` with several jobs are one-line errors."""

from __future__ import annotations

import asyncio
import base64
import json
import os
import socket
import threading

import pytest

from teachingbot_cli.errors import TBError
from teachingbot_cli.live import client
from teachingbot_cli.live.server import LiveServer
from tests.conftest import assert_one_line_error

T0 = 10**18


@pytest.fixture
def server():
    s = LiveServer(port=0)
    yield s
    s.stop()


def _watch(url, until, seconds=10.0):
    return asyncio.run(client.watch(url, seconds=seconds, until=until))


def _publish_writing(server, n=3):
    server.publish_json("/plan/training", "teachingbot.Waypoints", {"plan": 1}, T0)
    for i in range(n):
        server.publish_json("/log", "foxglove.Log", {"line": i}, T0 + i)
        server.publish("/control/state", "teachingbot.ControlSample", bytes([i]), T0 + i)
        server.publish_json("/scene/waypoints", "foxglove.SceneUpdate", {"entity": i}, T0 + i)


def test_late_subscribers_get_the_writing_so_far(server):
    _publish_writing(server)
    full = {"/plan/training": 1, "/log": 3, "/control/state": 3, "/scene/waypoints": 3}

    async def two_clients():
        async def later():
            await asyncio.sleep(1.0)
            return await client.watch(server.url, seconds=1.0)

        return await asyncio.gather(client.watch(server.url, seconds=2.5), later())

    first, second = asyncio.run(two_clients())
    # the first client saw the writing once, and the state and scene again when the second
    # joined (entities and states replace each other: harmless)
    assert first.counts() == {**full, "/plan/training": 2, "/scene/waypoints": 6}
    assert first.by_topic()["/control/state"].messages == [(T0 + i, bytes([i])) for i in range(3)]
    # joining while another client watches: the state and the scene again, not the log and
    # the samples (the other client would see them twice)
    assert {t: n for t, n in second.counts().items() if n} == {"/plan/training": 1,
                                                              "/scene/waypoints": 3}
    # alone again: the whole writing so far
    alone = _watch(server.url, lambda r: r.counts() == full)
    assert alone.counts() == full and alone.closed_by == "client"
    # a new writing: nothing of the last one is kept
    server.begin_writing(T0 + 10)
    later = _watch(server.url, lambda r: False, seconds=1.0)
    assert not any(later.counts().values())


def test_a_stalled_client_does_not_hold_up_the_others():
    server = LiveServer(port=0, backlog=256)  # per client: 256 messages, then the oldest go
    ch = server.channel("/control/state", "teachingbot.ControlSample")
    stalled = _stalled_subscriber(server.port, ch.id())
    try:
        assert _until(lambda: server.subscriptions == 1)
        done = {}
        reader = threading.Thread(target=lambda: done.update(r=_watch(
            server.url, lambda r: any(p == b"last" for _, p in
                                      r.by_topic().get("/control/state", _Empty()).messages),
            seconds=60)))
        reader.start()
        assert _until(lambda: server.subscriptions == 2)
        payload = bytes(470)
        for i in range(5_000):  # 2.3 MB the stalled client never reads
            server.publish("/control/state", "teachingbot.ControlSample", payload, T0 + i)
        server.publish("/control/state", "teachingbot.ControlSample", b"last", T0 + 5_000)
        reader.join(timeout=60)
        assert done["r"].closed_by == "client"  # the reader got the last one
    finally:
        stalled.close()
        server.stop()


def test_a_port_in_use_is_a_one_line_error(server, tb, tmp_path):
    with pytest.raises(TBError, match="cannot listen"):
        LiveServer(port=server.port)
    with pytest.raises(TBError, match="cannot listen on 256.0.0.1"):
        LiveServer("256.0.0.1", 0)
    res = tb("session", "run", "--protocol", "quick", "--participant", "participants/P0-1.toml",
             "--out", str(tmp_path), "--live-port", str(server.port))
    assert_one_line_error(res, "cannot listen", str(server.port))
    assert not any(tmp_path.iterdir())  # nothing started


def test_live_follows_one_session_at_a_time(tb, tmp_path):
    res = tb("session", "run", "--protocol", "quick", "--participants", "participants",
             "--out", str(tmp_path), "--live", "--jobs", "2")
    assert_one_line_error(res, "--jobs 1")


def test_listening_beyond_this_machine_is_announced_with_a_warning():
    from teachingbot_cli.live.view import announce

    lines = []

    class Far:
        host, url = "0.0.0.0", "ws://0.0.0.0:8765"

    announce(Far(), lines.append)
    assert lines[0].startswith("live view: ws://0.0.0.0:8765") and "layout" in lines[0]
    assert lines[1].startswith("warning:") and "0.0.0.0" in lines[1]
    lines.clear()
    Far.host = "127.0.0.1"
    announce(Far(), lines.append)
    assert len(lines) == 1


class _Empty:
    messages: list = []


def _until(cond, seconds=10.0) -> bool:
    import time

    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.01)
    return False


def _stalled_subscriber(port: int, channel_id: int) -> socket.socket:
    """A client that completes the handshake, subscribes to a channel and never reads again."""
    s = socket.create_connection(("127.0.0.1", port))
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall((f"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\n"
               f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
               "Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n")
              .encode())
    head = b""
    while b"\r\n\r\n" not in head:
        head += s.recv(1)
    assert b" 101 " in head.split(b"\r\n")[0], head
    text = json.dumps({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": channel_id}]}).encode()
    mask = os.urandom(4)
    s.sendall(bytes([0x81, 0x80 | len(text)]) + mask
              + bytes(c ^ mask[i % 4] for i, c in enumerate(text)))
    return s
