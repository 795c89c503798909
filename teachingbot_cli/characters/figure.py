"""Figures of reference characters and extracted writings (matplotlib, Agg backend).

Titles name a character by code point and glyph (``U+6728 木``). The glyph is drawn from the
character data's own outlines (:mod:`teachingbot_cli.characters.glyphs`), or an installed CJK
font when the data is not at hand; with neither, the code point alone, so that no figure has
missing-glyph boxes.
"""

from __future__ import annotations

import os

import numpy as np

from teachingbot_cli.characters import sheet
from teachingbot_cli.characters.glyphs import glyph_family
from teachingbot_cli.characters.glyphs import installed_cjk_font as _cjk_font
from teachingbot_cli.characters.reference import ReferenceCharacter


def title_font(char: str, data=None) -> dict:
    """Text properties under which a title can draw ``char`` (``fontfamily``: the text font,
    then the glyph made from the outlines of ``data`` (its ``CharacterData``; read from the
    default source when None) or a CJK font), or {} when nothing can."""
    outlines = {char: data.strokes} if data is not None else None
    family = glyph_family(char, outlines=outlines) or _cjk_font()
    return {"fontfamily": ["DejaVu Sans", family]} if family else {}


def label(char: str, font: dict | None = None) -> str:
    """``U+6728 木`` when ``font`` (from :func:`title_font`; looked up when None) draws the
    glyph, else ``U+6728``."""
    code = f"U+{ord(char):04X}"
    drawable = bool(title_font(char) if font is None else font)
    return f"{code} {char}" if drawable else code


def _draw_waypoints(ax, strokes, colours, number: bool = True) -> None:
    for k, w in enumerate(strokes):
        if w is None or not np.isfinite(w).all() or len(w) < 2:
            continue
        c = colours[k % len(colours)]
        ax.plot(w[:, 0], w[:, 1], "-", color=c, lw=1.6)
        ax.plot(w[0, 0], w[0, 1], "o", color=c, ms=6, mec="black", mew=0.6)
        mid = len(w) // 2
        d = w[min(mid + 1, len(w) - 1)] - w[max(mid - 1, 0)]
        if np.linalg.norm(d) > 0:
            ax.annotate("", xy=w[mid] + 3 * d / np.linalg.norm(d), xytext=w[mid],
                        arrowprops={"arrowstyle": "-|>", "color": c, "lw": 1.4})
        if number:
            ax.text(w[0, 0] - 3, w[0, 1] - 3, str(k + 1), color=c, fontsize=9,
                    ha="right", va="bottom", weight="bold")


def _colours(n: int) -> list:
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    return [cmap(i % 10) for i in range(max(n, 1))]


