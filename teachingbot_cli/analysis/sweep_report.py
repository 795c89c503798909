"""A sweep's results: the tidy tables, figures, HTML summary and filled-in documents.

Built only from the files a sweep leaves (``variants/<v>/variant.json`` and each replicate's
``analysis/results.json``), so the same studies always give the same files.

``sweep.csv`` — one row per variant × replicate × term × metric, where a term is a method
(``kind = method``: mean and SD over participant × character cells as in Table III; n cells;
the 95 % t-interval of the mean over participants, each participant's mean over its characters
— the unit of the paired tests) or a contrast ``A − B`` (``kind = contrast``: the paired t-test
across participants: mean difference and its SD, 95 % CI, t, df, p, Holm's p over the metric's
comparisons, d_z). The swept keys are columns with each variant's value.

``summary.csv`` — the same terms per variant over its replicates: the mean of the replicates'
means; ``sd`` the mean of their within-study SDs; the CI is the study's own with one replicate,
else the 95 % t-interval over the replicates' means (``sd_between`` their SD); p and Holm's p the
study's own, else their medians; the mean d_z; for contrasts the share of replicates with p < α
(simulated power) and its Clopper–Pearson 95 % interval.
"""

from __future__ import annotations

import base64
import html
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from teachingbot_cli.config import atomic_write_text
from teachingbot_cli.errors import DataError

FORMAT = "teachingbot-sweep/1"
METRICS = (("m1", "%"), ("m2", "%"), ("force", "N"))
QUANTITY = {"m1": "improvement_m1", "m2": "improvement_m2", "force": "force_n"}
METRIC_LABEL = {"m1": "M1 improvement (%)", "m2": "M2 improvement (%)",
                "force": "interaction force (N)"}
FIGURES_DIR = "figures"
ROW_COLUMNS = ("variant", "replicate", "kind", "term", "a", "b", "metric", "unit", "n",
               "n_participants", "mean", "sd", "ci_low", "ci_high", "t", "df", "p", "p_holm",
               "d_z")


def _t_interval(values, confidence: float = 0.95) -> tuple[float, float]:
    from teachingbot_cli.analysis.stats import t_half_width

    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if len(v) < 2:
        return float("nan"), float("nan")
    half = t_half_width(float(np.std(v, ddof=1)), len(v), confidence)
    return float(v.mean()) - half, float(v.mean()) + half


def _f(v: Any) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return float("nan")
    return f


def replicate_rows(doc: dict[str, Any], variant: str, replicate: int) -> list[dict[str, Any]]:
    """The tidy rows of one study's ``results.json``."""
    rows = []
    cells = doc.get("cells") or []
    for r in doc["table3"]:
        m = r["method"]
        for metric, unit in METRICS:
            s = r[metric]
            if not s.get("n"):
                continue
            col = QUANTITY[metric]
            per: dict[str, list[float]] = {}
            for c in cells:
                if c.get("method") == m and c.get(col) is not None:
                    per.setdefault(c["participant"], []).append(float(c[col]))
            means = [float(np.mean(v)) for v in per.values()]
            lo, hi = _t_interval(means)
            rows.append({"variant": variant, "replicate": replicate, "kind": "method", "term": m,
                         "a": m, "b": "", "metric": metric, "unit": unit, "n": s["n"],
                         "n_participants": len(per), "mean": _f(s["mean"]), "sd": _f(s["sd"]),
                         "ci_low": lo, "ci_high": hi, "t": np.nan, "df": np.nan, "p": np.nan,
                         "p_holm": np.nan, "d_z": np.nan})
    for t in doc["tests"]["results"]:
        unit = dict(METRICS).get(t["metric"], "")
        rows.append({"variant": variant, "replicate": replicate, "kind": "contrast",
                     "term": f"{t['a']} − {t['b']}", "a": t["a"], "b": t["b"],
                     "metric": t["metric"], "unit": unit, "n": t["n"],
                     "n_participants": t["n"], "mean": _f(t["mean_diff"]),
                     "sd": _f(t["sd_diff"]), "ci_low": _f(t["ci_low"]),
                     "ci_high": _f(t["ci_high"]), "t": _f(t["t"]), "df": _f(t["df"]),
                     "p": _f(t["p"]), "p_holm": _f(t.get("p_holm")), "d_z": _f(t["d_z"])})
    return rows


