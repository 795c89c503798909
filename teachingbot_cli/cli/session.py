"""``tb session``: plan and run studies."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from teachingbot_cli.cli.console import console, err_console, print_json, progress_bars


def _participant_paths(participant: list[Path] | None, participants: Path | None) -> list[Path]:
    from teachingbot_cli.errors import TBError
    from teachingbot_cli.study.participants import participant_files

    paths = list(participant or [])
    if participants is not None:
        paths += participant_files(participants)
    if not paths:
        raise TBError("no participants given: use --participant FILE (repeatable) or "
                      "--participants DIR")
    return paths


class _ProgressView:
    """Rich progress bars fed by the sessions' events (from any process)."""

    def __init__(self, progress) -> None:
        self.p = progress
        self.overall = progress.add_task("study", total=0)
        self.tasks: dict[str, Any] = {}
        self.errors: list[str] = []

    def __call__(self, e: dict[str, Any]) -> None:
        pid = e.get("participant", "?")
        kind = e["kind"]
        if kind == "start":
            total, done = e["total"], e["done"]
            self.tasks[pid] = self.p.add_task(pid, total=total, completed=done)
            t = self.p.tasks[self.overall]
            self.p.update(self.overall, total=(t.total or 0) + total,
                          completed=t.completed + done)
        elif kind == "character" and pid in self.tasks:
            self.p.update(self.tasks[pid],
                          description=f"{pid} {e['char']} ({e['method']})")
        elif kind == "writing" and pid in self.tasks:
            phase = e["key"].split("/")[1]
            self.p.update(self.tasks[pid], advance=1,
                          description=f"{pid} {e['key'].split('/')[0]} {phase}")
            self.p.advance(self.overall)
        elif kind == "done" and pid in self.tasks:
            self.p.update(self.tasks[pid], description=f"{pid} done")
        elif kind == "error":
            self.errors.append(f"{pid}: {e['message']}")


def _say(line: str) -> None:
    err_console.print(line, soft_wrap=True, highlight=False)