def reference_figure(ref: ReferenceCharacter, path: str | os.PathLike[str]) -> None:
    """The character image, each stroke image, and the extracted waypoints (start markers,
    direction arrows, stroke numbers) with the data's medians as thin grey lines."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    n = ref.n_strokes
    s = ref.image_size
    cols = max(n, 2)
    fig = plt.figure(figsize=(2.0 * cols + 4.5, 4.6))
    grid = fig.add_gridspec(2, cols + 2, width_ratios=[1] * cols + [1.1, 1.1])
    colours = _colours(n)
    for k, img in enumerate(ref.stroke_images):
        ax = fig.add_subplot(grid[1, k])
        ax.imshow(img, cmap="gray", vmin=0, vmax=255, extent=(0, s, s, 0))
        ax.set_title(f"stroke {k + 1} ({ref.counts[k]} pts)", fontsize=8)
        ax.set_xticks([])
        ax.set_yticks([])
    ax = fig.add_subplot(grid[0, :cols])
    ax.imshow(ref.image, cmap="gray", vmin=0, vmax=255, extent=(0, s, s, 0))
    font = title_font(ref.char, ref.data)
    ax.set_title(f"{label(ref.char, font)}: {s}×{s} reference image", fontsize=9, **font)
    ax.set_xticks([])
    ax.set_yticks([])
    ax = fig.add_subplot(grid[:, cols:])
    ax.imshow(ref.image, cmap="gray", vmin=0, vmax=255, extent=(0, s, s, 0), alpha=0.35)
    for m in ref.medians_px:
        ax.plot(m[:, 0], m[:, 1], "-", color="0.45", lw=0.8)
    _draw_waypoints(ax, list(ref.waypoints), colours)
    ax.set_xlim(0, s)
    ax.set_ylim(s, 0)
    ax.set_aspect("equal")
    ax.set_title(f"reference waypoints (N = {ref.waypoints.n_points}, px); grey: data medians",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def writing_figure(ref: ReferenceCharacter, writing, path: str | os.PathLike[str]) -> None:
    """A learner's normalised image with the found strokes and their statuses."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from teachingbot_cli.characters.register import apply

    s = ref.image_size
    fig, ax = plt.subplots(figsize=(5.2, 5.6))
    ax.imshow(writing.normalised_image, cmap="gray", vmin=0, vmax=255, extent=(0, s, s, 0))
    for w in ref.waypoints:
        r = apply(writing.registration, w)
        ax.plot(r[:, 0], r[:, 1], "--", color="0.6", lw=0.8)
    colours = _colours(ref.n_strokes)
    _draw_waypoints(ax, list(writing.waypoints), colours)
    ax.set_xlim(0, s)
    ax.set_ylim(s, 0)
    ax.set_aspect("equal")
    marks = " ".join(f"{k + 1}:{st.status}" for k, st in enumerate(writing.statuses))
    font = title_font(ref.char, ref.data)
    ax.set_title(f"{label(ref.char, font)} ({writing.frame}, {writing.binarisation})\n{marks}",
                 fontsize=8, **font)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def photo_figure(image: np.ndarray, ref: ReferenceCharacter, writing,
                 path: str | os.PathLike[str], max_side: int = 1400) -> None:
    """The photo with what was detected (markers, sheet, box) and the strokes drawn back onto
    it, beside the normalised box with the strokes and the registered reference (dashed)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import cv2
    import matplotlib.pyplot as plt

    from teachingbot_cli.characters.photo import _apply, prepare
    from teachingbot_cli.characters.register import apply

    bgr, _ = prepare(image)
    h, w = bgr.shape[:2]
    k = min(1.0, max_side / max(h, w))
    shown = cv2.resize(bgr, (max(int(w * k), 1), max(int(h * k), 1)),
                       interpolation=cv2.INTER_AREA) if k < 1 else bgr
    det = writing.detection or {}
    s = ref.image_size
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 5.8),
                                 gridspec_kw={"width_ratios": [w / max(h, 1) * 1.05 + 0.2, 1]})
    ax.imshow(shown[..., ::-1], extent=(0, w, h, 0))
    for m in det.get("markers", []):
        c = np.array(m["corners_px"] + [m["corners_px"][0]])
        ax.plot(c[:, 0], c[:, 1], "-", color="cyan", lw=1.2)
        ax.text(c[0, 0], c[0, 1], str(m["id"]), color="cyan", fontsize=7)
    for name, colour, style in (("sheet_corners_px", "gold", "--"), ("box_corners_px", "lime", "-")):
        if name in det:
            c = np.array(det[name] + [det[name][0]])
            ax.plot(c[:, 0], c[:, 1], style, color=colour, lw=1.4)
    colours = _colours(ref.n_strokes)
    if writing.homography is not None or writing.frame in ("box", "ink"):
        inv = np.linalg.inv(writing.pixel_to_box)
        back = [(_apply(inv, wp) if np.isfinite(wp).all() else None) for wp in writing.waypoints]
        _draw_waypoints(ax, back, colours)
    ax.set_xlim(0, w)
    ax.set_ylim(h, 0)
    ax.set_xticks([])
    ax.set_yticks([])
    how = det.get("method", writing.frame)
    extra = f", turned back {det['turned_deg']}°" if det.get("turned_deg") else ""
    font = title_font(ref.char, ref.data)
    lab = sheet.SheetLabel.decode(det["label"]) if det.get("label") else None
    key = f", label {lab.key if font else sheet.printable(lab.key)}" if lab else ""
    ax.set_title(f"photo: {how}{key}{extra}", fontsize=9, **font)
    bx.imshow(writing.normalised_image, cmap="gray", vmin=0, vmax=255, extent=(0, s, s, 0))
    if not writing.no_ink:
        for wp in ref.waypoints:
            r = apply(writing.registration, wp)
            bx.plot(r[:, 0], r[:, 1], "--", color="0.6", lw=0.8)
    _draw_waypoints(bx, list(writing.waypoints), colours)
    bx.set_xlim(0, s)
    bx.set_ylim(s, 0)
    bx.set_aspect("equal")
    marks = " ".join(f"{i + 1}:{st.status}" for i, st in enumerate(writing.statuses))
    bx.set_title(f"{label(ref.char, font)}: {writing.status} ({writing.frame} frame)\n{marks}",
                 fontsize=8, **font)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
