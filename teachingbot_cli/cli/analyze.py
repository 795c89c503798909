"""``tb analyze`` and ``tb export``: the study's results and its tidy tables, from the recorded
files only (``teachingbot_cli.analysis``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import typer

from teachingbot_cli.cli.console import console, err_console, number, print_json


def _pm(s: dict | None) -> str:
    if not s or s.get("mean") is None:
        return "NA"
    return f"{s['mean']:.2f} ± {s['sd']:.2f}" if s.get("sd") is not None else f"{s['mean']:.2f}"


def _p(v: float | None) -> str:
    if v is None:
        return "—"
    return "< 0.001" if v < 0.001 else f"{v:.3f}"


def _table(title: str, headers: list[str], rows: list[list[str]], *, names: tuple[str, ...] = (),
           left: tuple[str, ...] = ()):
    """A compact table that fits 80 columns: the ``names`` columns (methods) are never wrapped
    or cut, and every other cell wraps only at its spaces (``5.93 ±`` over ``18.55``) — each
    column is at least as wide as its longest word, so no number is ever cut or folded."""
    from rich import box
    from rich.table import Table

    table = Table(title=title, box=box.SIMPLE_HEAD, padding=(0, 1, 0, 0), pad_edge=False,
                  show_edge=False)
    for j, h in enumerate(headers):
        cells = [r[j] for r in rows]
        if h in names:
            table.add_column(h, no_wrap=True,
                             min_width=max([len(h), *(len(c) for c in cells)]))
        else:
            words = [w for c in cells for w in c.split()] or [""]
            table.add_column(h, justify="left" if h in left else "right",
                             min_width=max(len(w) for w in words), overflow="fold")
    for r in rows:
        table.add_row(*r)
    return table


def _print(results, holm: bool) -> None:
    from teachingbot_cli.analysis import paper

    doc = results.to_json()
    proto = doc["protocol"]
    digest = proto["digest"] or "mixed"
    console.print(f"[bold]{proto['name']}[/] (digest {digest}): {len(doc['participants'])} "
                  f"participant(s), L = {proto['repetitions_L']}, M = {proto['iterations_M']}; "
                  f"distances in {doc['units']['distance']}", highlight=False)
    if results.label != paper.HUMAN:
        console.print(f"[yellow]{results.label}[/]", highlight=False)
    by_status: dict[str, list[str]] = {}
    for p in doc["participants"]:
        by_status.setdefault(p["status"], []).append(p["id"])
    excluded = sum(len(p["excluded_characters"]) for p in doc["participants"])
    console.print("sessions: " + "; ".join(
        f"{len(ids)} {st}" + ("" if st == "complete" else f" ({', '.join(ids)})")
        for st, ids in sorted(by_status.items())) + f"; {excluded} character(s) excluded by "
        "the sessions", highlight=False)

    rows = []
    for r in doc["table3"]:
        ref = r["paper"] or {}
        rows.append([r["method"], _pm(r["m1"]), _pm(r["m2"]), _pm(r["force"]),
                     str(r["m1"]["n"]), _pm(ref.get("m1")), _pm(ref.get("m2")),
                     _pm(ref.get("force"))])
    console.print(_table("Table III: average similarity improvement and interaction force "
                         "(mean ± SD over participant × character)",
                         ["Method", "M1 %", "M2 %", "Force N", "cells", "paper M1 %",
                          "paper M2 %", "paper force N"], rows, names=("Method",)))

    cols = ["metric", "A", "B", "n", "mean diff", "95 % CI", "t", "df", "p", "d_z"]
    if holm:
        cols.insert(9, "p Holm")
    rows = []
    for t in doc["tests"]["results"]:
        row = [t["metric"], t["a"], t["b"], str(t["n"]), number(t["mean_diff"]),
               f"[{number(t['ci_low'])}, {number(t['ci_high'])}]", number(t["t"]), str(t["df"]),
               _p(t["p"]), number(t["d_z"])]
        if holm:
            row.insert(9, _p(t["p_holm"]))
        rows.append(row)
    console.print(_table("Paired t-tests across participants (A − B, per-participant means)",
                         cols, rows, names=("A", "B"), left=("metric",)))

    for title, key, by in (("By stroke count", "by_stroke_count", "strokes"),
                           ("By experience level", "by_level", "level")):
        groups: dict = {}
        for r in doc[key]:
            groups.setdefault((r["method"], r[by]), {})[r["metric"]] = r
        rows = [[method, str(g), *(_pm(per.get(m)) + (f" ({per[m]['n']})" if m in per else "")
                                   for m in ("m1", "m2", "force"))]
                for (method, g), per in groups.items()]
        console.print(_table(f"{title} (mean ± SD over cells)",
                             ["method", by, "M1 %", "M2 %", "force N"], rows,
                             names=("method",)))

    flags = doc["flags"]
    if flags:
        counts: dict[str, int] = {}
        for f in flags:
            counts[f["kind"]] = counts.get(f["kind"], 0) + 1
        err_console.print("flags: " + ", ".join(f"{k} × {v}" for k, v in sorted(counts.items())),
                          highlight=False)
        for f in flags:
            if f["kind"] in ("file_damaged", "file_changed", "file_missing", "file_unfinished",
                             "file_unlisted", "file_outside", "manifest_missing",
                             "session_incomplete", "session_aborted", "mixed_protocols",
                             "samples_incomplete", "trial_unreadable"):
                where = " ".join(x for x in (f["participant"], f["key"] or f["char"]) if x)
                err_console.print(f"  {f['kind']}: {where + ': ' if where else ''}"
                                  f"{f['message']}", highlight=False, soft_wrap=True)


def register(root: typer.Typer) -> None:
    @root.command("analyze")
    def analyze_cmd(
        runs: Annotated[list[Path], typer.Argument(help="folders holding session folders "
                                                        "(the --out of `tb session run`)")],
        json_out: Annotated[bool, typer.Option("--json", help="print results.json to stdout")] = False,
        out: Annotated[Path | None, typer.Option(help="write results.json, CSVs, figures and "
                                                      "report.html here")] = None,
        holm: Annotated[bool, typer.Option(help="Holm-correct the paired tests per metric")] = False,
        allow_mixed_protocols: Annotated[bool, typer.Option(
            "--allow-mixed-protocols", help="pool sessions run under different protocols")] = False,
        participant_figure: Annotated[str | None, typer.Option(
            "--participant-figure", help="participant of the adaptation figure (e.g. P2-3)")] = None,
        char: Annotated[str | None, typer.Option(help="character of the adaptation figure")] = None,
        unit: Annotated[Literal["mm", "px"], typer.Option(
            help="distance unit of D: mm (workspace) or px "
                                               "(the 128 px images, via the page mapping)")] = "mm",
        jobs: Annotated[int | None, typer.Option(min=1, help="processes reading sessions "
                                                             "(default: up to 2)")] = None,
        figures: Annotated[bool, typer.Option(help="draw the figures (with --out)")] = True,
    ) -> None:
        """M1/M2 improvement, force, Table III, paired tests, stroke-count and level breakdowns."""
        from teachingbot_cli.analysis.outputs import write_outputs
        from teachingbot_cli.analysis.results import analyse

        results = analyse(runs, unit=unit, holm=holm, allow_mixed=allow_mixed_protocols,
                          jobs=jobs)
        if out is not None:
            write_outputs(results, out, participant=participant_figure, char=char,
                          figures=figures)
        elif participant_figure or char:
            from teachingbot_cli.analysis.figures import pick_adaptation

            pick_adaptation(results, participant_figure, char)  # validate; drawn only with --out
            err_console.print("note: figures are written only with --out DIR")
        if json_out:
            print_json(results.to_json())
            return
        _print(results, holm)
        if out is not None:
            console.print(f"wrote {len(results.files)} files to {out} (report: "
                          f"{out / 'report.html'})", highlight=False)

    @root.command("export")
    def export_cmd(
        runs: Annotated[list[Path], typer.Argument(help="folders holding session folders")],
        format: Annotated[Literal["csv", "parquet"], typer.Option(
            "--format", help="file format of the tables")] = "csv",
        out: Annotated[Path, typer.Option(help="folder for the tables")] = Path("export"),
        tables: Annotated[str, typer.Option(help="comma-separated subset of writings, "
                                                 "waypoints, samples, metrics")] =
            "writings,waypoints,samples,metrics",
        allow_mixed_protocols: Annotated[bool, typer.Option(
            "--allow-mixed-protocols", help="pool sessions run under different protocols")] = False,
        unit: Annotated[Literal["mm", "px"], typer.Option(
            help="distance unit of the metrics table")] = "mm",
        json_out: Annotated[bool, typer.Option("--json", help="print what was written as JSON")] = False,
    ) -> None:
        """Tidy tables of a study (one row per writing, waypoint, 1 kHz tick, metric) with a
        README.md and columns.json describing every column."""
        from teachingbot_cli.analysis.export import export

        wanted = [t.strip() for t in tables.split(",") if t.strip()]
        written = export(runs, out, format=format, tables=wanted,
                         allow_mixed=allow_mixed_protocols, unit=unit)
        if json_out:
            print_json({"out": str(out), "format": format, "tables": written})
            return
        for info in written.values():
            console.print(f"{out / info['file']}: {info['rows']} rows", highlight=False)