def register(root: typer.Typer) -> None:
    app = typer.Typer(help="Plan and run study sessions (paper Algorithm 1).",
                      no_args_is_help=True)
    root.add_typer(app, name="session")

    @app.command("plan")
    def plan_cmd(
        protocol: Annotated[str, typer.Option(help="protocol file or name")] = "paper",
        participant: Annotated[list[Path] | None, typer.Option(
            help="participant file (repeatable)", metavar="FILE")] = None,
        participants: Annotated[Path | None, typer.Option(help="folder of participant files")] = None,
        json_out: Annotated[bool, typer.Option("--json", help="print JSON")] = False,
    ) -> None:
        """Print each participant's groups, method order and character order, and the balance
        of block orders so far; runs nothing."""
        from rich.table import Table

        from teachingbot_cli.characters.reference import stroke_counts
        from teachingbot_cli.study.assignment import assign, balance, cycle_length
        from teachingbot_cli.study.participants import check_slots, load_participant
        from teachingbot_cli.study.protocol import load_protocol

        proto = load_protocol(protocol)
        people = [load_participant(p) for p in _participant_paths(participant, participants)]
        missing = next((p for p in people if p.slot is None), None)
        if missing is not None:
            check_slots([missing])  # raises: no slot, and which one is free
        s = proto.study
        counts = stroke_counts(proto.characters.set)
        plans = [assign(p.id, p.slot, proto.characters.set, counts, s.methods, s.seed,
                        s.counterbalance, s.block_order) for p in people]
        bal = balance({p.id: p.slot for p in people}, s.methods, s.counterbalance)
        if json_out:
            print_json({"protocol": proto.protocol.name, "digest": proto.digest(),
                        "plans": [a.to_json() for a in plans],
                        "balance": None if bal is None else bal.to_json()})
        else:
            cycle = cycle_length(len(s.methods), s.counterbalance)
            table = Table(title=f"{proto.protocol.name}: {len(people)} participants, "
                          f"{s.counterbalance} block orders (cycle of {cycle})")
            table.add_column("participant", no_wrap=True)
            table.add_column("slot", justify="right")
            for m in s.methods:
                table.add_column(m, no_wrap=True, min_width=len(m))
            table.add_column("order", overflow="fold")
            for a in plans:
                table.add_row(a.participant, str(a.slot),
                              *(" ".join(a.groups[m]) for m in s.methods),
                              " → ".join(a.method_order))
            console.print(table)
            if bal is not None:
                bt = Table(title="participants per block order (slot s takes row s mod "
                           f"{len(bal.orders)})")
                bt.add_column("row", justify="right")
                bt.add_column("block order", overflow="fold")
                bt.add_column("n", justify="right")
                bt.add_column("participants (slot)", overflow="fold")
                for r, (order, ids, slots) in enumerate(bal.orders):
                    bt.add_row(str(r), " → ".join(order), str(len(ids)),
                               ", ".join(f"{i} ({sl})" for i, sl in zip(ids, slots,
                                                                         strict=True)))
                console.print(bt)
                console.print(f"next enrolment: slot {bal.next_slot} (row "
                              f"{bal.next_slot % len(bal.orders)})", highlight=False)
        if bal is not None:
            for slot, ids in bal.duplicates:
                err_console.print(f"[yellow]warning:[/] slot {slot} is held by "
                                  f"{' and '.join(ids)}: each participant needs their own",
                                  highlight=False)
            if not bal.balanced:
                c = bal.counts
                most, least = c.index(max(c)), c.index(min(c))
                err_console.print(
                    f"[yellow]warning:[/] block orders are unbalanced: row {most} "
                    f"({' → '.join(bal.orders[most][0])}) has {c[most]} participants, row "
                    f"{least} has {c[least]}; enrol the next participant with slot "
                    f"{bal.next_slot} (`tb participants new --slot {bal.next_slot}`)",
                    highlight=False, soft_wrap=True)
            elif len(people) % len(bal.orders):
                err_console.print(f"note: {len(people)} participants do not fill whole "
                                  f"cycles of {len(bal.orders)} block orders; the next "
                                  f"enrolment (slot {bal.next_slot}) continues the cycle",
                                  highlight=False)

    @app.command("run")
    def run_cmd(
        protocol: Annotated[str, typer.Option(help="protocol file or name")] = "paper",
        participant: Annotated[list[Path] | None, typer.Option(
            help="participant file (repeatable)", metavar="FILE")] = None,
        participants: Annotated[Path | None, typer.Option(help="folder of participant files")] = None,
        out: Annotated[Path, typer.Option(help="output folder (sessions go to OUT/<protocol>/<id>)")] = Path("runs"),
        jobs: Annotated[int, typer.Option(min=1, help="sessions run in parallel processes")] = 1,
        resume: Annotated[bool, typer.Option(help="continue interrupted sessions")] = False,
        scheduler: Annotated[str | None, typer.Option(
            help="run on Dask: tcp://HOST:8786 (a running cluster) or local[:N] (N worker "
                 "processes started here); default: local processes (--jobs)")] = None,
        robot: Annotated[str | None, typer.Option(
            help="robot: sim (default), or franka:HOST for the FR3 (needs --lab)")] = None,
        lab: Annotated[Path | None, typer.Option(
            help="lab file of the FR3: pen holder, tip, calibrated sheet (labs/)")] = None,
        capture: Annotated[str | None, typer.Option(
            help="override the protocol's capture: simulated, prompt, folder:DIR, camera:N, "
            "robot-path")] = None,
        json_out: Annotated[bool, typer.Option("--json", help="print the summary as JSON")] = False,
        live: Annotated[bool, typer.Option(
            help="show the session in Foxglove as it runs (a WebSocket server on this machine)")] = False,
        live_port: Annotated[int | None, typer.Option(
            min=0, max=65535, help="port of the live view (default 8765, 0: any free one); implies --live")] = None,
        live_host: Annotated[str | None, typer.Option(
            help="address the live view listens on (default 127.0.0.1: this machine only); implies --live")] = None,
        live_rate: Annotated[float, typer.Option(
            min=1.0, max=1000.0, help="live control samples per second of robot time")] = 50.0,
    ) -> None:
        """Run sessions: pre-test, teaching and evaluation of every character, recorded to MCAP."""
        import contextlib
        import time

        from teachingbot_cli.simulation import FACTORY, robot_factory
        from teachingbot_cli.study.executors import check_scheduler
        from teachingbot_cli.study.protocol import load_protocol
        from teachingbot_cli.study.runner import plan_jobs, run_study

        scheduler = check_scheduler(scheduler)
        paths = _participant_paths(participant, participants)
        robot_factory(load_protocol(protocol), robot, str(lab) if lab else None)  # checks only
        jobs_list = plan_jobs(protocol, paths, out, resume=resume, robot=robot,
                              capture=capture, factory=FACTORY, lab=str(lab) if lab else None)
        live_view = None
        if live or live_port is not None or live_host is not None:
            from teachingbot_cli.live.view import open_live

            live_view = open_live(live_host, live_port, live_rate, jobs, _say)
        t0 = time.monotonic()
        with live_view or contextlib.nullcontext(), \
                progress_bars(28) as progress:
            view = _ProgressView(progress)
            results = run_study(jobs_list, jobs, view, observer=live_view,
                                scheduler=scheduler)
        wall = time.monotonic() - t0
        rows = [{"participant": r.participant, "status": r.status, "writings": r.writings,
                 "resumed_from": r.resumed, "seconds": round(r.seconds, 2),
                 "folder": str(r.folder), "stops": r.stops} for r in results]
        if json_out:
            print_json({"wall_s": round(wall, 2), "sessions": rows})
            return
        from rich.table import Table

        table = Table(title=f"{len(rows)} session(s) in {wall:.1f} s")
        for col in ("participant", "status", "writings", "resumed from", "seconds", "folder"):
            table.add_column(col)
        for r in rows:
            table.add_row(r["participant"], r["status"], str(r["writings"]),
                          str(r["resumed_from"]), f"{r['seconds']:.1f}", r["folder"])
        console.print(table)
        for r in rows:
            for s in r["stops"]:
                err_console.print(f"{r['participant']}: {s}")
