"""A Foxglove WebSocket server carrying a session's topics, with the schemas of its files.

The server is the ``foxglove-sdk`` package's (a Rust server on its own threads). Each topic
becomes a channel the first time a message is published on it, with the schema record its
files have (``record.schemas``: the same JSON Schema bytes, the control sample's protobuf
``FileDescriptorSet``), so Foxglove decodes live and recorded data alike.

The SDK keeps a bounded queue per client and drops a slow client's oldest messages (a client
whose control queue overflows is disconnected); publishing never waits for a client.

A client that subscribes while a writing is under way would miss what was sent before, so
the server keeps the current writing's messages and sends them again on subscription:

- *state* topics (waypoint sets, plan, stiffness, the writing's image, ``/writing``, progress,
  workspace): the latest message, to every new subscriber;
- *scene* topics (``/scene/waypoints``, ``/scene/pen``): every update of the writing (entities
  replace each other by id, so a repeat is harmless), to every new subscriber;
- *trail* topics (``/log``, ``/events``, ``/control/safety``, ``/control/state``): the writing's
  messages, only to the first subscriber of the channel (a later one would see repeats).

Foxglove's listener callbacks only queue a note; the resending happens on the server's own
worker thread, never on the SDK's.
"""

from __future__ import annotations

import queue
import threading
import time
from collections import deque
from collections.abc import Sequence
from typing import Any

from teachingbot_cli.errors import TBError
from teachingbot_cli.live import progress as live_progress
from teachingbot_cli.live import scene
from teachingbot_cli.record import samples as sample_codec
from teachingbot_cli.record import schemas, topics

LOCAL_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
DEFAULT_BACKLOG = 4096  #: messages queued per client before its oldest are dropped
KEEP_MAX = 2_000  #: messages of one topic kept for late subscribers (the newest)

STATE, SCENE, TRAIL = "state", "scene", "trail"
_TRAIL_TOPICS = {topics.LOG, topics.EVENTS, topics.SAFETY, topics.CONTROL}
_SCENE_TOPICS = {topics.SCENE, scene.PEN}
_SESSION_TOPICS = {scene.WORKSPACE, live_progress.PROGRESS}  # kept across writings
_LIVE_SCHEMAS = {live_progress.SESSION_PROGRESS: live_progress.schema_bytes}


def sdk():
    """The ``foxglove`` package, or a one-line error saying how to install it."""
    try:
        import foxglove
        import foxglove.websocket  # noqa: F401
    except ImportError:
        raise TBError("the live view needs the foxglove-sdk package: "
                      "pip install 'teachingbot[live]'") from None
    return foxglove


def keep_kind(topic: str) -> str:
    """How a topic's messages are kept for late subscribers (see the module docstring)."""
    if topic in _TRAIL_TOPICS:
        return TRAIL
    if topic in _SCENE_TOPICS:
        return SCENE
    return STATE


def schema_record(schema_name: str) -> tuple[str, str, bytes]:
    """(message encoding, schema encoding, schema data) of ``schema_name``, as in the files."""
    if schema_name == schemas.CONTROL_SAMPLE:
        return "protobuf", "protobuf", sample_codec.file_descriptor_set()
    if schema_name in _LIVE_SCHEMAS:
        return "json", "jsonschema", _LIVE_SCHEMAS[schema_name]()
    return "json", "jsonschema", schemas.schema_bytes(schema_name)


