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


def test_a_faint_writing_is_read_at_the_lower_strong_threshold_only():
    """Pencil in dim light: 6 % darker than the paper, nowhere at the strong threshold (8 %),
    so the first reading finds nothing; the second (5 %, 12 noise deviations) reads it, and
    still not the paper's noise of a blank box."""
    dark = _paper()
    stroke = _line(dark, (20, 100), (180, 100), 0.06)
    assert photo.ink_mask(dark, 2.0, photo.MIN_INK_CONTRAST, follow_weak=True) is None
    faint = photo.ink_mask(dark, 2.0, photo.MIN_INK_CONTRAST, follow_weak=True,
                           strong_ink=photo.FAINT_STRONG_INK, noise_devs=photo.FAINT_NOISE)
    assert faint is not None and faint.ink[stroke].mean() > 0.95
    assert not faint.ink[:90].any() and not faint.ink[111:].any()  # nothing off the stroke
    blank = _paper(noise=0.006, seed=1)
    assert photo.ink_mask(blank, 2.0, photo.MIN_INK_CONTRAST, follow_weak=True,
                          strong_ink=photo.FAINT_STRONG_INK, noise_devs=photo.FAINT_NOISE) is None


def test_a_faint_pencil_line_on_the_printed_sheet_is_read_and_a_faint_wide_band_is_not(refs):
    """A 丨 6 % darker than the paper (nowhere at the strong threshold) on the printed sheet is
    read by the second, faint reading; a band as faint but 6 mm wide (what the flattening
    leaves of a hard shadow's edge) is not writing: no ink."""
    lab = sheet.SheetLabel("P0-1", "丨/pretest/1", 200.0, 0)
    layout = sheet.sheet_layout("a4", 200.0)
    page = sheet.SheetPage(layout, (lab,))
    px = 3.0
    x0, y0 = (np.array(layout.origins[0]) * px).astype(int)
    grey = int(round(255 * (1 - 0.06)))
    line = sheet.render_page(page, px)
    cv2.line(line, (x0 + 300, y0 + 120), (x0 + 300, y0 + 480), (grey,) * 3, 2)
    w = photo.extract_photo(line, refs["丨"], 200.0)
    assert w.detection.get("faint_ink") and w.statuses[0].status == "found", w.statuses
    band = sheet.render_page(page, px)
    cv2.line(band, (x0 + 300, y0 + 120), (x0 + 300, y0 + 480), (grey,) * 3, 18)
    assert photo.extract_photo(band, refs["丨"], 200.0).no_ink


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


def test_the_specks_result_tells_the_no_ink_check_and_the_blobs_are_shared():
    """``_drop_specks`` returns what ``remove_specks`` does and the largest kept blob's
    extent, which is what ``segment.specks_only`` measures on the result; the blobs labelled
    once give the pen width and the specks they give when each labels its own; the edge
    blobs dropped by counting are those OpenCV's per-blob areas drop."""
    from teachingbot_cli.characters import segment

    rng = np.random.default_rng(2)
    for _ in range(30):
        u8 = np.zeros((160, 160), np.uint8)
        for _ in range(int(rng.integers(0, 5))):  # strokes, some reaching the edge
            a = (int(rng.integers(-10, 170)), int(rng.integers(-10, 170)))
            b = (int(rng.integers(0, 160)), int(rng.integers(0, 160)))
            cv2.line(u8, a, b, 1, int(rng.integers(2, 8)))
        for _ in range(int(rng.integers(0, 30))):  # specks and dots
            y, x = int(rng.integers(0, 158)), int(rng.integers(0, 158))
            u8[y:y + int(rng.integers(1, 3)), x:x + int(rng.integers(1, 6))] = 1
        ink = u8 > 0
        blobs = photo._blobs(ink)
        pw = photo.pen_width(ink)
        assert photo.pen_width(ink, blobs) == pw
        kept, removed, widest = photo._drop_specks(ink, 3.0, 3 * pw, 10.0, blobs)
        alone, removed_alone = photo.remove_specks(ink, 3.0, 3 * pw, 10.0)
        assert np.array_equal(kept, alone) and removed == removed_alone
        if kept.any():
            assert (widest < 12.0) == segment.specks_only(kept, 12.0)
            assert not segment.specks_only(kept, widest) and segment.specks_only(kept, widest + 1)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(u8, connectivity=8)
        edge = np.zeros(ink.shape, bool)
        edge[:8], edge[-8:], edge[:, :8], edge[:, -8:] = True, True, True, True
        drop = np.bincount(labels[edge & ink], minlength=n) > 0.5 * stats[:, cv2.CC_STAT_AREA]
        drop[0] = False
        assert np.array_equal(photo._drop_edge_blobs(ink, 8), ink & ~drop[labels])


