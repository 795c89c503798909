"""The characters' own figures (`tb characters show`, `--figure`) name a character by its glyph
on a machine without a CJK font: the glyph comes from the character data's outlines."""

from __future__ import annotations

import warnings

import pytest

from teachingbot_cli.characters import figure


@pytest.fixture
def no_cjk_font(monkeypatch):
    monkeypatch.setattr(figure, "_cjk_font", lambda: None)


def _titles(monkeypatch) -> list[tuple[str, list]]:
    """Every axes title a figure sets, with its font family, as it is drawn."""
    import matplotlib.axes

    seen: list[tuple[str, list]] = []
    real = matplotlib.axes.Axes.set_title

    def spy(self, label, *a, **kw):
        text = real(self, label, *a, **kw)
        seen.append((text.get_text(), text.get_fontfamily()))
        return text

    monkeypatch.setattr(matplotlib.axes.Axes, "set_title", spy)
    return seen


def test_reference_figure_draws_the_glyph(refs, tmp_path, monkeypatch, no_cjk_font):
    titles = _titles(monkeypatch)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # "Glyph 26408 … missing from font(s)" would raise
        figure.reference_figure(refs["木"], tmp_path / "f.png")
    first = next(t for t in titles if t[0].startswith("U+"))
    assert first[0].startswith("U+6728 木"), first
    assert any("TeachingBot Hanzi" in f for f in first[1]), first


def test_writing_figure_draws_the_glyph(refs, tmp_path, monkeypatch, no_cjk_font):
    from teachingbot_cli.characters.segment import extract_writing

    ref = refs["口"]
    writing = extract_writing(ref.image, ref, frame="box")
    titles = _titles(monkeypatch)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        figure.writing_figure(ref, writing, tmp_path / "w.png")
    assert titles[0][0].startswith("U+53E3 口"), titles


def test_without_outlines_or_a_font_a_title_is_the_code_point(monkeypatch, no_cjk_font):
    from teachingbot_cli.characters import glyphs
    from teachingbot_cli.errors import DataError

    def no_data(*_a):
        raise DataError("no data")

    monkeypatch.setattr("teachingbot_cli.characters.source.open_source", no_data)
    monkeypatch.setattr(glyphs, "_REGISTERED", {})
    font = figure.title_font("木")
    assert font == {} and figure.label("木", font) == "U+6728"
