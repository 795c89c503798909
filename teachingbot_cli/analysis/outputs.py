"""Writing an analysis to a folder: ``results.json``, tidy CSVs, PNG figures, ``report.html``."""

from __future__ import annotations

import json
from pathlib import Path

from teachingbot_cli.errors import naming_path

FIGURES_DIR = "figures"


def table3_rows(results) -> list[dict]:
    """Table III long: one row per method × metric."""
    rows = []
    for r in results.table3:
        for metric in ("m1", "m2", "force"):
            s = r[metric]
            ref = ((r.get("paper") or {}).get(metric)) or {}
            rows.append({"method": r["method"], "metric": metric, "unit": s["unit"],
                         "mean": s["mean"], "sd": s["sd"], "n": s["n"],
                         "sd_over_characters": s["sd_over_characters"],
                         "n_characters": s["n_characters"],
                         "paper_mean": ref.get("mean"), "paper_sd": ref.get("sd")})
    return rows


def write_outputs(results, out: str | Path, *, participant: str | None = None,
                  char: str | None = None, figures: bool = True) -> list[str]:
    """Write everything to ``out``; returns the written files relative to it."""
    import pandas as pd

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    if figures:
        from teachingbot_cli.analysis.figures import save_figures

        names = save_figures(results, out / FIGURES_DIR, participant, char)
        files += [f"{FIGURES_DIR}/{n}" for n in names]
    tables = {
        "cells.csv": results.cells,
        "writings.csv": results.writings,
        "table3.csv": pd.DataFrame(table3_rows(results)),
        "tests.csv": pd.DataFrame([t.to_json() | {"participants": " ".join(t.participants)}
                                   for t in results.tests]),
        "by_stroke_count.csv": results.by_stroke_count,
        "by_level.csv": results.by_level,
        "flags.csv": pd.DataFrame([f.to_json() for f in results.flags],
                                  columns=["kind", "participant", "char", "key", "file",
                                           "message"]),
    }
    for name, df in tables.items():
        with naming_path(out / name):
            df.to_csv(out / name, index=False)
        files.append(name)
    results.files = files + ["results.json", "report.html"]
    with naming_path(out / "results.json"):
        (out / "results.json").write_text(json.dumps(results.to_json(), ensure_ascii=False,
                                                     indent=1, allow_nan=False) + "\n",
                                          encoding="utf-8")
    from teachingbot_cli.analysis.report import render

    with naming_path(out / "report.html"):
        (out / "report.html").write_text(render(results, out / FIGURES_DIR), encoding="utf-8")
    return results.files
