"""``tb characters``: the study set, reference images and waypoints, learner-image extraction."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import typer

from teachingbot_cli.cli.console import console, print_json

ProtocolOpt = Annotated[str, typer.Option("--protocol", "-p",
                                          help="protocol name (protocols/<name>.toml) or file")]
JsonOpt = Annotated[bool, typer.Option("--json", help="print machine-readable JSON")]


def _protocol(name: str):
    from teachingbot_cli.study.protocol import load_protocol

    return load_protocol(name)


def _char(text: str) -> str:
    from teachingbot_cli.errors import DataError

    if len(text) != 1:
        raise DataError(f"{text!r} is not a single character: give one character, e.g. 木")
    return text


def _detected(writing) -> str:
    """One phrase on how the box was found."""
    from teachingbot_cli.characters.sheet import SheetLabel

    d = writing.detection
    if not d:
        return f"{writing.frame} frame"
    parts = [f"{writing.frame} frame"]
    if d.get("method") == "markers":
        parts.append(f"{d.get('markers_used', 0)} markers")
        label = SheetLabel.decode(d["label"]) if d.get("label") else None
        if label is not None:
            parts.append(f"label {label.key}")
    elif d.get("method") == "sheet":
        parts.append("sheet found" + (", box found" if d.get("box_found") else ""))
    elif d.get("box_found"):
        parts.append("box found")
    if d.get("turned_deg"):
        parts.append(f"turned back {d['turned_deg']}°")
    return ", ".join(parts)


def register(root: typer.Typer) -> None:
    app = typer.Typer(help="Reference characters: images, waypoints, validation, and "
                      "learner-image extraction.", no_args_is_help=True)
    root.add_typer(app, name="characters")

    @app.command("list")
    def list_cmd(protocol: ProtocolOpt = "paper", as_json: JsonOpt = False) -> None:
        """The protocol's study set with each character's stroke count (from the data)."""
        from teachingbot_cli.characters.reference import default_source

        proto = _protocol(protocol)
        src = default_source()
        rows = [{"char": c, "code": f"U+{ord(c):04X}", "strokes": src.get(c).n_strokes}
                for c in proto.characters.set]
        if as_json:
            print_json({"protocol": proto.protocol.name, "data": src.description,
                        "characters": rows})
            return
        from rich.table import Table

        table = Table(title=f"study set of protocol {proto.protocol.name} ({src.description})")
        for col in ("char", "code", "strokes"):
            table.add_column(col)
        for r in rows:
            table.add_row(r["char"], r["code"], str(r["strokes"]))
        console.print(table)

    @app.command("show")
    def show_cmd(
        char: Annotated[str, typer.Argument(help="one character, e.g. 木")],
        out: Annotated[Path, typer.Option("--out", "-o", help="PNG file to write")],
        protocol: ProtocolOpt = "paper",
    ) -> None:
        """One figure: the character, each stroke image, and the extracted waypoints."""
        from teachingbot_cli.characters.figure import reference_figure
        from teachingbot_cli.characters.reference import reference_for

        ref = reference_for(_protocol(protocol), _char(char))
        out.parent.mkdir(parents=True, exist_ok=True)
        reference_figure(ref, out)
        console.print(f"{char}: {ref.n_strokes} strokes, {ref.waypoints.n_points} waypoints "
                      f"{ref.counts} → {out}")

    @app.command("validate")
    def validate_cmd(
        chars: Annotated[list[str] | None, typer.Argument(
            help="characters to check (default: the protocol's study set)")] = None,
        protocol: ProtocolOpt = "paper",
        max_mean: Annotated[float, typer.Option(
            help="largest mean DTW per step against the median, px")] = 1.0,
        max_deviation: Annotated[float, typer.Option(
            help="largest deviation along the DTW path, px")] = 4.0,
        as_json: JsonOpt = False,
    ) -> None:
        """Check image-extracted waypoints against the data's medians; exit 1 on a failure."""
        from teachingbot_cli.characters.reference import reference_for
        from teachingbot_cli.characters.validate import check_reference

        proto = _protocol(protocol)
        todo = [_char(c) for c in (chars or proto.characters.set)]
        checks = [c for ch in todo
                  for c in check_reference(reference_for(proto, ch), max_mean, max_deviation)]
        failed = [c for c in checks if not c.passed]
        means = [c.mean_step_px for c in checks]
        summary = {
            "characters": len(todo), "strokes": len(checks), "failed": len(failed),
            "directions_right": sum(c.direction_right for c in checks),
            "mean_step_px": round(sum(means) / len(means), 4),
            "worst_mean_step_px": max(means),
            "worst_deviation_px": max(c.max_deviation_px for c in checks),
            "thresholds": {"max_mean_px": max_mean, "max_deviation_px": max_deviation},
        }
        if as_json:
            print_json({"protocol": proto.protocol.name, "summary": summary,
                        "strokes": [c.as_dict() for c in checks]})
        else:
            from rich.table import Table

            table = Table(title="image-extracted reference waypoints vs the data's medians")
            for col in ("char", "stroke", "n", "DTW/step px", "max dev px", "direction", ""):
                table.add_column(col)
            for c in checks:
                table.add_row(c.char, str(c.stroke + 1), str(c.n_waypoints),
                              f"{c.mean_step_px:.2f}", f"{c.max_deviation_px:.2f}",
                              "right" if c.direction_right else "[red]WRONG[/]",
                              "ok" if c.passed else "[red]FAIL[/]")
            console.print(table)
            console.print(
                f"{summary['strokes']} strokes of {summary['characters']} characters: "
                f"{summary['directions_right']} directions right, mean DTW per step "
                f"{summary['mean_step_px']:.2f} px (worst {summary['worst_mean_step_px']:.2f}), "
                f"worst deviation {summary['worst_deviation_px']:.2f} px; "
                f"{len(failed)} beyond thresholds (mean ≤ {max_mean:g}, deviation ≤ "
                f"{max_deviation:g} px, direction right)")
        if failed:
            raise typer.Exit(1)

    @app.command("extract")
    def extract_cmd(
        image: Annotated[Path, typer.Argument(help="learner image: photo, scan or render")],
        char: Annotated[str, typer.Option("--char", "-c", help="the character written")],
        frame: Annotated[Literal["auto", "markers", "box", "ink"], typer.Option(
            help="auto: the sheet's markers, else the sheet and its printed box, else the "
            "ink's extent; markers: the printed sheet's markers only; box: the image is the "
            "character box (resize only); ink: fit the ink's bounding box to the "
            "reference's")] = "auto",
        key: Annotated[str | None, typer.Option(
            help="the writing's key (e.g. 木/pretest/1): a labelled sheet of another writing "
            "is refused")] = None,
        protocol: ProtocolOpt = "paper",
        strict: Annotated[bool, typer.Option(
            help="exit 1 unless every stroke is found and no ink is left unexplained")] = False,
        figure: Annotated[Path | None, typer.Option(
            "--figure", help="also draw the detection and the found strokes into this PNG")]
        = None,
        as_json: JsonOpt = False,
    ) -> None:
        """Split a learner's photo, scan or image into the reference's strokes (waypoints and
        statuses, in the S×S box frame).

        Exits 0 and reports doubtful or missing strokes (and no_ink for a blank page); with
        --strict it exits 1 then. A photo that cannot be read honestly (the wrong writing,
        several boxes, a sideways photo that cannot be turned back) is a one-line error.
        """
        from teachingbot_cli.characters.photo import extract
        from teachingbot_cli.characters.reference import reference_for
        from teachingbot_cli.characters.segment import read_oriented

        proto = _protocol(protocol)
        ref = reference_for(proto, _char(char))
        picture, orientation = read_oriented(image)
        writing = extract(picture, ref, frame, proto.page.char_box_m * 1000.0, key,
                          proto.characters.segmentation)
        if figure is not None:
            from teachingbot_cli.characters.figure import photo_figure

            figure.parent.mkdir(parents=True, exist_ok=True)
            photo_figure(picture, ref, writing, figure)
        if as_json:
            print_json({"image": str(image), "exif_orientation": orientation,
                        **writing.as_dict()})
        else:
            from rich.table import Table

            table = Table(title=f"{image.name}: {char} ({_detected(writing)}, "
                          f"{writing.binarisation} threshold)")
            for col in ("stroke", "status", "score", "n", "reason"):
                table.add_column(col)
            for k, st in enumerate(writing.statuses):
                colour = {"found": "green", "doubtful": "yellow", "missing": "red"}[st.status]
                table.add_row(str(k + 1), f"[{colour}]{st.status}[/]", f"{st.score:.2f}",
                              str(ref.counts[k]), "" if writing.no_ink else st.reason)
            console.print(table)
            for issue in writing.issues:
                console.print(f"[yellow]note:[/] {issue}")
            if writing.detection.get("orientation"):
                console.print(f"[yellow]note:[/] orientation {writing.detection['orientation']}")
            console.print({"ok": "all strokes found", "no_ink": "no_ink: nothing is written",
                           "incomplete": "[yellow]incomplete: a stroke is missing[/]",
                           "doubtful": "[yellow]doubtful: not every stroke was found "
                           "cleanly[/]"}[writing.status])
        if strict and not writing.ok:
            raise typer.Exit(1)

    @app.command("render")
    def render_cmd(
        out: Annotated[Path, typer.Option("--out", "-o", help="folder to write into")],
        protocol: ProtocolOpt = "paper",
    ) -> None:
        """Write each study character's image, stroke images, waypoints and figure to a folder."""
        from teachingbot_cli.characters.export import write_reference_files
        from teachingbot_cli.characters.reference import reference_for

        proto = _protocol(protocol)
        out.mkdir(parents=True, exist_ok=True)
        for c in proto.characters.set:
            folder = write_reference_files(reference_for(proto, c), out)
            console.print(f"{c}: {folder}")
        console.print(f"{len(proto.characters.set)} characters rendered into {out}")
