"""Figures in the style of the paper's (matplotlib, Agg backend, PNG).

- ``table3.png`` — improvement in M1 and M2 and force per method (bars: mean ± SD over cells),
  with the paper's Table III values as markers.
- ``strokes_m1.png``, ``strokes_m2.png``, ``strokes_force.png`` — the paper's "statistical
  results of similarity" figure: grouped bars per stroke-count group C_s1..C_s5, one bar per
  method, error bars ± SD.
- ``levels.png`` — improvement per experience level (paper: "participants with varying
  levels of prior writing experience"), M1 and M2.
- ``adaptation_<participant>_<char>.png`` — the paper's "training waypoints changes": (a) the
  reference with its initial stiffness and the mean pre-test writing; then teaching iterations
  (1, 3, 6, 9 where they exist): reference, via-points, learned style mean, GMR-GP posterior
  mean, the training waypoints the robot guided along, and what the learner wrote.
- ``writings_<participant>.png`` — the paper's "writing performance based on M1 / M2": the
  participant's characters of one stroke count, one per method; pre-test (red) and evaluation
  (black) writings aligned as M1 aligns them (centres) and as M2 does (stroke starts).

Coordinates are workspace millimetres, y up the page. Characters are written as themselves
(口), in glyphs made from the character data's own stroke outlines (:mod:`.glyphs`), so a
machine without a CJK font draws them too; only without the character data is an installed CJK
font used, and without either a character is written as ``U+53E3``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from teachingbot_cli.analysis import paper
from teachingbot_cli.characters.glyphs import glyph_family
from teachingbot_cli.characters.glyphs import installed_cjk_font as _cjk_font

METHOD_COLOURS = {"TeachingBot": "#c0392b", "FC": "#2e86c1", "RGW": "#27ae60",
                  "VIC": "#8e44ad"}
_FALLBACK = ("#7f8c8d", "#d35400", "#16a085", "#2c3e50")
ADAPTATION_ITERATIONS = (1, 3, 6, 9)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def colour(method: str, methods: Sequence[str]) -> str:
    if method in METHOD_COLOURS:
        return METHOD_COLOURS[method]
    others = [m for m in methods if m not in METHOD_COLOURS]
    return _FALLBACK[others.index(method) % len(_FALLBACK)] if method in others else "#555555"


_DRAWABLE: set[str] = set()  # characters the text fonts set up by _style can draw


def char_label(char: str) -> str:
    """The character as figure text: itself when the figures' fonts can draw it (see
    :func:`_style`), else ``U+XXXX``."""
    if all(c in _DRAWABLE or ord(c) < 0x2E80 for c in char) or _cjk_font():
        return char
    return " ".join(f"U+{ord(c):04X}" for c in char)


def char_slug(char: str) -> str:
    """An ASCII file-name part for a character (as the recorder names files)."""
    return "".join(c if c.isascii() and c.isalnum() else f"u{ord(c):04x}" for c in char)


def _style(plt, chars: str = "") -> None:
    """The figures' look; text in DejaVu Sans, with the characters ``chars`` drawn from the
    character data's outlines (or an installed CJK font when the data is not at hand)."""
    plt.rcParams.update({"font.size": 9, "axes.spines.top": False, "axes.spines.right": False,
                         "savefig.dpi": 130, "figure.dpi": 100, "font.family": ["sans-serif"]})
    family = glyph_family(chars) if chars else None
    if family is not None:
        plt.rcParams["font.family"] = ["DejaVu Sans", family]
        _DRAWABLE.update(chars)
        return
    font = _cjk_font()
    if font:
        plt.rcParams["font.family"] = ["DejaVu Sans", font]


# ---------------------------------------------------------------------------------------------
# Bars


