"""Printed straight lines (ruled paper) on a synthetic page built here: each line's width is
measured across it, and the lines are cut out of the ink while a stroke crossing them stays
whole."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from teachingbot_cli.characters import photo

S = 512  # the box is cleaned at 512² px (photo.WORK_PX)
PX_MM = S / 200.0  # a 200 mm box


def _ruled_page(blur: float, stroke_px: int, angle_deg: float, colour, seed: int):
    """Light-blue or grey ruled lines 2 px wide every 21 px across a white page, crossed
    through the middle by a black stroke, blurred and with a little noise; the flattened
    colour picture (BGR, 0–1), the stroke's mask and the lines' mask."""
    rng = np.random.default_rng(seed)
    img = np.ones((S, S, 3), np.float32)
    lines = np.zeros((S, S), np.uint8)
    y = 15 + int(rng.integers(0, 6))
    while y < S - 5:
        cv2.line(img, (0, y), (S, y), colour, 2, cv2.LINE_AA)
        cv2.line(lines, (0, y), (S, y), 1, 2)
        y += 21
    d = np.array([np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))])
    a, b = S / 2 - 0.35 * S * d, S / 2 + 0.35 * S * d
    stroke = np.zeros((S, S), np.uint8)
    cv2.line(stroke, tuple(int(v) for v in a), tuple(int(v) for v in b), 1, stroke_px,
             cv2.LINE_AA)
    img[stroke > 0] = (0.12, 0.1, 0.1)
    img = cv2.GaussianBlur(img, (0, 0), blur)
    img = np.clip(img + rng.normal(0, 0.004, img.shape).astype(np.float32), 0, 1)
    return img, stroke > 0, lines > 0


def _clean(img: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """The ink map, and the ink with the printed lines removed (as ``extract_photo`` does)."""
    m = photo.ink_mask(photo.ink_darkness(img), PX_MM, photo.MIN_INK_CONTRAST)
    assert m is not None
    out, n = photo.remove_straight_lines(m.ink, photo.line_map(img), 0.45 * S,
                                         photo.PRINTED_LINE_MM * PX_MM, img)
    return m.ink, out, n


CASES = [(blur, width, angle) for blur in (0.8, 1.0, 1.2) for width in (7, 9, 12)
         for angle in (90, 30, 10)]


@pytest.mark.parametrize("blur, width, angle", CASES)
def test_ruled_lines_are_cut_out_and_a_stroke_crossing_them_is_kept_whole(blur, width, angle):
    colour = (0.5, 0.35, 0.2) if (width + angle) % 2 else (0.5, 0.5, 0.5)  # blue or grey
    img, stroke, lines = _ruled_page(blur, width, angle, colour, seed=width + angle)
    ink, out, n = _clean(img)
    away = cv2.dilate(stroke.astype(np.uint8), np.ones((15, 15), np.uint8)) == 0
    printed = ink & away
    assert printed.sum() > 0.8 * (lines & away).sum()  # the ink map shows the lines whole
    assert n >= 22  # of the 24 lines
    assert (out & away).sum() <= 0.01 * printed.sum()  # … and they are cut out
    core = cv2.erode(stroke.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    assert out[core].mean() > 0.99  # the stroke is kept where it crosses them …
    near = cv2.dilate(stroke.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    assert cv2.connectedComponents((out & near).astype(np.uint8))[0] - 1 == 1  # … in one piece


@pytest.mark.parametrize("width", [2, 3, 5])
@pytest.mark.parametrize("direction", ["horizontal", "vertical", "diagonal"])
def test_a_line_s_width_is_measured_across_it_even_off_its_centre(width, direction):
    """A sharp line of known width, with the detected line 0–3 px off its middle: the width
    at half height and the ink's width are the line's own, not less."""
    shade = np.zeros((200, 200), np.float32)
    ink = np.zeros((200, 200), bool)
    first = 100 - width // 2  # the line covers rows (or columns) first … first + width - 1
    if direction == "diagonal":  # x − y = c for c in first … first + width - 1 (width px across
        yy, xx = np.mgrid[0:200, 0:200]  # along the axes, width / √2 across the line)
        on = ((xx - yy) >= first - 100) & ((xx - yy) < first - 100 + width)
    else:
        on = np.zeros((200, 200), bool)
        on[first:first + width] = True
        if direction == "vertical":
            on = on.T
    shade[on], ink[on] = 0.5, True
    centre = first + (width - 1) / 2
    for off in (0.0, 1.0, 2.0, 3.0):
        if direction == "horizontal":
            p0, p1 = (0.0, centre + off), (199.0, centre + off)
        elif direction == "vertical":
            p0, p1 = (centre + off, 0.0), (centre + off, 199.0)
        else:  # the line x − y = centre − 100, moved by off px along its normal
            c = centre - 100 + off * np.sqrt(2)
            p0, p1 = (max(c, 0.0), max(-c, 0.0)), (199.0, 199.0 - c)
        lw, ink_w = photo.line_widths(shade, ink, p0, p1, reach=8.0)
        expected = width if direction != "diagonal" else width / np.sqrt(2)
        assert abs(lw - expected) <= 0.75, (off, lw)
        assert abs(ink_w - expected) <= 0.75, (off, ink_w)


def test_a_line_that_does_not_show_has_no_width():
    lw, ink_w = photo.line_widths(np.zeros((100, 100), np.float32), np.zeros((100, 100), bool),
                                  (0.0, 50.0), (99.0, 50.0), reach=6.0)
    assert np.isnan(lw) and np.isnan(ink_w)


def _reaches_edges(rho: float, c: float, sn: float, grown: np.ndarray, min_len_px: float) -> bool:
    """The first checks of ``remove_straight_lines``, one line at a time, as it made them."""
    h, w = grown.shape
    t = np.arange(-(h + w), h + w, 1.0)
    xs, ys = c * rho - t * sn, sn * rho + t * c
    inside = (xs >= 0) & (xs < w) & (ys >= 0) & (ys < h)
    xs, ys = xs[inside].astype(int), ys[inside].astype(int)
    if len(xs) < min_len_px:
        return False
    idx = np.flatnonzero(grown[ys, xs])
    return not (len(idx) == 0 or idx[0] > 0.03 * len(xs) or idx[-1] < 0.97 * len(xs) - 1)


@pytest.mark.parametrize("shape", [(512, 512), (300, 170)])
def test_lines_passed_over_beforehand_are_those_that_fail_the_first_checks(shape):
    """``_may_reach_edges`` turns down, all lines at once, exactly the lines the one-by-one
    checks turn down (near the picture's corners, along its edges and off it, it may leave
    a line to them, never turn one down they keep)."""
    rng = np.random.default_rng(shape[1])
    h, w = shape
    grown = np.zeros(shape, np.uint8)
    for _ in range(25):  # printed lines edge to edge, strokes, specks
        a = (int(rng.integers(-20, w + 20)), int(rng.integers(-20, h + 20)))
        b = (int(rng.integers(-20, w + 20)), int(rng.integers(-20, h + 20)))
        cv2.line(grown, a, b, 1, int(rng.integers(1, 6)))
    cv2.line(grown, (0, h // 3), (w, h // 3), 1, 3)
    cv2.line(grown, (w // 4, 0), (w // 4, h), 1, 3)
    grown = grown > 0
    theta = np.r_[np.arange(0, 720) * np.float32(np.pi / 360), rng.uniform(0, np.pi, 600)]
    rho = np.r_[rng.uniform(-w, h + w, 720), rng.uniform(-0.2 * w, 1.2 * (h + w), 600)]
    theta[:4], rho[:4] = [0.0, np.pi / 2, 0.0, np.pi / 2], [w // 4 + 0.5, h // 3, 0, h - 1]
    theta = theta.astype(np.float32).astype(np.float64)  # as HoughLines gives them
    cos = np.array([float(np.cos(t)) for t in theta])
    sin = np.array([float(np.sin(t)) for t in theta])
    min_len = 0.45 * min(h, w)
    maybe = photo._may_reach_edges(rho, cos, sin, grown, min_len)
    one_by_one = np.array([_reaches_edges(r, c, s, grown, min_len)
                           for r, c, s in zip(rho, cos, sin, strict=True)])
    assert one_by_one.sum() >= 4  # the test holds lines that pass
    assert not (one_by_one & ~maybe).any()  # none they keep is turned down
    assert (maybe == one_by_one).mean() > 0.99  # and almost all are told apart here


def test_runs_across_a_line_in_its_box_are_those_of_the_whole_picture():
    """The opening ``_runs_across`` makes on a band's box (and its margin) is the whole
    picture's there, boxes on the picture's edges included."""
    rng = np.random.default_rng(4)
    for k in range(40):
        h, w = int(rng.integers(40, 200)), int(rng.integers(40, 200))
        mask = np.zeros((h, w), np.uint8)
        for _ in range(int(rng.integers(1, 10))):
            a = (int(rng.integers(-10, w + 10)), int(rng.integers(-10, h + 10)))
            b = (int(rng.integers(-10, w + 10)), int(rng.integers(-10, h + 10)))
            cv2.line(mask, a, b, 1, int(rng.integers(1, 15)))
        mask = mask > 0
        angle = rng.uniform(0, np.pi)
        normal = np.array([np.cos(angle), np.sin(angle)])
        length = float(rng.uniform(2, 16))
        y0, x0 = int(rng.integers(0, h - 5)), int(rng.integers(0, w - 5))
        y1 = h if k % 3 == 0 else int(rng.integers(y0 + 1, h + 1))
        x1 = w if k % 4 == 0 else int(rng.integers(x0 + 1, w + 1))
        box = np.s_[y0:y1, x0:x1]
        whole = photo._runs_across(mask, normal, length)
        assert np.array_equal(photo._runs_across(mask, normal, length, box), whole[box])
