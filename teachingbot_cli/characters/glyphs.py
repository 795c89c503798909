"""Chinese characters in figures on any machine: a font made from the character data itself.

A figure names its characters (口, 木 …). Most machines a study is analysed on have no CJK font,
and matplotlib would draw empty boxes. The character data already holds each character's exact
outlines — one SVG path per stroke, in a 1024-unit box with y up, which is the coordinate
system of a font (ascent 900, descent 124) — so this module builds a small TrueType font of
the study's characters from them (fontTools, which matplotlib itself depends on), registers it
with matplotlib, and lists it after the usual text font: Latin text is drawn as before, and a
Chinese character falls back to its own strokes. Nothing is downloaded, and the glyphs are the
character data's, so they are exactly the reference the study taught.

The stroke outlines overlap where strokes cross; every contour is turned the same way round
(clockwise, as TrueType's outer contours are), so that the overlaps fill instead of cancelling.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

FAMILY = "TeachingBot Hanzi"
UNITS_PER_EM = 1024
ASCENT, DESCENT = 900, -124  # the character data's box: y from -124 to 900


def _glyph(strokes: Iterable[str]):
    """One TrueType glyph from a character's stroke outlines (SVG path data)."""
    from fontTools.pens.areaPen import AreaPen
    from fontTools.pens.cu2quPen import Cu2QuPen
    from fontTools.pens.recordingPen import RecordingPen
    from fontTools.pens.reverseContourPen import ReverseContourPen
    from fontTools.pens.ttGlyphPen import TTGlyphPen
    from fontTools.svgLib.path import parse_path

    out = TTGlyphPen(None)
    for d in strokes:
        rec = RecordingPen()
        parse_path(d, Cu2QuPen(rec, max_err=1.0, reverse_direction=False))
        area = AreaPen()
        rec.replay(area)
        # AreaPen's area is positive for counter-clockwise contours: those are turned round
        rec.replay(ReverseContourPen(out) if area.value > 0 else out)
    return out.glyph()


def build_font(characters: dict[str, Iterable[str]], path: str | os.PathLike[str],
               family: str = FAMILY) -> Path:
    """Write a TrueType font holding ``characters`` (char → stroke outlines) to ``path``."""
    from fontTools.fontBuilder import FontBuilder
    from fontTools.pens.ttGlyphPen import TTGlyphPen

    names = {c: f"uni{ord(c):04X}" if ord(c) <= 0xFFFF else f"u{ord(c):X}"
             for c in sorted(characters)}
    glyphs = {".notdef": TTGlyphPen(None).glyph()}
    glyphs |= {names[c]: _glyph(characters[c]) for c in names}
    fb = FontBuilder(UNITS_PER_EM, isTTF=True)
    fb.setupGlyphOrder(list(glyphs))
    fb.setupCharacterMap({ord(c): n for c, n in names.items()})
    fb.setupGlyf(glyphs)
    metrics = {}
    for name, g in glyphs.items():
        g.recalcBounds(fb.font["glyf"])
        metrics[name] = (UNITS_PER_EM, getattr(g, "xMin", 0) or 0)
    fb.setupHorizontalMetrics(metrics)
    fb.setupHorizontalHeader(ascent=ASCENT, descent=DESCENT)
    fb.setupNameTable({"familyName": family, "styleName": "Regular"})
    fb.setupOS2(sTypoAscender=ASCENT, sTypoDescender=DESCENT, usWinAscent=ASCENT,
                usWinDescent=-DESCENT)
    fb.setupPost()
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fb.save(str(tmp))
    os.replace(tmp, path)
    return path


CJK_FONTS = ("Noto Sans CJK SC", "Noto Serif CJK SC", "AR PL UKai CN", "AR PL KaitiM GB",
             "LXGW WenKai", "WenQuanYi Zen Hei", "SimHei", "Source Han Sans SC")
"""Installed fonts that draw Chinese characters, used when the character data is not at hand."""


def installed_cjk_font() -> str | None:
    """The first of :data:`CJK_FONTS` matplotlib knows on this machine, or None."""
    from matplotlib import font_manager

    names = {f.name for f in font_manager.fontManager.ttflist}
    return next((f for f in CJK_FONTS if f in names), None)


_REGISTERED: dict[str, str] = {}  # digest of the glyph set → its family name


def glyph_family(chars: Iterable[str], source=None,
                 outlines: dict[str, Iterable[str]] | None = None) -> str | None:
    """The name of a font family holding ``chars`` drawn from the character data (built and
    registered with matplotlib once per process and set of characters), or None when the data
    has no outline for one of them or cannot be opened (then figures name characters by code
    point). ``outlines`` (char → stroke outlines) may give them; the rest are read from
    ``source`` (the default source when None)."""
    from teachingbot_cli.errors import DataError

    wanted = sorted({c for c in chars if ord(c) >= 0x2E80})
    if not wanted:
        return None
    given = dict(outlines or {})
    try:
        if source is None and any(c not in given for c in wanted):
            from teachingbot_cli.characters.source import open_source

            source = open_source()
        outlines = {c: list(given[c]) if c in given else source.get(c).strokes for c in wanted}
    except DataError:
        return None
    digest = hashlib.sha256("\n".join(f"{c}\t{'|'.join(s)}" for c, s in
                                      outlines.items()).encode()).hexdigest()[:12]
    if digest not in _REGISTERED:
        from matplotlib import font_manager

        family = f"{FAMILY} {digest}"
        folder = Path(tempfile.gettempdir()) / "teachingbot-fonts"
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"{digest}.ttf"
        if not path.is_file():
            build_font(outlines, path, family)
        font_manager.fontManager.addfont(str(path))
        _REGISTERED[digest] = family
    return _REGISTERED[digest]