def load_rows(sweep, out: Path) -> list[dict[str, Any]]:
    """Every finished study's rows, in the spec's order of variants and replicates."""
    rows = []
    for v in sweep.variants:
        for r in range(sweep.info.replicates):
            path = Path(out) / "variants" / v.name / f"r{r}" / "analysis" / "results.json"
            if not path.is_file():
                continue
            try:
                doc = json.loads(path.read_text(encoding="utf-8"))
            except (OSError, ValueError) as e:
                raise DataError(f"{path}: cannot be read ({e}); delete it to analyse that "
                                "study again") from None
            for row in replicate_rows(doc, v.name, r):
                rows.append({**row, **{f"value:{k}": _plain(v.values.get(k))
                                       for k in sweep.swept_keys}})
    return rows


def _plain(v: Any) -> Any:
    if isinstance(v, list):
        return " ".join(str(x) for x in v)
    return v


def summarise(rows: list[dict[str, Any]], alpha: float) -> list[dict[str, Any]]:
    """Per variant × term × metric over the replicates (see the module docstring)."""
    from teachingbot_cli.analysis.power import binomial_interval

    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["variant"], r["kind"], r["term"], r["metric"]), []).append(r)
    out = []
    for (variant, kind, term, metric), g in groups.items():
        means = [x["mean"] for x in g if math.isfinite(x["mean"])]
        R = len(g)
        first = g[0]
        row = {"variant": variant, "kind": kind, "term": term, "a": first["a"], "b": first["b"],
               "metric": metric, "unit": first["unit"], "replicates": R,
               "n": float(np.median([x["n"] for x in g])),
               "mean": float(np.mean(means)) if means else float("nan"),
               "sd": float(np.nanmean([x["sd"] for x in g])) if any(
                   math.isfinite(x["sd"]) for x in g) else float("nan"),
               "sd_between": float(np.std(means, ddof=1)) if len(means) > 1 else float("nan")}
        if R == 1:
            row["ci_low"], row["ci_high"] = first["ci_low"], first["ci_high"]
        else:
            row["ci_low"], row["ci_high"] = _t_interval(means)
        ps = [x["p"] for x in g if math.isfinite(x["p"])]
        ph = [x["p_holm"] for x in g if math.isfinite(x["p_holm"])]
        dz = [x["d_z"] for x in g if math.isfinite(x["d_z"])]
        row["p"] = float(np.median(ps)) if ps else float("nan")
        row["p_holm"] = float(np.median(ph)) if ph else float("nan")
        row["d_z"] = float(np.mean(dz)) if dz else float("nan")
        if kind == "contrast" and ps:
            k = sum(1 for p in ps if p < alpha)
            lo, hi = binomial_interval(k, len(ps))
            row.update(significant=k, power=k / len(ps), power_ci_low=lo, power_ci_high=hi)
        else:
            row.update(significant=np.nan, power=np.nan, power_ci_low=np.nan,
                       power_ci_high=np.nan)
        for key in first:
            if key.startswith("value:"):
                row[key] = first[key]
        out.append(row)
    return out


# ---------------------------------------------------------------------------------------------
# Figures


def _numeric(values: list[Any]) -> bool:
    return all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)