def test_the_in_place_and_opencv_forms_give_numpys_values():
    """What the pipeline computes another way gives the same values as the plain numpy form:
    turns (OpenCV's rotation against ``rot90``, for masks, grey and colour pictures), the
    paper's level and noise (medians and a percentile of one reordered copy against each on
    the strided sample), the darkest and brightest channel's darkness, the warp's conversion
    to [0, 1], and the set pixels row by row (OpenCV's ``findNonZero`` against
    ``argwhere``)."""
    rng = np.random.default_rng(5)
    for shape in ((7, 5), (64, 33), (120, 121)):
        for a in (rng.random(shape) > 0.7, rng.integers(0, 256, shape, dtype=np.uint8),
                  rng.random(shape + (3,), dtype=np.float32)):
            for k in range(-1, 6):
                turned = photo._rotated(a, k)
                assert turned.dtype == a.dtype and turned.flags.c_contiguous
                assert np.array_equal(turned, np.rot90(a, -k))
        for d in (rng.random(shape, dtype=np.float32) * 0.1, _paper(shape, 0.01, 3)):
            sample, med, noise = photo._paper_level(d)
            strided = d[::3, ::3]
            assert med == float(np.median(strided))
            assert noise == float(np.median(np.abs(strided - med))) * 1.4826 + 1e-4
            assert float(np.percentile(sample, 99.7, overwrite_input=True)) == \
                float(np.percentile(strided, 99.7))
        flat = rng.random(shape + (3,), dtype=np.float32)
        assert np.array_equal(photo.print_darkness(flat), 1.0 - np.minimum(
            np.minimum(flat[..., 0], flat[..., 1]), flat[..., 2]))
        assert np.array_equal(photo.ink_darkness(flat), 1.0 - np.maximum(
            np.maximum(flat[..., 0], flat[..., 1]), flat[..., 2]))
        bw = (rng.random(shape) > 0.6).astype(np.uint8) * 255
        for mask in (bw, bw > 0, (bw > 0)[1::2, ::3], np.zeros(shape, bool)):
            assert np.array_equal(photo._nonzero_xy(mask), np.argwhere(mask)[:, ::-1])
    img = np.arange(256, dtype=np.uint8).reshape(16, 16)
    bgr = cv2.merge([img, img[::-1], img.T])
    warped = photo._warp(bgr, np.eye(3), (16, 16))
    plain = cv2.warpPerspective(bgr, sheet._continuous_to_opencv(np.eye(3)), (16, 16),
                                flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    assert warped.dtype == np.float32
    assert np.array_equal(warped, plain.astype(np.float32) / 255.0)


def test_flattening_bounds_are_numpys_maximum_and_minimum():
    """The flattening bounds the paper's brightness below and the result above by OpenCV's
    per-channel bounds: numpy's maximum and minimum of the same arrays, colour or grey,
    float32 or float64, with shadows darker than the bound."""
    rng = np.random.default_rng(6)
    for shape, dtype in (((120, 90, 3), np.float32), ((77, 131), np.float32),
                         ((64, 64, 3), np.float64)):
        light = np.linspace(0.0, 1.0, shape[1])[None, :] ** 3 * np.ones(shape[:2])
        bgr = (light[..., None] if len(shape) == 3 else light) * rng.uniform(0.3, 1.0, shape)
        bgr = bgr.astype(dtype)
        h, w = shape[:2]
        small = cv2.resize(bgr, (int(w * 0.25), int(h * 0.25)), interpolation=cv2.INTER_AREA)
        k = int(max(5, 0.03 * max(h, w) * 0.25 * 2.5)) | 1
        paper = cv2.morphologyEx(small, cv2.MORPH_CLOSE, np.ones((k, k), np.uint8),
                                 borderType=cv2.BORDER_REPLICATE)
        paper = cv2.resize(cv2.GaussianBlur(paper, (0, 0), 1.5), (w, h),
                           interpolation=cv2.INTER_LINEAR)
        assert (paper < 0.03).any() and (bgr / np.maximum(paper, 0.03) > 1).any()
        expected = np.minimum(bgr / np.maximum(paper, 0.03), 1.0)
        flat = photo.flatten(bgr)
        assert flat.dtype == expected.dtype and np.array_equal(flat, expected)