def _grouped_bars(ax, groups: list, methods: list[str], values: dict, label_of) -> None:
    """``values[(method, group)] = (mean, sd, n)``; one cluster per group, one bar per method."""
    present = [m for m in methods if any((m, g) in values for g in groups)]
    width = 0.8 / max(len(present), 1)
    x = np.arange(len(groups))
    for i, m in enumerate(present):
        means = [values.get((m, g), (np.nan, np.nan, 0))[0] for g in groups]
        sds = [values.get((m, g), (np.nan, np.nan, 0))[1] for g in groups]
        ax.bar(x + (i - (len(present) - 1) / 2) * width, means, width * 0.92,
               yerr=np.nan_to_num(sds), capsize=2.5, color=colour(m, methods), label=m,
               error_kw={"elinewidth": 0.8})
    ax.set_xticks(x, [label_of(g) for g in groups])
    ax.axhline(0, color="black", linewidth=0.6)


def _values(df, by: str, metric: str) -> dict:
    sub = df[df["metric"] == metric]
    return {(r["method"], r[by]): (r["mean"], r["sd"], r["n"]) for _, r in sub.iterrows()}


def stroke_bars(results, metric: str):
    """Grouped bars of one metric (m1, m2, force) per stroke-count group."""
    plt = _plt()
    _style(plt)
    df = results.by_stroke_count
    groups = sorted(int(g) for g in df["strokes"].dropna().unique())
    fig, ax = plt.subplots(figsize=(5.2, 3.2))
    _grouped_bars(ax, groups, results.methods, _values(df, "strokes", metric),
                  lambda g: f"$C_{{s{g}}}$")
    ax.set_xlabel("characters by stroke count")
    ax.set_ylabel(_metric_label(metric))
    ax.set_title(f"{_metric_title(metric)} per stroke-count group", fontsize=9)
    ax.legend(frameon=False, fontsize=8)
    _footnote(fig, results)
    fig.tight_layout()
    return fig


def level_bars(results):
    """Improvement in M1 and M2 per experience level, grouped by level."""
    plt = _plt()
    _style(plt)
    df = results.by_level
    groups = sorted(df["level"].dropna().unique(), key=str)
    fig, axes = plt.subplots(1, 2, figsize=(8.0, 3.2))
    for ax, metric, tag in zip(axes, ("m1", "m2"), "ab", strict=True):
        _grouped_bars(ax, groups, results.methods, _values(df, "level", metric),
                      lambda g: f"level #{g}")
        ax.set_ylabel(_metric_label(metric))
        ax.set_title(f"({tag}) {_metric_title(metric)} by prior experience", fontsize=9)
    axes[0].legend(frameon=False, fontsize=8)
    _footnote(fig, results)
    fig.tight_layout()
    return fig


def table3_bars(results):
    """Table III as bars (mean ± SD over cells) with the paper's values as diamonds."""
    plt = _plt()
    _style(plt)
    fig, axes = plt.subplots(1, 3, figsize=(9.0, 3.0))
    for ax, (metric, tag) in zip(axes, (("m1", "a"), ("m2", "b"), ("force", "c")), strict=True):
        rows = [r for r in results.table3 if r[metric]["n"] > 0]
        x = np.arange(len(rows))
        labelled = False
        for i, r in enumerate(rows):
            s = r[metric]
            ax.bar(i, s["mean"], 0.6, yerr=s["sd"] or 0, capsize=3,
                   color=colour(r["method"], results.methods))
            ref = (r.get("paper") or {}).get(metric)
            if ref:
                ax.errorbar(i + 0.18, ref["mean"], yerr=ref["sd"], fmt="D", color="black",
                            markersize=4, capsize=2, elinewidth=0.8,
                            label=None if labelled else "paper")
                labelled = True
        ax.set_xticks(x, [r["method"] for r in rows])
        ax.axhline(0, color="black", linewidth=0.6)
        ax.set_title(f"({tag}) {_metric_title(metric)}", fontsize=9)
        ax.set_ylabel(_metric_label(metric))
        if ax.get_legend_handles_labels()[0]:
            ax.legend(frameon=False, fontsize=7)
    _footnote(fig, results)
    fig.tight_layout()
    return fig


def _metric_title(metric: str) -> str:
    return {"m1": "improvement, M1 (global structure)", "m2": "improvement, M2 (stroke-wise)",
            "force": "interaction force per waypoint"}[metric]


