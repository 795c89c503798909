"""A minimal Foxglove WebSocket client: subscribes to every channel and keeps what arrives.

Not a viewer — the tests and ``tb bench --only live`` use it to stand in for Foxglove: it speaks
the Foxglove WebSocket protocol (subprotocol ``foxglove.sdk.v1``, the SDK's name for
``foxglove.websocket.v1``; both are offered), subscribes to each channel as it is advertised,
and records per channel its advertisement and the messages (receive order, log time, payload).

The SDK (0.30) sends an advertisement before it registers the channels for the client, so a
client that subscribes at once may be told ``Unknown channel ID`` (a race in
``connected_client.rs``); this client then subscribes again, a few times at most.
Needs the ``websockets`` package (a test dependency)::

    python -m teachingbot_cli.live.client ws://127.0.0.1:8765 --seconds 10
"""

from __future__ import annotations

import asyncio
import base64
import json
import struct
import time
from dataclasses import dataclass, field
from typing import Any

SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")
OP_MESSAGE_DATA = 0x01
RESUBSCRIBE_MAX = 5


@dataclass
class ChannelSeen:
    """An advertised channel and what arrived on it."""

    id: int
    topic: str
    encoding: str
    schema_name: str
    schema_encoding: str
    schema: bytes
    messages: list[tuple[int, bytes]] = field(default_factory=list)
    count: int = 0


@dataclass
class Received:
    """Everything one client saw."""

    subprotocol: str = ""
    server_info: dict[str, Any] = field(default_factory=dict)
    channels: dict[int, ChannelSeen] = field(default_factory=dict)
    closed_by: str = ""
    resubscribed: int = 0  #: subscriptions repeated after the SDK's "Unknown channel ID"

    def by_topic(self) -> dict[str, ChannelSeen]:
        return {c.topic: c for c in self.channels.values()}

    def counts(self) -> dict[str, int]:
        return {c.topic: c.count for c in self.channels.values()}


async def watch(url: str, *, seconds: float | None = None, keep: bool = True,
                until=None, abort_when=None, connect_timeout: float = 10.0) -> Received:
    """Subscribe to everything at ``url`` and collect until the server closes, ``seconds``
    pass or ``until(received)`` is true (then close politely). If ``abort_when(received)``
    becomes true the connection is dropped without a close handshake (a vanished client)."""
    import websockets

    out = Received()
    deadline = None if seconds is None else time.monotonic() + seconds
    ws = await _connect(url, connect_timeout)
    out.subprotocol = ws.subprotocol or ""
    subs: dict[int, ChannelSeen] = {}
    try:
        while True:
            timeout = None if deadline is None else max(0.0, deadline - time.monotonic())
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout)
            except TimeoutError:
                out.closed_by = "timeout"
                break
            except websockets.ConnectionClosed:
                out.closed_by = "server"
                break
            if isinstance(frame, str):
                await _control(ws, json.loads(frame), out, subs)
            elif frame and frame[0] == OP_MESSAGE_DATA:
                sub, log_time = struct.unpack_from("<IQ", frame, 1)
                ch = subs.get(sub)
                if ch is not None:
                    ch.count += 1
                    if keep:
                        ch.messages.append((log_time, bytes(frame[13:])))
            if abort_when is not None and abort_when(out):
                ws.transport.abort()
                out.closed_by = "aborted"
                return out
            if until is not None and until(out):
                out.closed_by = "client"
                break
    finally:
        if out.closed_by != "aborted":
            await ws.close()
    return out


async def _connect(url: str, timeout: float):
    import websockets

    deadline = time.monotonic() + timeout
    while True:
        try:
            return await websockets.connect(url, subprotocols=list(SUBPROTOCOLS), max_size=None,
                                            proxy=None, open_timeout=timeout, close_timeout=1)
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.05)


async def _control(ws, msg: dict[str, Any], out: Received, subs: dict[int, ChannelSeen]) -> None:
    op = msg.get("op")
    if op == "serverInfo":
        out.server_info = msg
    elif op == "status" and str(msg.get("message", "")).startswith("Unknown channel ID:"):
        cid = int(msg["message"].rsplit(":", 1)[1])
        sub = next((i for i, c in subs.items() if c.id == cid), None)
        if sub is not None and out.resubscribed < RESUBSCRIBE_MAX * max(1, len(subs)):
            out.resubscribed += 1
            await asyncio.sleep(0.005)
            await ws.send(json.dumps({"op": "subscribe",
                                      "subscriptions": [{"id": sub, "channelId": cid}]}))
    elif op == "advertise":
        new = []
        for c in msg["channels"]:
            if c["id"] in out.channels:
                continue
            raw = c.get("schema", "")
            schema = base64.b64decode(raw) if c.get("schemaEncoding") in ("protobuf",) \
                else raw.encode()
            seen = ChannelSeen(c["id"], c["topic"], c["encoding"], c.get("schemaName", ""),
                               c.get("schemaEncoding", ""), schema)
            out.channels[c["id"]] = seen
            sub_id = len(subs) + 1
            subs[sub_id] = seen
            new.append({"id": sub_id, "channelId": c["id"]})
        if new:
            await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))


def main(argv: list[str] | None = None) -> None:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("url")
    ap.add_argument("--seconds", type=float, default=None)
    args = ap.parse_args(argv)
    got = asyncio.run(watch(args.url, seconds=args.seconds, keep=False))
    print(json.dumps({"subprotocol": got.subprotocol, "closed_by": got.closed_by,
                      "messages": got.counts()}, ensure_ascii=False))


if __name__ == "__main__":
    main()