def metric_figures(sweep, summary: list[dict[str, Any]], out: Path) -> list[str]:
    """Each metric against each swept key, per method (lines join variants that agree on every
    other swept key), and each metric by variant."""
    from teachingbot_cli.analysis.figures import _plt, _style, colour

    plt = _plt()
    _style(plt)
    out.mkdir(parents=True, exist_ok=True)
    names = []
    methods = list(dict.fromkeys(r["term"] for r in summary if r["kind"] == "method"))
    by = {(r["variant"], r["term"], r["metric"]): r for r in summary if r["kind"] == "method"}
    variants = [v for v in sweep.variants if any(k[0] == v.name for k in by)]
    for metric, _unit in METRICS:
        if not any(k[2] == metric for k in by):
            continue
        # by variant
        fig, ax = plt.subplots(figsize=(max(4.5, 0.9 * len(variants) + 2), 3.2))
        present = [m for m in methods if any((v.name, m, metric) in by for v in variants)]
        width = 0.8 / max(len(present), 1)
        for i, m in enumerate(present):
            xs, ys, lo, hi = [], [], [], []
            for j, v in enumerate(variants):
                r = by.get((v.name, m, metric))
                if r is None:
                    continue
                xs.append(j + (i - (len(present) - 1) / 2) * width)
                ys.append(r["mean"])
                lo.append(r["mean"] - r["ci_low"] if math.isfinite(r["ci_low"]) else 0.0)
                hi.append(r["ci_high"] - r["mean"] if math.isfinite(r["ci_high"]) else 0.0)
            ax.errorbar(xs, ys, yerr=[lo, hi], fmt="o", capsize=2.5, color=colour(m, methods),
                        label=m, markersize=4)
        ax.set_xticks(range(len(variants)), [v.name for v in variants], rotation=20,
                      ha="right")
        ax.set_ylabel(METRIC_LABEL[metric])
        ax.axhline(0, color="black", linewidth=0.5)
        ax.legend(frameon=False, fontsize=8)
        ax.set_title(f"{METRIC_LABEL[metric]} by variant (mean, 95 % CI)")
        fig.tight_layout()
        name = f"{metric}_by_variant.png"
        fig.savefig(out / name)
        plt.close(fig)
        names.append(name)
        # against each swept key
        for key in sweep.swept_keys:
            others = [k for k in sweep.swept_keys if k != key]
            groups: dict[tuple, list] = {}
            for v in variants:
                groups.setdefault(tuple(str(v.values[k]) for k in others), []).append(v)
            lines = [g for g in groups.values() if len({str(v.values[key]) for v in g}) > 1]
            if not lines:
                lines = [variants]  # no two variants differ in this key alone: every point
            all_vals = [v.values[key] for v in variants]
            numeric = _numeric(all_vals)
            cats = list(dict.fromkeys(str(x) for x in all_vals))

            def xpos(val: Any, numeric: bool = numeric, cats: list[str] = cats) -> float:
                return float(val) if numeric else float(cats.index(str(val)))

            fig, ax = plt.subplots(figsize=(5.2, 3.4))
            for gi, g in enumerate(lines):
                label_rest = ", ".join(f"{k.split('.')[-1]}={g[0].values[k]}" for k in others
                                       if len(groups) > 1 and len(lines) > 1)
                for m in methods:
                    pts = sorted(((xpos(v.values[key]), by[(v.name, m, metric)]) for v in g
                                  if (v.name, m, metric) in by), key=lambda t: t[0])
                    if not pts:
                        continue
                    xs = [p[0] for p in pts]
                    ys = [p[1]["mean"] for p in pts]
                    err = [[p[1]["mean"] - p[1]["ci_low"] if math.isfinite(p[1]["ci_low"])
                            else 0 for p in pts],
                           [p[1]["ci_high"] - p[1]["mean"] if math.isfinite(p[1]["ci_high"])
                            else 0 for p in pts]]
                    joined = len(lines[0]) > 1 and lines != [variants]
                    ax.errorbar(xs, ys, yerr=err, fmt="o", capsize=2.5,
                                color=colour(m, methods), markersize=4,
                                linestyle=["-", "--", ":", "-."][gi % 4] if joined else "none",
                                label=m + (f" ({label_rest})" if label_rest else ""))
            if numeric:
                pos = [float(x) for x in all_vals]
                if min(pos) > 0 and max(pos) / min(pos) >= 100:
                    ax.set_xscale("log")
            else:
                ax.set_xticks(range(len(cats)), [_tick(c) for c in cats], rotation=15,
                              ha="right")
            ax.set_xlabel(key)
            ax.set_ylabel(METRIC_LABEL[metric])
            ax.axhline(0, color="black", linewidth=0.5)
            ax.legend(frameon=False, fontsize=7)
            fig.tight_layout()
            name = f"{metric}_vs_{re.sub(r'[^A-Za-z0-9_.-]+', '_', key)}.png"
            fig.savefig(out / name)
            plt.close(fig)
            names.append(name)
    return names


def _tick(text: str, limit: int = 24) -> str:
    """A category label, short: characters as glyphs where the figures' fonts draw them."""
    from teachingbot_cli.analysis.figures import char_label

    text = char_label(text.replace("'", "").replace("[", "").replace("]", "").replace(",", ""))
    return text if len(text) <= limit else text[: limit - 1] + "…"