def _metric_label(metric: str) -> str:
    return "force (N)" if metric == "force" else "improvement (%)"


def _footnote(fig, results) -> None:
    if results.label == paper.SIMULATED:
        fig.text(0.01, 0.005, "simulated participants: a consistency check of the simulator, "
                 "not evidence about people", fontsize=6, color="#666666", va="bottom")


# ---------------------------------------------------------------------------------------------
# Waypoints


def _mm(a) -> np.ndarray:
    return 1000.0 * np.asarray(a, dtype=float)


def _mean_writing(writings) -> list[np.ndarray] | None:
    """Point-wise mean of writings sampled on the same per-stroke grid (metres)."""
    sets = [w.waypoints["written"] for w in writings if "written" in w.waypoints
            and w.waypoints["written"].complete]
    if not sets or len({s.counts for s in sets}) != 1:
        return None
    return [np.mean([s.strokes[k] for s in sets], axis=0) for k in range(len(sets[0].strokes))]


def _plot_strokes(ax, strokes, **kw) -> None:
    first = True
    for s in strokes:
        s = _mm(s)
        if len(s):
            ax.plot(s[:, 0], s[:, 1], label=kw.pop("label", None) if first else None, **kw)
            first = False


def _plan_strokes(session) -> dict[str, int]:
    """Stroke count of each character whose guided writings recorded a GMR-GP plan."""
    strokes: dict[str, int] = {}
    for w in session.writings:
        if "style" in w.waypoints and w.char not in strokes:
            strokes[w.char] = len(w.waypoints["style"].strokes)
    return strokes


def adaptation_candidates(session) -> list[str]:
    """Characters of a session whose guided writings recorded a GMR-GP plan, those with more
    strokes first (a one-stroke line shows little of the adaptation)."""
    strokes = _plan_strokes(session)
    cands = [c for c in session.plan_characters if c in strokes]
    return sorted(cands, key=lambda c: -strokes[c])


def choose_iterations(available: Sequence[int], wanted: Sequence[int] = ADAPTATION_ITERATIONS,
                      k: int = 4) -> list[int]:
    """The paper's iterations 1/3/6/9 where recorded, else up to ``k`` spread evenly."""
    avail = sorted(set(available))
    chosen = [m for m in wanted if m in avail]
    if len(chosen) >= min(k, len(avail)):
        return chosen
    idx = np.unique(np.linspace(0, len(avail) - 1, min(k, len(avail))).round().astype(int))
    return [avail[i] for i in idx]


