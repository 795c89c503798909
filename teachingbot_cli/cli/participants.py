"""``tb participants``: create and list participant files (pseudonymous)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import typer

from teachingbot_cli.cli.console import console, err_console, print_json


def register(root: typer.Typer) -> None:
    app = typer.Typer(help="Participant files: pseudonymous ids, prior-experience level, seed.",
                      no_args_is_help=True)
    root.add_typer(app, name="participants")

    @app.command("new")
    def new_cmd(
        pid: Annotated[str, typer.Option("--id", help="pseudonymous code, e.g. P3-1")],
        level: Annotated[int, typer.Option(help="prior experience: 0 none, 1 basic, 2 proficient")],
        kind: Annotated[Literal["simulated", "human"],
                        typer.Option(help="a simulated learner or a person")] = "simulated",
        seed: Annotated[int | None, typer.Option(help="simulated: random seed "
                                                  "(default: derived from the id)")] = None,
        notes: Annotated[str, typer.Option(help="free text; no names, contacts or dates")] = "",
        slot: Annotated[int | None, typer.Option(
            min=0, help="counterbalancing slot (default: the lowest free one of the folder; "
            "`tb session plan` says which keeps block orders balanced)")] = None,
        out: Annotated[Path | None, typer.Option(help="folder (default: participants/)")] = None,
    ) -> None:
        """Enrol a participant: write <out>/<id>.toml with its counterbalancing slot; refuses to
        overwrite a file or reuse an id, a seed or a slot."""
        import warnings

        from teachingbot_cli.paths import PARTICIPANTS_DIR
        from teachingbot_cli.study.participants import PersonalDataWarning, new_participant

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", PersonalDataWarning)
            path = new_participant(out or PARTICIPANTS_DIR, pid, level, kind, seed, notes,
                                   slot)
        for w in caught:
            err_console.print(f"[yellow]warning:[/] {w.message}", highlight=False)
        from teachingbot_cli.study.participants import load_participant

        console.print(f"wrote {path} (slot {load_participant(path, warn=False).slot})",
                      highlight=False)

    @app.command("list")
    def list_cmd(
        folder: Annotated[Path | None, typer.Argument(help="folder (default: participants/)")] = None,
        as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False,
    ) -> None:
        """Show the participants of a folder (ids, levels, kinds, seeds, notes)."""
        import warnings

        from rich.table import Table

        from teachingbot_cli.paths import PARTICIPANTS_DIR
        from teachingbot_cli.study.participants import PersonalDataWarning, load_participants

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", PersonalDataWarning)
            people = load_participants(folder or PARTICIPANTS_DIR)
        for w in caught:
            err_console.print(f"[yellow]warning:[/] {w.message}", highlight=False)
        if as_json:
            print_json([{"id": p.id, "level": p.level, "kind": p.kind, "slot": p.slot,
                         "seed": p.seed,
                         "notes": p.notes, "learner": p.learner, "file": str(p.path)}
                        for p in people])
            return
        table = Table(title=f"{len(people)} participants in {folder or PARTICIPANTS_DIR}")
        for col in ("id", "level", "kind", "slot", "seed", "overrides", "notes"):
            table.add_column(col)
        for p in people:
            table.add_row(p.id, str(p.level), p.kind, "-" if p.slot is None else str(p.slot),
                          "" if p.seed is None else str(p.seed),
                          ", ".join(sorted(p.learner)) or "-", p.notes)
        console.print(table)
