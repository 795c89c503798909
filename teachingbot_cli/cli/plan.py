"""``tb plan power``: participants needed for a protocol's paired comparisons, and the power a
sweep's replicates show (``teachingbot_cli.analysis.power``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from teachingbot_cli.cli.console import console, err_console, number, print_json


def _protocol_comparisons(protocol: str):
    from teachingbot_cli.analysis.power import protocol_comparisons
    from teachingbot_cli.study.methods import get_method
    from teachingbot_cli.study.protocol import load_protocol

    proto = load_protocol(protocol)
    methods = list(proto.study.methods)
    guided = [m for m in methods if get_method(m).guided]
    return proto, protocol_comparisons(methods, guided)


def register(root: typer.Typer) -> None:
    app = typer.Typer(help="Plan a study: participants needed for its paired comparisons.",
                      no_args_is_help=True)
    root.add_typer(app, name="plan")

    @app.command("power")
    def power_cmd(
        effect: Annotated[list[str] | None, typer.Option(
            help="expected d_z: 0.5, m1=0.5 (every comparison of M1) or "
                 "m1:TeachingBot-FC=0.5 (repeatable)")] = None,
        pilot: Annotated[Path | None, typer.Option(
            help="a pilot study's results.json (or its `tb analyze --out` folder): "
                 "its observed d_z")] = None,
        sweep: Annotated[Path | None, typer.Option(
            help="a `tb sweep` output folder: power as the share of replicates with p < α")] = None,
        protocol: Annotated[str, typer.Option(
            help="protocol whose comparisons (and Holm families) are planned")] = "paper",
        alpha: Annotated[float, typer.Option(help="significance level of each test")] = 0.05,
        power: Annotated[list[float] | None, typer.Option(
            help="target power (repeatable; default 0.8 and 0.9)")] = None,
        holm: Annotated[bool, typer.Option(
            help="Holm over each metric's comparisons (planned at α/m: a lower bound)")] = False,
        alternative: Annotated[str, typer.Option(
            help="two-sided, larger or smaller")] = "two-sided",
        json_out: Annotated[bool, typer.Option("--json", help="print JSON")] = False,
    ) -> None:
        """Participants needed for 80 % and 90 % power (statsmodels' TTestPower, the paired
        t-test on per-participant differences); simulated power from a sweep."""
        from teachingbot_cli.analysis import power as pw
        from teachingbot_cli.errors import TBError

        if not effect and pilot is None and sweep is None:
            raise TBError("nothing to plan from: give --effect D_Z, --pilot results.json or "
                          "--sweep DIR")
        powers = list(power or [0.8, 0.9])
        doc: dict = {"alpha": alpha, "alternative": alternative,
                     "correction": "holm" if holm else "none",
                     "method": "statsmodels TTestPower (paired t-test = one-sample t-test of the "
                               "differences); n rounded up to the first whole n reaching the "
                               "target; Holm planned at alpha/m (lower bound on its power)"}
        rows = []
        if effect or pilot is not None:
            proto, known = _protocol_comparisons(protocol)
            comparisons = []
            family = None
            if pilot is not None:
                from_pilot, summary = pw.pilot_comparisons(pilot)
                comparisons += from_pilot
                doc["pilot"] = {"file": str(pilot), "protocol": summary.get("name"),
                                "digest": summary.get("digest")}
            if effect:
                given = pw.parse_effects(effect, known)
                if any(c.metric == "d" for c in given):
                    m1 = sum(1 for c in known if c.metric == "m1")
                    family = {"d": m1}  # a bare d_z: Holm over the protocol's M1 comparisons
                comparisons = [c for c in comparisons if not any(
                    (g.metric, g.a, g.b) == (c.metric, c.a, c.b) for g in given)] + given
            if pilot is None:
                family = {**pw.family_sizes(known), **(family or {})}
            doc["protocol"] = proto.protocol.name
            rows = pw.plan(comparisons, alpha=alpha, powers=powers, holm=holm,
                           alternative=alternative, family=family)
            doc["plan"] = [r.to_json() for r in rows]
        sim = []
        if sweep is not None:
            from teachingbot_cli.study.sweep import read_tests

            sim = pw.simulated_power(read_tests(sweep), alpha=alpha, holm=holm)
            doc["simulated"] = {"sweep": str(sweep), "interval": "Clopper-Pearson 95 %",
                                "results": [s.to_json() for s in sim]}
        if json_out:
            print_json(doc)
            return
        _print(rows, sim, alpha, holm, powers)

    def _print(rows, sim, alpha, holm, powers) -> None:
        from rich.table import Table

        if rows:
            t = Table(title=f"Participants needed (paired t-test, α = {alpha}"
                            + (", Holm: planned at α/m" if holm else "") + ")")
            for col in ("metric", "A − B", "d_z", "pilot n", "d_z 95 % CI", "m",
                        *(f"n for {p:.0%}" for p in powers), "note"):
                t.add_column(col, justify="left" if col in ("metric", "A − B", "note")
                             else "right")
            by_cmp: dict = {}
            for r in rows:
                by_cmp.setdefault((r.metric, r.a, r.b), []).append(r)
            for (metric, a, b), rs in by_cmp.items():
                r0 = rs[0]
                ci = ("—" if r0.d_z_ci_low is None else
                      f"[{r0.d_z_ci_low:.2f}, {r0.d_z_ci_high:.2f}]")
                cells = []
                for r in rs:
                    if r.n is None:
                        cells.append("—")
                    else:
                        low = f" ({r.n_at_ci_low} at CI bound)" if r.n_at_ci_low else ""
                        cells.append(f"{r.n} ({r.achieved_power:.3f}){low}")
                t.add_row(metric, f"{a} − {b}", number(r0.d_z), str(r0.pilot_n or "—"), ci,
                          str(r0.family), *cells, next((r.note for r in rs if r.note), ""))
            console.print(t)
        if sim:
            t = Table(title=f"Simulated power: share of replicates with "
                            f"{'Holm p' if holm else 'p'} < {alpha} (Clopper–Pearson 95 %)")
            for col in ("variant", "metric", "A − B", "n", "replicates", "p < α", "power",
                        "95 % CI", "mean d_z"):
                t.add_column(col, justify="left" if col in ("variant", "metric", "A − B")
                             else "right")
            for s in sim:
                t.add_row(s.variant, s.metric, f"{s.a} − {s.b}", str(s.n_participants or "—"),
                          str(s.replicates), str(s.significant), number(s.power),
                          "—" if s.ci_low is None else f"[{s.ci_low:.2f}, {s.ci_high:.2f}]",
                          number(s.mean_d_z))
            console.print(t)
            if any(s.replicates < 20 for s in sim):
                err_console.print("note: fewer than 20 replicates give wide intervals; raise "
                                  "`replicates` in the sweep spec", highlight=False)