def adaptation_figure(session, char: str, counted_pre: Sequence[str] = ()):
    """The training-waypoint adaptation of one participant and character (see the module)."""
    from teachingbot_cli.errors import DataError

    plt = _plt()
    _style(plt, char)
    teaching = {w.iteration: w for w in session.writings
                if w.char == char and w.phase == "teaching" and w.guided
                and "training" in w.waypoints and w.iteration is not None}
    if not teaching:
        raise DataError(f"{session.participant} {char}: no guided writing with a recorded plan "
                        "(the adaptation figure needs a TeachingBot character)")
    iters = choose_iterations(list(teaching))
    first = teaching[min(teaching)]
    ref = first.waypoints.get("reference")
    pre = [w for w in session.writings if w.key in set(counted_pre)] or [
        w for w in session.writings if w.char == char and w.phase == "pretest" and w.usable]
    pre_mean = _mean_writing(pre)
    n = 1 + len(iters)
    fig, axes = plt.subplots(1, n, figsize=(2.4 * n, 3.6), sharex=True, sharey=True)
    axes = np.atleast_1d(axes)
    ax = axes[0]
    if ref is not None:
        _plot_strokes(ax, ref.strokes, color="#2e86c1", linewidth=1.0, label="reference")
        name = "$K_r$" if first.stiffness.get("k_r") else "$K_d$ of iteration 1"
        k = first.stiffness.get("k_r") or first.stiffness.get("k_d")
        if k and len(k) == len(ref.strokes):
            pts = np.concatenate([_mm(s) for s in ref.strokes])
            kk = np.concatenate([np.mean(np.asarray(a)[:, :2], axis=1) for a in k])
            sc = ax.scatter(pts[:, 0], pts[:, 1], c=kk, s=4, cmap="viridis", zorder=3)
            cax = ax.inset_axes((0.05, -0.27, 0.9, 0.045))
            cb = fig.colorbar(sc, cax=cax, orientation="horizontal")
            cb.ax.xaxis.set_label_position("top")
            cb.set_label(f"{name} (N/m, mean of x, y)", fontsize=6, labelpad=1)
            cb.ax.tick_params(labelsize=6)
    if pre_mean is not None:
        pts = np.concatenate([_mm(s) for s in pre_mean])
        ax.scatter(pts[:, 0], pts[:, 1], s=2, color="#c0392b", label="pre-test mean", zorder=4)
    ax.set_title("(a) initial stiffness", fontsize=8)
    for j, (ax, m) in enumerate(zip(axes[1:], iters, strict=True)):
        w = teaching[m]
        wp = w.waypoints
        if "reference" in wp:
            _plot_strokes(ax, wp["reference"].strokes, color="#2e86c1", linewidth=1.0,
                          label="reference")
        if "style" in wp:
            _plot_strokes(ax, wp["style"].strokes, color="#c0392b", linewidth=1.0,
                          label="style mean (GMR)")
        if "posterior" in wp:
            _plot_strokes(ax, wp["posterior"].strokes, color="black", linewidth=1.0,
                          label="posterior mean")
        _plot_strokes(ax, wp["training"].strokes, color="#8e44ad", linewidth=0.8, alpha=0.8,
                      label="training waypoints")
        if "written" in wp:
            _plot_strokes(ax, wp["written"].strokes, color="#7f8c8d", linewidth=0.6,
                          linestyle="--", label="written")
        if "viapoints" in wp:
            v = [_mm(s) for s in wp["viapoints"].strokes if len(s)]
            if v:
                v = np.concatenate(v)
                ax.scatter(v[:, 0], v[:, 1], s=14, color="#c0392b", zorder=5, label="via-points")
        ax.set_title(f"({'bcdefghij'[j]}) iteration {m}", fontsize=8)
    for ax in axes:
        ax.set_aspect("equal", adjustable="box")
        ax.tick_params(labelsize=6)
    labels: dict[str, Any] = {}
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            labels.setdefault(lab, h)
    fig.legend(list(labels.values()), list(labels), loc="upper center",
               bbox_to_anchor=(0.5, 0.93), ncol=min(4, len(labels)), frameon=False, fontsize=7)
    fig.suptitle(f"training waypoints of {char_label(char)}, participant {session.participant} "
                 "(workspace mm)", fontsize=9)
    fig.tight_layout(rect=(0, 0.17, 1, 0.8))
    return fig


