"""The photo pipeline's cleaning and locating steps on small synthetic inputs built here."""

from __future__ import annotations

import cv2
import numpy as np

from teachingbot_cli.characters import photo, sheet


def _paper(shape=(200, 200), noise=0.003, seed=0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.abs(rng.normal(0.0, noise, shape)).astype(np.float32)


def _line(img: np.ndarray, a, b, value: float, width: int = 3) -> np.ndarray:
    """Draw a line of darkness ``value`` (max with what is there); return its centre line."""
    mask = np.zeros(img.shape, np.uint8)
    cv2.line(mask, a, b, 1, width)
    img[mask > 0] = np.maximum(img[mask > 0], value)
    centre = np.zeros(img.shape, np.uint8)
    cv2.line(centre, a, b, 1, 1)
    return centre > 0


def test_a_faint_stroke_strong_only_in_places_is_followed_on_the_printed_sheet():
    """Hysteresis by connectivity: weak ink touching strong ink is kept whole; without it,
    only a pen's width around the strong spots. Faint ink touching no strong ink stays out
    either way."""
    dark = _paper()
    stroke = _line(dark, (20, 100), (180, 100), 0.06)
    for x in (40, 150):  # where the pencil pressed harder
        _line(dark, (x, 100), (x + 6, 100), 0.2)
    stray = _line(dark, (20, 30), (180, 30), 0.06)  # faint, touching no strong ink
    px_mm = 2.0
    followed = photo.ink_mask(dark, px_mm, photo.MIN_INK_CONTRAST, follow_weak=True)
    local = photo.ink_mask(dark, px_mm, photo.MIN_INK_CONTRAST)
    assert followed is not None and local is not None
    assert followed.ink[stroke].mean() > 0.95
    assert local.ink[stroke].mean() < 0.4
    assert not followed.ink[stray].any() and not local.ink[stray].any()


def test_only_a_photo_of_the_printed_sheet_follows_weak_ink():
    """The printed sheet (markers seen) has nothing in its box that the ink map shows, so
    weak ink is followed there; on other paper (printed lines) it is not."""
    lab = sheet.SheetLabel("P0-1", "口/pretest/1", 200.0, 0)
    page = sheet.SheetPage(sheet.sheet_layout("a4", 200.0), (lab,))
    img = sheet.render_page(page, 3.0)
    assert photo.locate(img, 200.0, 128).own_sheet
    plain = np.full_like(img, 255)
    cv2.rectangle(plain, (60, 200), (540, 680), (90, 90, 90), 2)
    assert not photo.locate(plain, 200.0, 128).own_sheet
