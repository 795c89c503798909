"""``tb sheet``: printable practice sheets with markers and a label per writing box."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from teachingbot_cli.cli.console import console, print_json


def register(root: typer.Typer) -> None:
    app = typer.Typer(help="Printable practice sheets: true-scale writing boxes, corner markers "
                      "and a QR label per writing.", no_args_is_help=True)
    root.add_typer(app, name="sheet")

    @app.command("make")
    def make_cmd(
        participant: Annotated[str, typer.Option(
            "--participant", help="participant file, or an id (looked up in --participants)")],
        out: Annotated[Path, typer.Option("--out", "-o", help="F.pdf (all pages) or F.png "
                                          "(one PNG per page)")],
        protocol: Annotated[str, typer.Option("--protocol", "-p",
                                              help="protocol name or file")] = "paper",
        participants: Annotated[Path | None, typer.Option(
            help="the study's participant folder: gives the block order (default: the "
            "participant file's folder)")] = None,
        slot: Annotated[int | None, typer.Option(
            min=0, help="counterbalancing slot (default: the one the participant file records)")] = None,
        paper: Annotated[str, typer.Option(help="a4 or letter")] = "a4",
        grid: Annotated[str, typer.Option(help="guide lines in the box: none, tian (田) or mi "
                                          "(米)")] = "none",
        writing: Annotated[list[str] | None, typer.Option(
            help="only these writings (key, e.g. 木/pretest/1; repeatable): a retry's sheet")]
        = None,
        dpi: Annotated[int, typer.Option(min=72, max=1200, help="PNG resolution")] = 300,
        as_json: Annotated[bool, typer.Option("--json", help="print what was written as JSON")]
        = False,
    ) -> None:
        """Print the participant's sheets: one box per unguided writing of the session, at the
        protocol's box size (page.char_box_m), in session order."""
        from teachingbot_cli.characters.sheet import base_key, write_sheets
        from teachingbot_cli.errors import TBError
        from teachingbot_cli.paths import PARTICIPANTS_DIR
        from teachingbot_cli.study.protocol import load_protocol
        from teachingbot_cli.study.sheets import (
            resolve_participant,
            session_writings,
            sheet_pages,
        )

        proto = load_protocol(protocol)
        pid, _path, enrolled = resolve_participant(participant, participants or PARTICIPANTS_DIR)
        the_slot = slot if slot is not None else enrolled
        if the_slot is None:
            raise TBError(f"--participant {participant}: no counterbalancing slot recorded (the "
                          "session's order depends on it): enrol with tb participants new, or "
                          "give --slot N")
        todo = session_writings(proto, pid, the_slot)
        if writing:
            wanted = [base_key(w) for w in writing]
            known = {w.key: w for w in todo}
            unknown = [w for w in wanted if w not in known]
            if unknown:
                raise TBError(f"--writing {unknown[0]}: not an unguided writing of {pid}'s "
                              f"session under protocol {proto.protocol.name} (e.g. "
                              f"{todo[0].key})")
            todo = [known[w] for w in wanted]
        pages = sheet_pages(proto, pid, todo, paper.lower(), grid)
        files = write_sheets(pages, out, dpi)
        doc = {"participant": pid, "protocol": proto.protocol.name, "slot": the_slot,
               "paper": paper.lower(), "box_mm": proto.page.char_box_m * 1000,
               "boxes_per_page": len(pages[0].layout.origins), "pages": len(pages),
               "writings": [w.key for w in todo], "files": [str(f) for f in files]}
        if as_json:
            print_json(doc)
            return
        console.print(f"{pid}: {len(todo)} writings on {len(pages)} {paper} page(s), "
                      f"{doc['box_mm']:g} mm boxes → {', '.join(doc['files'])}")
        console.print(f"print at actual size (100 %, not 'fit to page'): each box's border "
                      f"must measure {doc['box_mm']:g} mm, or the participant writes at "
                      "another size than the robot teaches", highlight=False)
