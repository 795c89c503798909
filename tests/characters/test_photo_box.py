"""The printed box without markers (``photo.find_box``): an outline that does not close."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from teachingbot_cli.characters import photo

H, W = 1100, 780
BOX = np.array([[40.0, 160.0], [740.0, 170.0], [735.0, 870.0], [35.0, 860.0]])  # TL TR BR BL


def _page(sides, value=90.0):
    """A rectified sheet's darkness (0–255) with line pieces ``sides``: (a, b, dash, gap) px,
    blurred like a photographed print."""
    img = np.zeros((H, W), np.float32)
    for a, b, dash, gap in sides:
        a, b = np.asarray(a, float), np.asarray(b, float)
        length = float(np.linalg.norm(b - a))
        t = 0.0
        while t < length:
            p, q = a + (b - a) * t / length, a + (b - a) * min(t + dash, length) / length
            cv2.line(img, tuple(int(round(v)) for v in p), tuple(int(round(v)) for v in q),
                     value, 2, cv2.LINE_AA)
            t += dash + gap
    return cv2.GaussianBlur(img, (0, 0), 1.0)


def _box_sides(dash=1e9, gap=0.0, skip=None):
    out = []
    for i in range(4):
        a, b = BOX[i], BOX[(i + 1) % 4]
        if skip is not None and i == skip[0]:
            b = a + (b - a) * skip[1]  # only part of this side printed
        out.append((a, b, dash, gap))
    return out


def _err(found):
    return float(np.abs(found - BOX).max())


def test_a_closed_outline_is_found():
    found = photo.find_box(_page(_box_sides()))
    assert found is not None and _err(found) < 2.0


def test_a_box_whose_sides_are_broken_into_dashes_is_found():
    """A faint print that the threshold breaks into pieces (gaps of 10 px): the
    outline does not close, its four lines make the box."""
    page = _page(_box_sides(dash=90.0, gap=10.0))
    assert photo._largest_square(
        cv2.adaptiveThreshold(page.astype(np.uint8), 255, cv2.ADAPTIVE_THRESH_MEAN_C,
                              cv2.THRESH_BINARY, 31, -12)) is None  # the outline is open
    found = photo.find_box(page)
    assert found is not None and _err(found) < 2.0


def test_a_box_with_a_side_partly_lost_is_found_by_its_lines():
    """The right side printed along 90 % of it only (a shadow, a fold): the four lines still
    make the box."""
    found = photo.find_box(_page(_box_sides(skip=(1, 0.9))))
    assert found is not None and _err(found) < 3.0


@pytest.mark.parametrize("squared", [False, True])
def test_ruled_or_squared_paper_has_no_box(squared):
    """Lines running from edge to edge make squares of every size, and none is a box."""
    sides = [((0, y), (W - 1, y), 1e9, 0.0) for y in range(60, H, 32)]
    if squared:
        sides += [((x, 0), (x, H - 1), 1e9, 0.0) for x in range(20, W, 32)]
    else:
        sides += [((90, 0), (90, H - 1), 1e9, 0.0)]  # the margin line
    assert photo.find_box(_page(sides)) is None


def test_the_line_search_takes_no_lines_that_go_on_beyond_their_corners():
    """The paper's edges and long strokes run past where they meet; a printed box's sides
    end there. (The outline search takes the crossing lines' closed rectangle, as before.)"""
    sides = [((3, 0), (3, H - 1), 1e9, 0.0), ((W - 4, 0), (W - 4, H - 1), 1e9, 0.0),
             ((0, 200), (W - 1, 200), 1e9, 0.0), ((0, 900), (W - 1, 900), 1e9, 0.0)]
    bw = cv2.adaptiveThreshold(_page(sides).astype(np.uint8), 255,
                               cv2.ADAPTIVE_THRESH_MEAN_C, cv2.THRESH_BINARY, 31, -12)
    assert photo._square_of_lines(bw) is None
    bw = cv2.adaptiveThreshold(_page(_box_sides(skip=(1, 0.9))).astype(np.uint8), 255,
                               cv2.ADAPTIVE_THRESH_MEAN_C, cv2.THRESH_BINARY, 31, -12)
    found = photo._square_of_lines(bw)
    assert found is not None and _err(found + 0.5) < 3.0


def test_a_box_along_the_pictures_edge_is_found_with_a_margin_of_blank_paper():
    """A rectified sheet whose box fills the paper's width: its right side, a faint print,
    runs along the picture's edge, half of it cut off, where the local threshold (which
    repeats the border) does not show it."""
    edge = BOX.copy()
    edge[1, 0] = edge[2, 0] = float(W)
    page = _page([(edge[i], edge[(i + 1) % 4], 1e9, 0.0) for i in range(4)], value=60.0)
    assert photo.find_box(page) is None
    found = photo.find_box(page, margin=0.02)
    assert found is not None and float(np.abs(found - edge).max()) < 3.0