# ---------------------------------------------------------------------------------------------
# Report


def render_html(sweep, summary: list[dict[str, Any]], figures: list[str], fig_dir: Path,
                done: list[str]) -> str:
    from teachingbot_cli.analysis.report import _CSS, _fmt, _p, _table

    e = html.escape
    info = sweep.info
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>sweep {e(info.name)}"
             f"</title><style>{_CSS}</style></head><body>",
             f"<h1>Sweep {e(info.name)}</h1>",
             f"<p>{e(info.description)}</p>" if info.description else "",
             f"<p>protocol {e(sweep.protocol_file.name)}; participants "
             f"{e(sweep.participants_dir.name)}/; {info.replicates} replicate(s), seed "
             f"{info.seed}; α = {info.alpha}. {len(done)} of {len(sweep.variants)} variant(s) "
             "analysed.</p>",
             "<div class='banner'>Simulated participants: a consistency check of the simulator "
             "under its hypotheses, not evidence about people.</div>",
             "<h2>Variants</h2>"]
    vrows = [[e(v.name), e("; ".join(f"{k} = {json.dumps(x, ensure_ascii=False)}"
                                     for k, x in v.swept.items()) or "(base)")]
             for v in sweep.variants]
    parts.append(_table(["variant", "overrides"], vrows, left=2))
    by = {(r["variant"], r["kind"], r["term"], r["metric"]): r for r in summary}
    methods = list(dict.fromkeys(r["term"] for r in summary if r["kind"] == "method"))
    for metric, _unit in METRICS:
        rows = []
        for v in sweep.variants:
            cells = []
            for m in methods:
                r = by.get((v.name, "method", m, metric))
                cells.append("—" if r is None else
                             f"{r['mean']:.1f} ± {r['sd']:.1f} [{_fmt(r['ci_low'], 1)}, "
                             f"{_fmt(r['ci_high'], 1)}]")
            if any(c != "—" for c in cells):
                rows.append([e(v.name), *cells])
        if rows:
            parts.append(f"<h2>{e(METRIC_LABEL[metric])}: mean ± SD [95 % CI]</h2>")
            parts.append(_table(["variant", *map(e, methods)], rows))
    crow = []
    for r in summary:
        if r["kind"] != "contrast":
            continue
        crow.append([e(r["variant"]), e(r["metric"]), e(r["term"]), str(int(r["n"])),
                     f"{r['mean']:+.2f} [{_fmt(r['ci_low'])}, {_fmt(r['ci_high'])}]",
                     _p(r["p"]), _p(r["p_holm"]), _fmt(r["d_z"]),
                     "—" if not math.isfinite(r["power"]) or r["replicates"] < 2 else
                     f"{r['power']:.2f} [{r['power_ci_low']:.2f}, {r['power_ci_high']:.2f}]"])
    if crow:
        parts.append("<h2>Paired t-tests across participants (A − B)</h2>")
        parts.append(_table(["variant", "metric", "A − B", "n", "mean diff [95 % CI]", "p",
                             "p Holm", "d_z", "share p < α [Clopper–Pearson]"], crow, left=3))
    if figures:
        parts.append("<h2>Figures</h2>")
        for name in figures:
            data = base64.b64encode((fig_dir / name).read_bytes()).decode("ascii")
            parts.append(f"<figure><img alt='{e(name)}' src='data:image/png;base64,{data}'>"
                         f"<figcaption>{e(name)}</figcaption></figure>")
    parts.append("</body></html>\n")
    return "\n".join(p for p in parts if p)


def _csv(rows: list[dict[str, Any]], path: Path, columns: list[str]) -> None:
    import pandas as pd

    pd.DataFrame(rows, columns=columns).to_csv(path, index=False, float_format="%.10g")


