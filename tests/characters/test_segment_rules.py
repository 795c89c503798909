"""The segmentation's rules one at a time, on inputs whose truth is known by construction:
strokes drawn along the data's medians (where each stroke is), a stroke erased or added, a
dry-pen gap cut into a stroke, hand-made skeletons, image files written here. Each test is one
writing or less, so that they run in a few seconds together (and a mutation run stops early)."""

from __future__ import annotations

import errno

import cv2
import numpy as np
import pytest
from PIL import Image

from teachingbot_cli import dtw
from teachingbot_cli.characters import segment
from teachingbot_cli.characters.config import SegmentationConfig
from teachingbot_cli.characters.segment import (
    StrokeStatus,
    extract_writing,
    to_grey,
)
from teachingbot_cli.errors import DataError

CFG = SegmentationConfig()


def draw(ref, strokes=None, width: int = 6, size: int = 128, gap=None) -> np.ndarray:
    """The reference's medians (all, or the listed strokes) drawn as pen lines ``width`` px
    wide (at S = 128) on white paper of ``size`` px; ``gap`` = (u0, u1) cuts the ink between
    those columns (in S = 128 pixels)."""
    img = np.full((size, size), 255, np.uint8)
    f = size / 128
    for k, m in enumerate(ref.medians_px):
        if strokes is not None and k not in strokes:
            continue
        pts = np.round((m * f - 0.5) * 16).astype(np.int32)
        cv2.polylines(img, [pts.reshape(-1, 1, 2)], False, 0, max(int(width * f), 1),
                      cv2.LINE_AA, shift=4)
    if gap is not None:
        img[:, int(gap[0] * f):int(gap[1] * f)] = 255
    return img


def mean_step(a: np.ndarray, b: np.ndarray) -> float:
    return dtw.align(a, b).mean_step


# --------------------------------------------------------------------- whole writings

@pytest.mark.parametrize("c", ["口", "木", "二", "乙"])
def test_drawn_strokes_are_found_where_they_were_drawn(refs, c):
    ref = refs[c]
    img = draw(ref)
    w = extract_writing(img, ref)
    assert w.ok and w.status == "ok" and not w.no_ink, w.statuses
    assert w.waypoints.counts == ref.counts and w.waypoints.unit == "px"
    assert all(s.status == "found" and s.score >= CFG.found_score and s.reason == ""
               for s in w.statuses)
    for got, median in zip(w.waypoints, ref.medians_px, strict=True):
        assert mean_step(got, median) < 1.5
        # stroke direction is the reference's: waypoint 0 at the median's start
        assert np.linalg.norm(got[0] - median[0]) < 6.0
        assert np.linalg.norm(got[-1] - median[-1]) < 6.0
    assert w.unexplained_px == 0.0 and w.issues == ()
    # a 128 px image in the box frame is the box: input pixels are normalised pixels
    np.testing.assert_allclose(w.transform, [[1, 0, 0], [0, 1, 0]])
    np.testing.assert_allclose(w.pixel_to_box, [[1, 0, 0], [0, 1, 0], [0, 0, 1]])
    np.testing.assert_allclose(w.registration[:, :2], np.eye(2), atol=0.05)
    np.testing.assert_allclose(w.registration[:, 2], 0.0, atol=3.0)
    ink = img <= 128
    assert w.normalised_image.shape == (128, 128) and w.normalised_image.dtype == np.uint8
    assert np.mean((w.normalised_image < 128) == ink) > 0.99
    assert w.binarisation == "otsu" and w.frame == "box"


def test_a_writing_on_a_larger_page_is_placed_onto_the_reference_ink_box(refs):
    """frame 'ink': the ink's box (half size, off centre on a 300 × 400 page) is scaled (aspect
    kept) and centred onto the reference's ink box; the transform maps the page back."""
    ref = refs["口"]
    page = np.full((400, 300), 255, np.uint8)
    small = cv2.resize(draw(ref, width=8), (64, 64), interpolation=cv2.INTER_AREA)
    page[200:264, 40:104] = small
    w = extract_writing(page, ref, frame="ink")
    assert w.ok, w.statuses
    rows, cols = np.nonzero(page < 128)
    u0, u1, v0, v1 = cols.min(), cols.max() + 1, rows.min(), rows.max() + 1
    r0, q0, r1, q1 = ref.ink_bbox()
    s = min((r1 - r0) / (u1 - u0), (q1 - q0) / (v1 - v0))
    assert w.transform[0, 0] == pytest.approx(s, rel=0.05)
    assert w.transform[1, 1] == w.transform[0, 0]
    assert w.transform[0, 1] == w.transform[1, 0] == 0.0
    centre = w.transform[:, :2] @ [(u0 + u1) / 2, (v0 + v1) / 2] + w.transform[:, 2]
    np.testing.assert_allclose(centre, [(r0 + r1) / 2, (q0 + q1) / 2], atol=1.5)
    truth = [m / 2 + [40, 200] for m in ref.medians_px]  # the medians as placed on the page
    for got, t in zip(w.waypoints, truth, strict=True):
        on_page = (got - w.transform[:, 2]) / w.transform[0, 0]
        assert mean_step(on_page, t) < 1.5


