"""The live view: a session streamed to Foxglove as it runs, or a recorded one replayed.

- :mod:`~teachingbot_cli.live.server` — :class:`LiveServer`, a Foxglove WebSocket server
  (``foxglove-sdk``) whose channels carry the files' topics with the files' schemas, and keep
  the current writing for clients that subscribe late;
- :mod:`~teachingbot_cli.live.stream` — :class:`ControlStream`, the controller's loop watcher:
  the 1 kHz log, decimated, published from its own thread;
- :mod:`~teachingbot_cli.live.view` — :class:`LiveView`, the session observer behind
  ``tb session run --live``;
- :mod:`~teachingbot_cli.live.replay` — ``tb view``: a recorded session folder, replayed;
- :mod:`~teachingbot_cli.live.scene`, :mod:`~teachingbot_cli.live.progress` — the workspace,
  the pen tip and the session's progress, the topics only the live view has;
- ``layout.json`` — a Foxglove layout for all of it.

Needs the optional ``foxglove-sdk`` package (``pip install 'teachingbot[live]'``); see
``docs/live.md``.
"""

from __future__ import annotations

from pathlib import Path

LAYOUT = Path(__file__).with_name("layout.json")
"""The Foxglove layout shipped with the project (Foxglove: Layouts → Import from file)."""