class LiveServer:
    """The WebSocket server: ``publish`` messages, ``stop`` when done.

    ``port=0`` lets the system choose a free port (see :attr:`port`). Binding to anything but
    ``127.0.0.1`` makes the session visible to the network: do it only when asked.
    """

    def __init__(self, host: str = LOCAL_HOST, port: int = DEFAULT_PORT, *,
                 name: str = "TeachingBot", backlog: int = DEFAULT_BACKLOG):
        foxglove = sdk()
        from foxglove.websocket import ServerListener

        self._fg = foxglove
        self._context = foxglove.Context()
        self._lock = threading.RLock()
        self._channels: dict[str, Any] = {}
        self._schema_of: dict[str, str] = {}
        self._topic_of: dict[int, str] = {}
        self._kept: dict[str, deque[tuple[int, bytes, int]]] = {}  # (number, payload, time)
        self._published: dict[str, int] = {}  # messages sent per topic, ever
        self._subscribed: set[tuple[int, int]] = set()
        self._notes: queue.SimpleQueue = queue.SimpleQueue()
        self._any_subscriber = threading.Event()
        self._notes_served = 0  # subscription notes handled (see settle())
        self.sent: dict[str, int] = {}
        self.latest_ns = 0
        notes, published, topic_of = self._notes, self._published, self._topic_of

        class _Listener(ServerListener):
            # The SDK calls this once the subscription is in place: what was published up to
            # now is what the client missed (read without the lock: one dict lookup)
            def on_subscribe(self, client, channel) -> None:
                notes.put(("subscribe", client.id, channel.id,
                           published.get(topic_of.get(channel.id, ""), 0)))

            def on_unsubscribe(self, client, channel) -> None:
                notes.put(("unsubscribe", client.id, channel.id, 0))

        try:
            self._server = foxglove.start_server(
                name=name, host=host, port=int(port), context=self._context,
                server_listener=_Listener(), message_backlog_size=int(backlog))
        except Exception as e:  # the SDK raises its own error type for a port in use
            raise TBError(f"live view: cannot listen on {host}:{port} ({e}); choose another "
                          "port") from None
        self.host = host
        self.port = int(self._server.port)
        self._worker = threading.Thread(target=self._serve_notes, name="tb-live-server",
                                        daemon=True)
        self._worker.start()

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    # -- channels and messages --------------------------------------------------------------
    def channel(self, topic: str, schema_name: str):
        """The channel of ``topic`` (advertised to clients when first made)."""
        with self._lock:
            ch = self._channels.get(topic)
            if ch is None:
                encoding, schema_encoding, data = schema_record(schema_name)
                ch = self._fg.Channel(
                    topic, message_encoding=encoding, context=self._context,
                    schema=self._fg.Schema(name=schema_name, encoding=schema_encoding, data=data),
                    metadata={"teachingbot.schema": schema_name})
                self._channels[topic] = ch
                self._schema_of[topic] = schema_name
                self._topic_of[ch.id()] = topic
            elif self._schema_of[topic] != schema_name:
                raise ValueError(f"{topic}: published as {schema_name}, its channel carries "
                                 f"{self._schema_of[topic]}")
            return ch

    def publish(self, topic: str, schema_name: str, payload: bytes, log_ns: int) -> None:
        """Send one message (as its file would hold it) to every subscribed client."""
        self.publish_many(topic, schema_name, (payload,), (log_ns,))

    def publish_many(self, topic: str, schema_name: str, payloads: Sequence[bytes],
                     log_ns: Sequence[int]) -> None:
        """Send messages of one topic, in order (one lock and one lookup for all)."""
        with self._lock:
            ch = self.channel(topic, schema_name)
            kept = self._kept.get(topic)
            if kept is None:
                kept = self._kept[topic] = deque(maxlen=1 if keep_kind(topic) == STATE
                                                 else KEEP_MAX)
            log = ch.base.log  # foxglove.Channel.log without its per-call type checks
            first = self._published.get(topic, 0)
            for payload, ns in zip(payloads, log_ns, strict=True):
                log(payload, ns)
            kept.extend(zip(range(first, first + len(payloads)), payloads, log_ns, strict=True))
            self._published[topic] = first + len(payloads)
            self.sent[topic] = self.sent.get(topic, 0) + len(payloads)
            if len(payloads):
                self.latest_ns = max(self.latest_ns, int(max(log_ns)))

    def publish_json(self, topic: str, schema_name: str, message: Any, log_ns: int) -> None:
        self.publish(topic, schema_name, schemas.encode_json(message), log_ns)

    def begin_writing(self, ns: int) -> None:
        """A new writing starts: forget what was kept of the last one and clear the scenes
        (entities of the last writing's plan would otherwise stay in the 3D panel)."""
        with self._lock:
            for topic in list(self._kept):
                if topic not in _SESSION_TOPICS:
                    del self._kept[topic]
            for topic in _SCENE_TOPICS:
                ch = self._channels.get(topic)
                if ch is not None:
                    ch.log(schemas.encode_json(scene.update(delete_all_at=ns)), log_time=int(ns))
                    self.sent[topic] = self.sent.get(topic, 0) + 1

    def new_session(self) -> None:
        """Another participant's session starts: clients drop what they hold (in simulation
        its clock starts over)."""
        with self._lock:
            self._kept.clear()
            self.latest_ns = 0
            self._server.clear_session()

    # -- subscribers ------------------------------------------------------------------------
    @property
    def subscriptions(self) -> int:
        """Client subscriptions at the moment (summed over channels)."""
        return len(self._subscribed)

    def wait_for_subscriber(self, timeout: float | None = None) -> bool:
        """Block until some client has subscribed to some channel (True) or ``timeout``."""
        return self._any_subscriber.wait(timeout)

    def settle(self, quiet_s: float = 0.5, timeout_s: float = 5.0) -> bool:
        """Wait until no subscription has come or gone for ``quiet_s`` (True), or ``timeout_s``.

        A client subscribes to its channels in one request, but the SDK reports each channel
        on its own, later, and what a channel's subscriber missed is counted when the report is
        handled: a message published in between would reach the client twice (live, then
        again as missed). A replay waits for this before it starts."""
        end = time.monotonic() + timeout_s
        seen, since = self._notes_served, time.monotonic()
        while time.monotonic() < end:
            time.sleep(0.02)
            now = time.monotonic()
            if self._notes_served != seen or not self._notes.empty():
                seen, since = self._notes_served, now
            elif now - since >= quiet_s:
                return True
        return False

    def _serve_notes(self) -> None:
        while True:
            note = self._notes.get()
            if note is None:
                return
            kind, client, cid, missed = note
            try:
                if kind == "subscribe":
                    self._on_subscribe(client, cid, missed)
                else:
                    self._subscribed.discard((client, cid))
            except Exception:  # a client that left meanwhile: nothing to resend to
                pass
            self._notes_served += 1

    def _on_subscribe(self, client: int, cid: int, missed: int) -> None:
        with self._lock:
            first = not any(c == cid for _, c in self._subscribed)
            self._subscribed.add((client, cid))
            self._any_subscriber.set()
            topic = self._topic_of.get(cid)
            if topic is None or (keep_kind(topic) == TRAIL and not first):
                return
            ch = self._channels[topic]
            for number, payload, ns in list(self._kept.get(topic, ())):
                if number < missed:  # sent before the client subscribed
                    ch.log(payload, log_time=int(ns))

    def stop(self, linger_s: float = 0.5) -> None:
        """Close the server (clients are disconnected); safe to call twice. With subscribers,
        first wait ``linger_s`` so that what is queued for them is sent (the SDK drops a
        client's queue when it stops)."""
        with self._lock:
            if self._server is None:
                return
            server, self._server = self._server, None
        if self._subscribed and linger_s > 0:
            time.sleep(linger_s)
        self._notes.put(None)
        try:
            server.stop()
        finally:
            for ch in self._channels.values():
                ch.close()
            self._worker.join(timeout=5)

