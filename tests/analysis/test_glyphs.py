"""Figures show the characters themselves (口, not U+53E3) on a machine without a CJK font: the
glyphs come from the character data's own stroke outlines."""

from __future__ import annotations

import warnings

import cv2
import numpy as np
import pytest

from teachingbot_cli.analysis import figures
from teachingbot_cli.characters.glyphs import build_font


def _crop(ink: np.ndarray, size: int = 96) -> np.ndarray:
    ys, xs = np.nonzero(ink > 0.5)
    box = ink[ys.min():ys.max() + 1, xs.min():xs.max() + 1].astype(np.float32)
    return cv2.resize(box, (size, size), interpolation=cv2.INTER_AREA) > 0.5


@pytest.mark.parametrize("char", ["口", "木", "田", "乙"])
def test_the_font_draws_the_datas_outlines(char, char_source, tmp_path):
    """FreeType (through matplotlib) rasterises the built font; OpenCV fills the data's
    outlines directly (characters.render): the two silhouettes agree."""
    from matplotlib.ft2font import FT2Font

    from teachingbot_cli.characters.render import ink_coverage, render_strokes

    strokes = char_source.get(char).strokes
    font = FT2Font(str(build_font({char: strokes}, tmp_path / "g.ttf")))
    font.set_size(200, 72)
    font.set_text(char)
    font.draw_glyphs_to_bitmap()
    drawn = np.asarray(font.get_image(), dtype=float) / 255.0
    truth = ink_coverage(render_strokes(strokes, 256))
    a, b = _crop(drawn), _crop(truth)
    iou = (a & b).sum() / (a | b).sum()
    assert iou > 0.95, iou  # contours turned inconsistently cancel at crossings: ≈ 0.92


def test_figures_name_the_characters_without_a_cjk_font(tiny_results, monkeypatch, char_source):
    monkeypatch.setattr(figures, "_cjk_font", lambda: None)
    monkeypatch.setattr("teachingbot_cli.characters.source.open_source", lambda *a: char_source)
    session, char = figures.pick_adaptation(tiny_results, None, None)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # "Glyph … missing from font(s)" would be an error
        fig = figures.adaptation_figure(session, char)
        fig.canvas.draw()
    title = fig._suptitle.get_text()
    assert char in title and "U+" not in title, title
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_without_the_data_or_a_font_characters_are_code_points(monkeypatch):
    from teachingbot_cli.errors import DataError

    def no_data(*_a):
        raise DataError("no data")

    monkeypatch.setattr(figures, "_cjk_font", lambda: None)
    monkeypatch.setattr(figures, "_DRAWABLE", set())
    monkeypatch.setattr("teachingbot_cli.characters.source.open_source", no_data)
    figures._style(figures._plt(), "口")
    assert figures.char_label("口") == "U+53E3"