def write_sweep_outputs(sweep, out: str | Path, blocks: dict[str, str] | None = None
                        ) -> dict[str, Any]:
    """Write sweep.csv, summary.csv, figures/, report.html, sweep.json (and the spec's document
    if it names one); returns sweep.json's content."""
    out = Path(out)
    rows = load_rows(sweep, out)
    value_cols = [f"value:{k}" for k in sweep.swept_keys]
    summary = summarise(rows, sweep.info.alpha)
    done = list(dict.fromkeys(r["variant"] for r in rows))
    _csv(rows, out / "sweep.csv", ["variant", "replicate", *value_cols, *ROW_COLUMNS[2:]])
    _csv(summary, out / "summary.csv",
         ["variant", *value_cols, "kind", "term", "a", "b", "metric", "unit", "replicates", "n",
          "mean", "sd", "sd_between", "ci_low", "ci_high", "p", "p_holm", "d_z", "significant",
          "power", "power_ci_low", "power_ci_high"])
    fig_dir = out / FIGURES_DIR
    figures = metric_figures(sweep, summary, fig_dir) if summary else []
    atomic_write_text(out / "report.html", render_html(sweep, summary, figures, fig_dir, done))
    doc = {"format": FORMAT, "name": sweep.info.name, "replicates": sweep.info.replicates,
           "seed": sweep.info.seed, "alpha": sweep.info.alpha,
           "swept_keys": sweep.swept_keys,
           "variants": [{"name": v.name, "overrides": v.overrides, "values": v.values,
                         "analysed": v.name in done} for v in sweep.variants],
           "summary": [_json_row(r) for r in summary],
           "files": ["sweep.csv", "summary.csv", "report.html", "sweep.json",
                     *(f"{FIGURES_DIR}/{f}" for f in figures)]}
    if sweep.info.document:
        template = (sweep.path.parent / sweep.info.document)
        try:
            text = template.read_text(encoding="utf-8")
        except OSError as e:
            raise DataError(f"{sweep.path} [sweep]: document = {sweep.info.document!r}: cannot "
                            f"be read ({e.strerror})") from None
        name = template.name.removesuffix(".in")
        atomic_write_text(out / name, render_document(text, sweep, summary, blocks or {},
                                                      where=str(template)))
        doc["files"].append(name)
        doc["document"] = name
    atomic_write_text(out / "sweep.json", json.dumps(doc, ensure_ascii=False, indent=1,
                                                     allow_nan=False) + "\n")
    return doc


def _json_row(r: dict[str, Any]) -> dict[str, Any]:
    out = {}
    for k, v in r.items():
        if isinstance(v, float | np.floating):
            out[k] = float(v) if math.isfinite(v) else None
        elif isinstance(v, np.integer):
            out[k] = int(v)
        else:
            out[k] = v
    return out


# ---------------------------------------------------------------------------------------------
# Documents: Markdown with the sweep's numbers filled in

_TAG = re.compile(r"\{\{\s*(.+?)\s*\}\}")


