"""``tb session run --live``: a session shown as it runs.

:class:`LiveView` is the study's :class:`~teachingbot_cli.study.session.SessionObserver` and the
controller's loop watcher at once. As each writing's recorder opens it starts the writing's
scene, taps the recorder — every JSON message the file gets is published with the same bytes,
topic and schema — and tells the :class:`~.stream.ControlStream` the writing's clock; the 1 kHz
samples come from the loop itself, decimated. The session's progress events become
``/session/progress``. Nothing here can fail a writing: the recorder drops what a tap raises,
the session drops what an observer raises, and the SDK drops what a client cannot take.

Use it around the sessions it should follow (one at a time, in this thread)::

    with LiveView(port=8765) as live:
        run_study(jobs, 1, progress, observer=live)
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from teachingbot_cli.control.controller import LOOP_WATCH
from teachingbot_cli.live import progress as live_progress
from teachingbot_cli.live import scene
from teachingbot_cli.live.server import DEFAULT_PORT, LOCAL_HOST, LiveServer
from teachingbot_cli.live.stream import DEFAULT_RATE_HZ, ControlStream
from teachingbot_cli.record import topics
from teachingbot_cli.record.writer import TOPIC_SCHEMAS

#: Channels opened before anyone can connect: those every session with the robot has. A
#: channel opened later reaches a connected client only once it has subscribed (what was sent
#: before, it gets again only as kept state, see ``server``); the others (plan topics, the
#: camera, safety events, the questionnaire) open with their first message.
SESSION_CHANNELS = {
    **{t: TOPIC_SCHEMAS[t] for t in (topics.WRITING, topics.EVENTS, topics.LOG, topics.REFERENCE,
                                     topics.WRITTEN, topics.SCENE, topics.CONTROL)},
    scene.PEN: "foxglove.SceneUpdate", scene.WORKSPACE: "foxglove.SceneUpdate",
    live_progress.PROGRESS: live_progress.SESSION_PROGRESS,
}


class LiveView:
    """A live server following sessions (see the module docstring)."""

    def __init__(self, host: str = LOCAL_HOST, port: int = DEFAULT_PORT, *,
                 rate_hz: float = DEFAULT_RATE_HZ):
        self.server = LiveServer(host, port)
        try:
            for topic, schema_name in SESSION_CHANNELS.items():
                self.server.channel(topic, schema_name)
            self.stream = ControlStream(self.server, rate_hz)
        except Exception:
            self.server.stop()
            raise
        self.tracker = live_progress.ProgressTracker()
        self._sessions = 0
        self._page: Any = None
        self._token = None

    @property
    def url(self) -> str:
        return self.server.url

    def __enter__(self) -> LiveView:
        self._token = LOOP_WATCH.set(self.stream)
        return self

    def __exit__(self, *exc) -> None:
        if self._token is not None:
            LOOP_WATCH.reset(self._token)
            self._token = None
        self.close()

    def close(self) -> None:
        try:
            self.stream.stop()
        finally:
            self.server.stop()

    # -- SessionObserver --------------------------------------------------------------------
    def writing(self, recorder) -> None:
        """A writing's recorder opened: show its scene, tap its messages, clock its samples."""
        meta, ns = recorder.meta, int(recorder.start_ns)
        self.stream.writing(ns, meta.guided)  # publishes what is left of the last writing
        self.server.begin_writing(ns)
        page = dict(meta.extra).get("page")
        if page and page != self._page:
            self.server.publish_json(scene.WORKSPACE, "foxglove.SceneUpdate",
                                     scene.workspace(page, ns), ns)
            self._page = page
        self.tracker.writing_opened(meta.key, meta.method, meta.guided)
        self._progress(ns)
        recorder.tap = self.server.publish

    def progress(self, event: dict[str, Any]) -> None:
        kind = event.get("kind")
        if kind == "start":
            if self._sessions:
                self.server.new_session()
                self._page = None
            self._sessions += 1
            self.tracker.start(event)
        elif kind == "writing":
            self.stream.flush()
            self.tracker.writing_done(event["key"], event["status"], event["done"])
            self._progress(self.server.latest_ns)
        elif kind == "done":
            self.stream.flush()
            self.tracker.finished()
            self._progress(self.server.latest_ns)

    def _progress(self, ns: int) -> None:
        ns = ns or time.time_ns()
        self.server.publish_json(live_progress.PROGRESS, live_progress.SESSION_PROGRESS,
                                 self.tracker.message(), ns)



def open_live(host: str | None, port: int | None, rate_hz: float, jobs: int = 1,
              say: Callable[[str], None] = print) -> LiveView:
    """The live view of ``tb session run`` (``None``: the defaults), announced with ``say``."""
    from teachingbot_cli.errors import TBError

    if jobs > 1:
        raise TBError("--live follows one session at a time: use --jobs 1")
    view = LiveView(host or LOCAL_HOST, DEFAULT_PORT if port is None else port, rate_hz=rate_hz)
    announce(view.server, say)
    return view


def announce(server: LiveServer, say: Callable[[str], None] = print) -> None:
    """Say where to connect, and warn when others on the network can."""
    from teachingbot_cli.live import LAYOUT

    say(f"live view: {server.url}  (Foxglove: Open connection → Foxglove WebSocket; "
        f"layout: {LAYOUT})")
    if server.host not in (LOCAL_HOST, "localhost", "::1"):
        say(f"warning: the live view listens on {server.host}: anyone who can reach this "
            "machine can watch the session")
