"""The sheet without markers (``photo.find_sheet``): the paper against the desk, under a shadow."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from teachingbot_cli.characters import photo

H, W = 1200, 900
SHEET = np.array([[190.0, 260.0], [650.0, 190.0], [760.0, 890.0], [260.0, 960.0]])  # TL TR BR BL


def _photo(shadow: float, desk: float = 70.0, soft: float = 25.0) -> np.ndarray:
    """A grey photo: a textured desk, the sheet, and a soft elliptic shadow darkening the
    sheet's right half and the desk beside it by ``shadow`` (0–1)."""
    rng = np.random.default_rng(3)
    img = desk * (1 + 0.08 * cv2.GaussianBlur(rng.normal(0, 1, (H, W)).astype(np.float32),
                                               (0, 0), 3) / 0.1)
    paper = np.zeros((H, W), np.float32)
    cv2.fillConvexPoly(paper, SHEET.astype(np.int32), 1.0, cv2.LINE_AA)
    img = img * (1 - paper) + 225.0 * paper
    shade = np.zeros((H, W), np.float32)
    cv2.ellipse(shade, (760, 560), (260, 520), 8.0, 0, 360, 1.0, -1)
    img *= 1 - shadow * cv2.GaussianBlur(shade, (0, 0), soft)
    img = cv2.GaussianBlur(img, (0, 0), 1.2) + rng.normal(0, 2.0, (H, W))
    return np.clip(img, 0, 255).astype(np.uint8)


def _err(found) -> float:
    return float(np.abs(found - SHEET).max()) / float(np.linalg.norm(SHEET[2] - SHEET[1]))


def test_a_sheet_in_even_light_is_its_lit_outline():
    found = photo.find_sheet(_photo(0.0))
    assert found is not None and _err(found) < 0.01


@pytest.mark.parametrize("shadow", [0.45, 0.6])
def test_a_sheet_cut_by_a_shadow_is_found_by_its_edges(shadow):
    """Otsu's threshold puts the shadowed half of the paper with the desk: its blob's
    outline is not the sheet's, and the sheet is its four straight edges around it."""
    grey = _photo(shadow)
    small = cv2.resize(grey, None, fx=photo.FIND_PX / H, fy=photo.FIND_PX / H,
                       interpolation=cv2.INTER_AREA)
    blur = cv2.GaussianBlur(small, (0, 0), 2.0)
    _, mask = cv2.threshold(blur, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    lit = photo._blob(mask)
    quad = None if lit is None or photo._fills(lit[0], lit[2]) else photo._blob_quad(*lit[1:])
    # the lit paper alone is not the sheet
    assert quad is None or _err((quad + 0.5) * H / photo.FIND_PX) > 0.05
    found = photo.find_sheet(grey)
    assert found is not None and _err(found) < 0.015


def test_a_shadow_edge_on_the_desk_is_not_taken_for_the_sheet():
    """No sheet at all: a dark desk with a shadow's straight-ish soft edge across it and a
    light patch is no sheet (None), not a quadrilateral of the shadow's outline."""
    rng = np.random.default_rng(5)
    img = np.full((H, W), 150.0, np.float32) + rng.normal(0, 3.0, (H, W))
    shade = np.zeros((H, W), np.float32)
    cv2.ellipse(shade, (300, 600), (420, 700), 0.0, 0, 360, 1.0, -1)
    img *= 1 - 0.5 * cv2.GaussianBlur(shade, (0, 0), 30)
    assert photo.find_sheet(np.clip(img, 0, 255).astype(np.uint8)) is None


def test_a_printed_box_on_a_page_that_fills_the_picture_is_not_the_sheet():
    """A scan of 田字格 paper: the grid's quarters are bright blobs inside printed lines, whose
    inner edges are brighter inside than just outside; a printed line is dark on its own
    width only, so the box is not taken for the sheet."""
    rng = np.random.default_rng(7)
    img = np.full((H, W), 238.0, np.float32)
    box = np.array([[40, 200], [860, 210], [855, 1030], [35, 1020]], np.int32)
    cv2.polylines(img, [box], True, 110.0, 5, cv2.LINE_AA)
    cv2.line(img, (447, 205), (445, 1025), 150.0, 2, cv2.LINE_AA)
    cv2.line(img, (37, 610), (857, 620), 150.0, 2, cv2.LINE_AA)
    cv2.line(img, (420, 300), (380, 900), 40.0, 14, cv2.LINE_AA)  # the writing
    img = cv2.GaussianBlur(img, (0, 0), 1.0) + rng.normal(0, 2.0, (H, W))
    found = photo.find_sheet(np.clip(img, 0, 255).astype(np.uint8))
    assert found is None or float(np.abs(found - [[0, 0], [W, 0], [W, H], [0, H]]).max()) < 0.03 * H