@pytest.mark.parametrize("c, erased", [("木", 3), ("十", 0), ("十", 1), ("二", 0), ("目", 2)])
def test_an_erased_stroke_is_missing_and_the_others_are_found(refs, c, erased):
    ref = refs[c]
    keep = [k for k in range(ref.n_strokes) if k != erased]
    w = extract_writing(draw(ref, keep), ref)
    assert w.status == "incomplete" and not w.ok
    s = w.statuses[erased]
    assert s.status == "missing" and s.score < CFG.doubtful_score and s.reason
    assert np.isnan(w.waypoints[erased]).all() and len(w.waypoints[erased]) == ref.counts[erased]
    for k in keep:
        assert w.statuses[k].status == "found", (k, w.statuses[k])
        assert mean_step(w.waypoints[k], ref.medians_px[k]) < 2.5


def test_an_extra_bar_is_unexplained_ink_next_to_the_nearest_stroke(refs):
    """A 40 px bar drawn in the empty top-left corner of 十: 41 px of skeleton (its length, the
    ends thinned back and one pixel more) belong to no stroke; the stroke nearest to it (the
    vertical, stroke 2) is doubtful for it, the other is found."""
    ref = refs["十"]
    img = draw(ref)
    cv2.line(img, (6, 14), (46, 14), 0, 6, cv2.LINE_AA)
    w = extract_writing(img, ref)
    assert w.status == "doubtful" and not w.ok
    assert w.unexplained_px == pytest.approx(41.0, abs=4.0)
    assert w.issues == (f"{w.unexplained_px:.0f} px of ink near stroke 2 belong to no stroke "
                        "(an extra stroke?)",)
    assert w.statuses[0] == StrokeStatus("found", 1.0)
    assert w.statuses[1].status == "doubtful" and w.statuses[1].reason == segment.EXTRA_NEXT_TO
    assert w.statuses[1].score == pytest.approx(CFG.found_score - 1e-3)


def _coverage(img):
    grey = to_grey(img)
    b = segment.binarise_ink(grey, CFG)
    return segment.normalise(b.ink, 128, "box")


def test_a_dry_pen_gap_is_bridged_only_when_asked(refs):
    """一 with 4 px of ink missing in its middle: unbridged, the path covers one half and the
    other half is unexplained ink; bridged (gaps up to 12 px), the stroke is whole again."""
    ref = refs["一"]
    cov, tr = _coverage(draw(ref, gap=(62, 66)))
    plain = segment.segment_coverage(cov, ref, CFG, "box", "otsu", tr)
    assert plain.statuses[0].status == "doubtful" and plain.issues
    bridged = segment.segment_coverage(cov, ref, CFG, "box", "otsu", tr, 12.0)
    assert bridged.ok, bridged.statuses
    assert mean_step(bridged.waypoints[0], ref.medians_px[0]) < 1.5
    assert np.linalg.norm(bridged.waypoints[0][0] - ref.medians_px[0][0]) < 4.0


def test_thin_pen_lines_on_a_large_scan_are_thickened_before_down_sampling(refs):
    """A 1024 px scan with 2 px pen lines (a quarter pixel at S = 128) averages down to grey
    coverage below ½ unless the lines are first made about 2 px wide at S."""
    ref = refs["口"]
    img = draw(ref, width=0.25, size=1024)
    grey = to_grey(img)
    ink = segment.binarise_ink(grey, CFG).ink
    assert segment._line_width(ink) / 8 < 1.0  # the lines as scanned: under a pixel at S
    cov, tr = segment.normalise(ink, 128, "box")
    np.testing.assert_allclose(tr, [[0.125, 0, 0], [0, 0.125, 0]])
    assert segment._line_width(cov >= 0.5) >= segment.MIN_LINE_WIDTH_PX - 0.5
    w = extract_writing(img, ref)
    assert w.ok, w.statuses
    for got, median in zip(w.waypoints, ref.medians_px, strict=True):
        assert mean_step(got, median) < 1.5


# --------------------------------------------------------------------- reading a file