def writings_figure(session, stroke_count: int, cells, counted: dict[str, str]):
    """Pre-test (red) and evaluation (black) writings of one participant's characters with
    ``stroke_count`` strokes, one column per method; top row aligned as M1, bottom as M2."""
    plt = _plt()
    mine = cells[(cells["participant"] == session.participant)
                 & (cells["strokes"] == stroke_count)]
    cols = list(mine[["char", "method"]].itertuples(index=False))
    _style(plt, "".join(c for c, _ in cols))
    fig, axes = plt.subplots(2, max(len(cols), 1), figsize=(2.4 * max(len(cols), 1), 4.6),
                             squeeze=False)
    for j, (char, method) in enumerate(cols):
        ref = next((w.waypoints["reference"] for w in session.writings
                    if w.char == char and "reference" in w.waypoints), None)
        if ref is None:
            continue
        r = [_mm(s) for s in ref.strokes]
        rc = np.concatenate(r).mean(axis=0)
        for row, how in enumerate(("m1", "m2")):
            ax = axes[row, j]
            for s in r:
                ax.plot(s[:, 0], s[:, 1], color="#aed6f1", linewidth=2.5, zorder=1)
            for phase, col in (("D_pre", "#c0392b"), ("D_eval", "black")):
                for w in session.writings:
                    if w.char != char or counted.get(w.key) != phase:
                        continue
                    x = [_mm(s) for s in w.waypoints["written"].strokes]
                    if how == "m1":
                        shift = rc - np.concatenate(x).mean(axis=0)
                        x = [s + shift for s in x]
                    else:
                        x = [s - s[0] + rs[0] for s, rs in zip(x, r, strict=True)]
                    for s in x:
                        ax.plot(s[:, 0], s[:, 1], color=col, linewidth=0.7, zorder=2)
            ax.set_aspect("equal", adjustable="datalim")
            ax.tick_params(labelsize=6)
            ax.set_title(f"{method}: {char_label(char)} ({'M1: centres' if how == 'm1' else 'M2: stroke starts'})",
                         fontsize=7)
    fig.suptitle(f"participant {session.participant}: pre-test (red) and evaluation (black), "
                 f"{stroke_count}-stroke characters", fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    return fig


# ---------------------------------------------------------------------------------------------
# All of them


def save_figures(results, out: Path, participant: str | None = None,
                 char: str | None = None) -> list[str]:
    """Write every figure to ``out`` as PNG; returns the file names (also set on results)."""
    plt = _plt()
    out.mkdir(parents=True, exist_ok=True)
    made: list[tuple[str, Any]] = []
    for metric in ("m1", "m2", "force"):
        df = results.by_stroke_count
        if len(df[df["metric"] == metric]):
            made.append((f"strokes_{metric}.png", stroke_bars(results, metric)))
    if len(results.by_level):
        made.append(("levels.png", level_bars(results)))
    if any(r[m]["n"] for r in results.table3 for m in ("m1", "m2")):
        made.append(("table3.png", table3_bars(results)))
    pick = pick_adaptation(results, participant, char)
    if pick is not None:
        session, c = pick
        counted = dict(zip(results.writings["key"][results.writings["participant"]
                                                   == session.participant],
                           results.writings["counted"][results.writings["participant"]
                                                       == session.participant], strict=True))
        pre = [k for k, v in counted.items() if v == "D_pre" and k.startswith(f"{c}/")]
        made.append((f"adaptation_{session.participant}_{char_slug(c)}.png",
                     adaptation_figure(session, c, pre)))
        strokes = results.cells[(results.cells["participant"] == session.participant)
                                & (results.cells["char"] == c)]["strokes"]
        if len(strokes) and strokes.notna().all():
            made.append((f"writings_{session.participant}.png",
                         writings_figure(session, int(strokes.iloc[0]), results.cells, counted)))
    names = []
    from teachingbot_cli.errors import naming_path

    for name, fig in made:
        with naming_path(out / name):
            fig.savefig(out / name)
        plt.close(fig)
        names.append(name)
    results.figures = names
    return names


def pick_adaptation(results, participant: str | None, char: str | None):
    """The (session, character) of the adaptation figure: the one asked for, else the first
    participant's first character with a recorded GMR-GP plan; None if there is none."""
    from teachingbot_cli.errors import DataError

    study = results.study
    if participant is not None:
        session = study.session(participant)
        cands = adaptation_candidates(session)
        if char is None:
            if not cands:
                raise DataError(f"participant {participant} has no character with a recorded "
                                "GMR-GP plan (TeachingBot) for the adaptation figure")
            return session, cands[0]
        if char not in cands:
            raise DataError(f"participant {participant} has no guided writing of {char} with a "
                            f"recorded plan; characters with one: {''.join(cands) or 'none'}")
        return session, char
    if char is not None:
        for s in study.sessions:
            if char in adaptation_candidates(s):
                return s, char
        raise DataError(f"no participant has a recorded GMR-GP plan for {char}")
    best = None  # the most strokes; the first participant (by id) among equals
    for s in study.sessions:
        for c, n in _plan_strokes(s).items():
            if best is None or n > best[2]:
                best = (s, c, n)
    return None if best is None else (best[0], adaptation_candidates(best[0])[0])