def render_document(text: str, sweep, summary: list[dict[str, Any]], blocks: dict[str, str],
                    where: str = "template") -> str:
    """Fill a Markdown template's tags from the summary:

    - ``{{ value VARIANT TERM METRIC FIELD [FORMAT] }}`` — one number; TERM is a method or
      ``A-B`` (a contrast, either way round: B-A flips the signs), FIELD a summary column (mean, sd, ci_low, p, d_z, …), FORMAT a
      Python format (default ``.1f``; ``p`` prints ``< 0.001`` or three decimals);
    - ``{{ pm VARIANT METHOD METRIC }}`` — ``mean ± SD`` (one decimal; two for the force);
    - ``{{ table3 VARIANT }}`` — the methods' rows (M1, M2, force: mean ± SD, cells);
    - ``{{ tests VARIANT }}`` — the paired tests' rows (metric, A − B, mean diff, p, d_z);
    - ``{{ compare VARIANT... }}`` — M1 / M2 of every method for each variant named (rows);
    - ``{{ paper METHOD METRIC }}`` — the paper's Table III value (``analysis.paper``);
    - ``{{ block NAME }}`` — text the caller computed (e.g. a model's steady state).

    An unknown variant, term or field is a one-line error naming the template and the tag.
    """
    by = {(r["variant"], r["term"].replace(" − ", "-"), r["metric"]): r for r in summary}
    methods = list(dict.fromkeys(r["term"] for r in summary if r["kind"] == "method"))

    def row(variant: str, term: str, metric: str, ph: str) -> dict[str, Any]:
        r = by.get((variant, term, metric))
        if r is None and "-" in term:  # a contrast named the other way round: B − A
            a, _, b = term.partition("-")
            other = by.get((variant, f"{b}-{a}", metric))
            if other is not None:
                r = {**other, "term": f"{a} − {b}", "a": a, "b": b,
                     "mean": -other["mean"], "d_z": -other["d_z"],
                     "ci_low": -other["ci_high"], "ci_high": -other["ci_low"]}
                if "t" in other:
                    r["t"] = -other["t"]
        if r is None:
            known = sorted({k[0] for k in by})
            raise DataError(f"{where}: {{{{ {ph} }}}}: no result for variant {variant!r}, "
                            f"term {term!r}, metric {metric!r} (analysed variants: "
                            f"{', '.join(known) or 'none'})")
        return r

    def num(v: Any, fmt: str) -> str:
        if v is None or (isinstance(v, float) and not math.isfinite(v)):
            return "—"
        if fmt == "p":
            return "< 0.001" if v < 0.001 else f"{v:.3f}"
        if fmt == "int":
            return str(int(round(v)))
        return format(v, fmt)

    def pm(r: dict[str, Any]) -> str:
        d = 2 if r["metric"] == "force" else 1
        return f"{r['mean']:.{d}f} ± {r['sd']:.{d}f}"

    def sub(match: re.Match) -> str:
        ph = match.group(1)
        tok = ph.split()
        kind, args = tok[0], tok[1:]
        if kind == "value" and len(args) in (4, 5):
            r = row(args[0], args[1], args[2], ph)
            if args[3] not in r:
                raise DataError(f"{where}: {{{{ {ph} }}}}: no field {args[3]!r} (fields: "
                                f"{', '.join(k for k in r if not k.startswith('value:'))})")
            fmt = args[4] if len(args) == 5 else ("p" if args[3].startswith("p") else ".1f")
            return num(r[args[3]], fmt)
        if kind == "pm" and len(args) == 3:
            return pm(row(args[0], args[1], args[2], ph))
        if kind == "table3" and len(args) == 1:
            lines = []
            for m in methods:
                cells = [by.get((args[0], m, met)) for met in ("m1", "m2", "force")]
                if cells[0] is None:
                    continue
                lines.append(f"| {m} | {pm(cells[0])} | {pm(cells[1]) if cells[1] else '—'} | "
                             f"{pm(cells[2]) if cells[2] else '—'} | {int(cells[0]['n'])} |")
            if not lines:
                row(args[0], methods[0] if methods else "?", "m1", ph)
            return "\n".join(lines)
        if kind == "tests" and len(args) == 1:
            lines = [f"| {r['metric'].upper() if r['metric'] != 'force' else 'force'} | "
                     f"{r['term']} | {r['mean']:+.{2 if r['metric'] == 'force' else 1}f} | "
                     f"{num(r['p'], 'p')} | {num(r['d_z'], '.2f')} |"
                     for r in summary if r["variant"] == args[0] and r["kind"] == "contrast"]
            if not lines:
                row(args[0], "?", "m1", ph)
            return "\n".join(lines)
        if kind == "compare" and args:
            lines = []
            for variant in args:
                cells = []
                for m in methods:
                    a, b = by.get((variant, m, "m1")), by.get((variant, m, "m2"))
                    cells.append("—" if a is None else f"{a['mean']:.1f} / {b['mean']:.1f}")
                if all(c == "—" for c in cells):
                    row(variant, methods[0] if methods else "?", "m1", ph)
                lines.append(f"| {variant} | " + " | ".join(cells) + " |")
            return "\n".join(lines)
        if kind == "paper" and len(args) == 2:
            from teachingbot_cli.analysis.paper import TABLE3

            ref = (TABLE3.get(args[0]) or {}).get(args[1])
            if ref is None:
                raise DataError(f"{where}: {{{{ {ph} }}}}: the paper has no {args[1]} for "
                                f"{args[0]} (methods: {', '.join(TABLE3)})")
            return f"{ref[0]:.2f} ± {ref[1]:.2f}"
        if kind == "block" and len(args) == 1:
            if args[0] not in blocks:
                raise DataError(f"{where}: {{{{ {ph} }}}}: no block {args[0]!r} (blocks: "
                                f"{', '.join(sorted(blocks)) or 'none'})")
            return blocks[args[0]]
        raise DataError(f"{where}: {{{{ {ph} }}}}: unknown tag (value, pm, table3, "
                        "tests, compare, paper, block)")

    return _TAG.sub(sub, text)