def _png(width: int, height: int) -> bytes:
    """A white grey PNG of width × height pixels (few rows: it is written whole)."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data)))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr)
            + chunk(b"IDAT", zlib.compress((b"\x00" + b"\xff" * width) * height)) + chunk(b"IEND", b""))


def _encoded(image: np.ndarray, ext: str = ".png") -> bytes:
    ok, buf = cv2.imencode(ext, image)
    assert ok
    return buf.tobytes()


def test_an_image_is_read_as_stored(tmp_path):
    """16-bit depth and the alpha channel are kept (the caller composites and scales)."""
    bgra = np.zeros((20, 30, 4), np.uint16)
    bgra[..., 0] = 1000
    bgra[..., 3] = 65535
    bgra[5, 7] = (1, 2, 3, 4)
    path = tmp_path / "deep.png"
    path.write_bytes(_encoded(bgra))
    got = segment.read_image(path)
    assert got.dtype == np.uint16 and got.shape == (20, 30, 4)
    np.testing.assert_array_equal(got, bgra)
    one = tmp_path / "one.png"
    one.write_bytes(_encoded(np.zeros((1, 1), np.uint8)))
    assert segment.read_image(one).shape == (1, 1)


def test_reading_leaves_opencv_s_log_level_and_pillow_s_bound_as_they_were(tmp_path):
    log = cv2.utils.logging
    before = log.getLogLevel()
    bound = Image.MAX_IMAGE_PIXELS
    good, bad = tmp_path / "good.png", tmp_path / "bad.png"
    good.write_bytes(_encoded(np.full((16, 16), 200, np.uint8)))
    bad.write_bytes(_encoded(np.full((64, 64), 200, np.uint8))[:60])  # header, no pixels
    try:
        log.setLogLevel(log.LOG_LEVEL_ERROR)
        segment.read_image(good)
        assert log.getLogLevel() == log.LOG_LEVEL_ERROR
        with pytest.raises(DataError):
            segment.read_image(bad)
        assert log.getLogLevel() == log.LOG_LEVEL_ERROR
    finally:
        log.setLogLevel(before)
    assert segment.image_header(good) == ("PNG", 16, 16)
    assert Image.MAX_IMAGE_PIXELS == bound


def _message(path, **kw) -> str:
    with pytest.raises(DataError) as e:
        segment.read_image(path, **kw)
    return str(e.value)


DECODE = "cannot be decoded (expected PNG, JPEG, TIFF, BMP, …)"


def test_files_that_are_no_image_are_named_and_said_why(tmp_path):
    missing = tmp_path / "nothing.png"
    assert _message(missing) == f"{missing}: file not found"
    assert _message(tmp_path) == f"{tmp_path}: is a directory, expected an image file"
    empty = tmp_path / "empty.png"
    empty.write_bytes(b"")
    assert _message(empty) == (f"{empty}: the file is empty, expected an image "
                               "(PNG, JPEG, TIFF, …)")
    text = tmp_path / "notes.txt"
    text.write_text("not a picture")
    assert _message(text) == f"{text}: not an image file: {DECODE}"
    broken = tmp_path / "BROKEN.PNG"  # an image's suffix, any case: a damaged image
    broken.write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    assert _message(broken) == f"{broken}: a corrupt or truncated image: {DECODE}"
    # a header Pillow reads, pixel data OpenCV cannot decode
    data = _encoded(np.full((64, 64), 200, np.uint8))[:60]
    cut = tmp_path / "cut.jpeg.png"
    cut.write_bytes(data)
    assert _message(cut) == f"{cut}: a corrupt or truncated image: {DECODE}"
    cut_other = tmp_path / "cut.bin"
    cut_other.write_bytes(data)
    assert _message(cut_other) == f"{cut_other}: not an image file: {DECODE}"


def test_a_decoder_failure_is_a_one_line_error(tmp_path, monkeypatch):
    path = tmp_path / "x.png"
    path.write_bytes(_encoded(np.full((16, 16), 200, np.uint8)))

    def fail(*_a, **_k):
        raise cv2.error("decoder failed")

    monkeypatch.setattr(cv2, "imdecode", fail)
    assert _message(path) == f"{path}: a corrupt or truncated image: {DECODE}"


@pytest.mark.parametrize("where", ["size", "read"])
def test_an_unreadable_file_says_so(tmp_path, monkeypatch, where):
    path = tmp_path / "locked.png"
    path.write_bytes(_encoded(np.full((16, 16), 200, np.uint8)))

    def refuse(*_a, **_k):
        raise OSError(errno.EACCES, "Permission denied")

    if where == "size":
        monkeypatch.setattr(segment.os.path, "getsize", refuse)
    else:
        monkeypatch.setattr(np, "fromfile", refuse)
    assert _message(path) == f"{path}: cannot be read (Permission denied)"


def test_the_size_bounds_are_inclusive_and_their_figures_rounded(tmp_path):
    """A file of exactly ``max_bytes`` and a picture of exactly ``max_pixels`` are read; one
    byte or pixel more is refused with the sizes in MB / megapixels (10⁶), rounded."""
    path = tmp_path / "big.png"
    with open(path, "wb") as f:
        f.write(_encoded(np.full((4, 4), 200, np.uint8)))
        f.truncate(3_500_001)
    assert segment.read_image(path, max_bytes=3_500_001).shape == (4, 4)
    assert _message(path, max_bytes=2_500_001) == (
        f"{path}: the file has 4 MB, more than the 3 MB an image may have: save it "
        "compressed (PNG or JPEG) or scaled down")
    wide = tmp_path / "wide.png"
    wide.write_bytes(_png(833_334, 3))  # 2.500002 megapixels
    assert segment.read_image(wide, max_pixels=2_500_002).shape == (3, 833_334)
    assert _message(wide, max_pixels=1_500_001) == (
        f"{wide}: the PNG declares 833334 × 3 pixels (3 megapixels), more than the 2 "
        "megapixels an image may have: scale it down (the character box needs only a few "
        "hundred pixels a side)")
