"""``tb view``: replay a recorded session to Foxglove."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from teachingbot_cli.cli.console import err_console


def _say(line: str) -> None:
    err_console.print(line, soft_wrap=True, highlight=False)


def register(root: typer.Typer) -> None:
    @root.command("view")
    def view_cmd(
        folder: Annotated[Path, typer.Argument(help="a session folder: RUNS/<protocol>/<participant>")],
        port: Annotated[int, typer.Option(min=0, max=65535, help="port (0: any free one)")] = 8765,
        host: Annotated[str, typer.Option(help="address to listen on (127.0.0.1: this machine only)")] = "127.0.0.1",
        speed: Annotated[float, typer.Option(min=0.01, max=10_000.0, help="replay speed (1: as recorded)")] = 1.0,
        start: Annotated[str | None, typer.Option("--from", help="start at this writing key, e.g. 木/teaching/2")] = None,
        gap: Annotated[float, typer.Option(min=0.0, help="seconds between two writings")] = 1.0,
        rate: Annotated[float, typer.Option(min=1.0, max=1000.0, help="control samples per second of the writing's time")] = 50.0,
        wait: Annotated[bool, typer.Option(help="start when a client has subscribed")] = True,
        hold: Annotated[bool, typer.Option("--hold/--once", help="keep serving after the end (Ctrl-C stops), or exit")] = True,
    ) -> None:
        """Replay a recorded session to a Foxglove WebSocket server, as a live session is shown."""
        import time

        from teachingbot_cli.live.replay import Replay
        from teachingbot_cli.live.server import LiveServer
        from teachingbot_cli.live.view import announce

        replay = Replay(folder, start=start)
        server = LiveServer(host, port)
        try:
            replay.advertise(server)  # before anyone can connect: see live.view.SESSION_CHANNELS
            announce(server, _say)
            if wait:
                _say("waiting for a client to subscribe …")
                while not server.wait_for_subscriber(0.5):
                    pass
                server.settle()  # the client's other channels are being subscribed
            result = replay.run(server, speed=speed, rate_hz=rate, gap_s=gap, say=_say)
            _say(f"replayed {result.writings} writing(s), {result.messages} messages"
                 + (f"; {len(result.problems)} problem(s)" if result.problems else ""))
            if hold:
                _say("holding the last writing; Ctrl-C stops")
                while True:
                    time.sleep(1.0)
        finally:
            server.stop()
