"""``tb sweep``: one study per variant of a protocol and population, replicated and analysed
(``teachingbot_cli.study.sweep``, ``teachingbot_cli.analysis.sweep_report``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from teachingbot_cli.cli.console import console, err_console, print_json, progress_bars


class _SweepProgress:
    """Rich bars across the whole sweep: writings, and finished sessions per variant."""

    def __init__(self, progress) -> None:
        self.p = progress
        self.writings = None
        self.variants: dict[str, Any] = {}
        self.errors: list[str] = []

    def __call__(self, e: dict[str, Any]) -> None:
        kind = e.get("kind")
        if kind == "sweep":
            self.writings = self.p.add_task("writings to run", total=e["writings_to_run"] or 1,
                                            completed=0)
            for name, total in e["per_variant"].items():
                self.variants[name] = self.p.add_task(f"{name} (sessions)", total=total,
                                                      completed=e["per_variant_done"][name])
        elif kind == "start" and self.writings is not None:
            self.p.advance(self.writings, e.get("done", 0))
        elif kind == "writing" and self.writings is not None:
            self.p.advance(self.writings)
        elif kind == "session_done" and e["variant"] in self.variants:
            self.p.advance(self.variants[e["variant"]])
        elif kind == "study_done" and e["variant"] in self.variants:
            t = self.variants[e["variant"]]
            self.p.update(t, description=f"{e['variant']} (r{e['replicate']} analysed)")
        elif kind == "error":
            self.errors.append(f"{e.get('participant', '?')}: {e['message']}")


STEADY_K = (200.0, 375.0, 600.0, 1200.0)
STEADY_D_MM = (3.0, 6.0)


def _steady_block() -> str:
    """Rows of a Markdown table: the share of D learned per writing at steady state
    (``learner.steady``) for each level of the default population, D = 3 and 6 mm, and the
    stiffnesses in STEADY_K."""
    from teachingbot_cli.learner.config import default_population, params_for
    from teachingbot_cli.learner.steady import steady_state

    lines = []
    for level in (0, 1, 2):
        params = params_for(level, default_population())
        for i, d in enumerate(STEADY_D_MM):
            name = f"{level} ({params.hand.stiffness_n_m:.0f} N/m)" if i == 0 else str(level)
            cells = [f"{steady_state(d / 1000, k, params).learning:.2f}" for k in STEADY_K]
            lines.append(f"| {name} | {d:.0f} mm | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _steady_gain(passive_share: float | None) -> str:
    """The most a stiffness in [200, 800] N/m teaches per writing relative to K_max = 1200 N/m,
    over disagreements of 1-15 mm and the three levels (``learner.steady``)."""
    import numpy as np

    from teachingbot_cli.learner.config import default_population, params_for
    from teachingbot_cli.learner.steady import steady_state

    over = None if passive_share is None else {"learning": {"passive_share": passive_share}}
    best = 0.0
    for level in (0, 1, 2):
        p = params_for(level, default_population(), over)
        for d in np.arange(1.0, 15.5, 0.5) * 1e-3:
            top = steady_state(d, 1200.0, p).learning
            best = max(best, *(steady_state(d, k, p).learning / top
                               for k in (200.0, 300.0, 400.0, 600.0, 800.0)))
    return f"{best:.2f}"


def register(root: typer.Typer) -> None:
    @root.command("sweep")
    def sweep_cmd(
        spec: Annotated[Path, typer.Argument(help="sweep spec (TOML): [sweep], [base], [grid], "
                                                  "[[variant]]")],
        out: Annotated[Path, typer.Option(help="output folder (resumed if it holds this sweep)")],
        jobs: Annotated[int, typer.Option(min=1, help="sessions run in parallel processes")] = 1,
        scheduler: Annotated[str | None, typer.Option(
            help="run on Dask: tcp://HOST:8786 (a running cluster) or local[:N] (N worker "
                 "processes started here); default: local processes (--jobs)")] = None,
        dry_run: Annotated[bool, typer.Option(
            "--dry-run", help="validate the spec and list the variants; run nothing")] = False,
        write_doc: Annotated[Path | None, typer.Option(
            help="also copy the filled-in document (the spec's [sweep] document) here")] = None,
        json_out: Annotated[bool, typer.Option("--json", help="print sweep.json")] = False,
    ) -> None:
        """Run every variant's study (resuming what exists), analyse each, and write sweep.csv,
        summary.csv, figures, report.html and sweep.json to OUT."""
        import time

        from teachingbot_cli.errors import TBError
        from teachingbot_cli.simulation import FACTORY, check_participant
        from teachingbot_cli.study.executors import check_scheduler
        from teachingbot_cli.study.sweep import load_sweep, run_sweep

        scheduler = check_scheduler(scheduler)
        sweep = load_sweep(spec)
        if write_doc is not None and not sweep.info.document:
            raise TBError(f"--write-doc: {spec} names no document ([sweep] document = "
                          "\"TEMPLATE.md.in\")")
        if dry_run:
            from teachingbot_cli.study.sweep import validate_sweep

            validate_sweep(sweep, check_participant, FACTORY)
            rows = [{"variant": v.name, "overrides": v.swept, "values": v.values}
                    for v in sweep.variants]
            if json_out:
                print_json({"name": sweep.info.name, "replicates": sweep.info.replicates,
                            "variants": rows})
                return
            for r in rows:
                console.print(f"{r['variant']}: " + ("; ".join(
                    f"{k} = {x!r}" for k, x in r["overrides"].items()) or "(base)"),
                    highlight=False)
            return
        blocks = {}
        if sweep.info.document:
            blocks["steady"] = _steady_block()
            blocks["steady_gain"] = _steady_gain(None)
            blocks["steady_gain_passive_0.1"] = _steady_gain(0.1)
        t0 = time.monotonic()
        with progress_bars(34) as progress:
            view = _SweepProgress(progress)
            doc = run_sweep(sweep, out, factory=FACTORY, check=check_participant, jobs=jobs,
                            scheduler=scheduler, progress=view, blocks=blocks)
        wall = time.monotonic() - t0
        if write_doc is not None:
            import shutil

            shutil.copyfile(out / doc["document"], write_doc)
        if json_out:
            print_json(doc)
            return
        console.print(f"sweep {sweep.info.name}: {len(sweep.variants)} variant(s) × "
                      f"{sweep.info.replicates} replicate(s) in {wall:.1f} s; report: "
                      f"{out / 'report.html'}", highlight=False)
        for line in view.errors:
            err_console.print(line, highlight=False)
