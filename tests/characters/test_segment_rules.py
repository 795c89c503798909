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
from teachingbot_cli.characters import segment, skeleton
from teachingbot_cli.characters.config import SegmentationConfig
from teachingbot_cli.characters.segment import (
    ExtractedWriting,
    StrokeStatus,
    extract_writing,
    to_grey,
)
from teachingbot_cli.characters.types import Waypoints
from teachingbot_cli.errors import DataError
from tests.characters.conftest import random_lines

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
    assert w.char == c and w.waypoints.counts == ref.counts and w.waypoints.unit == "px"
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


def test_reading_leaves_opencv_s_log_level_and_pillow_s_bound_as_they_were(tmp_path,
                                                                         monkeypatch):
    log = cv2.utils.logging
    before = log.getLogLevel()
    bound = 12_345_678
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", bound)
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


# --------------------------------------------------------------------- grey levels

def test_grey_levels_of_every_supported_type_and_layout():
    u8 = np.array([[0, 51, 255]] * 8 * 3, np.uint8).reshape(8, 9)
    np.testing.assert_allclose(to_grey(u8), u8 / 255.0, atol=1e-6)
    u16 = (u8.astype(np.uint16) * 257)
    np.testing.assert_allclose(to_grey(u16), u8 / 255.0, atol=1e-6)
    np.testing.assert_array_equal(to_grey(u8 > 100), (u8 > 100).astype(np.float32))
    f = u8 / 255.0
    np.testing.assert_allclose(to_grey(f), f, atol=1e-6)
    np.testing.assert_allclose(to_grey(u8[..., None]), u8 / 255.0, atol=1e-6)
    # BGR: ITU-R 601 luma, blue weighing least
    bgr = np.zeros((8, 8, 3), np.uint8)
    bgr[0, :, 0] = 255
    bgr[1, :, 1] = 255
    bgr[2, :, 2] = 255
    g = to_grey(bgr)
    np.testing.assert_allclose(g[:3, 0], [0.114, 0.587, 0.299], atol=1e-6)
    # BGRA and grey + alpha: transparent is paper, half transparent is halfway to it
    bgra = np.zeros((8, 8, 4), np.uint8)
    bgra[..., 3] = [[0, 255, 128, 255, 0, 255, 0, 255]] * 8
    np.testing.assert_allclose(to_grey(bgra)[0, :3], [1.0, 0.0, 1 - 128 / 255], atol=1e-6)
    ga = np.zeros((8, 8, 2), np.uint8)
    ga[..., 0] = 100
    ga[..., 1] = [[0, 255, 51, 255, 0, 255, 0, 255]] * 8
    np.testing.assert_allclose(to_grey(ga)[0, :3],
                               [1.0, 100 / 255, 0.2 * 100 / 255 + 0.8], atol=1e-6)
    out = to_grey(np.asfortranarray(u8))
    assert out.dtype == np.float32 and out.flags.c_contiguous and out.shape == (8, 9)


@pytest.mark.parametrize("image, message", [
    (np.zeros(64, np.uint8), "an image must be H×W or H×W×C, got shape (64,)"),
    (np.zeros((0, 9), np.uint8), "an image must be H×W or H×W×C, got shape (0, 9)"),
    (np.zeros((2, 8, 8, 1), np.uint8), "an image must be H×W or H×W×C, got shape (2, 8, 8, 1)"),
    (np.full((8, 8), np.nan), "a float image must hold values in [0, 1]"),
    (np.full((8, 8), -0.1), "a float image must hold values in [0, 1]"),
    (np.full((8, 8), 1.1), "a float image must hold values in [0, 1]"),
    (np.zeros((8, 8), np.int32), "unsupported image type int32: use 8- or 16-bit images"),
    (np.zeros((8, 8, 5), np.uint8), "an image with 5 channels is not grey, BGR or BGRA"),
    (np.zeros((7, 100), np.uint8), "the image is 100×7 pixels: too small to hold a character"),
    (np.zeros((100, 7), np.uint8), "the image is 7×100 pixels: too small to hold a character"),
])
def test_images_to_grey_refuses_say_what(image, message):
    with pytest.raises(DataError) as e:
        to_grey(image)
    assert str(e.value) == message


def test_float_images_at_the_ends_of_the_range_and_the_smallest_side_are_accepted():
    assert to_grey(np.zeros((8, 8))).max() == 0.0
    assert to_grey(np.ones((8, 8))).min() == 1.0
    assert to_grey(np.zeros((8, 8), np.uint8)).shape == (8, 8)
    half = to_grey(np.full((8, 8), 0.5, np.float32))
    assert half.dtype == np.float32 and (half == 0.5).all()


# --------------------------------------------------------------------- results

def _writing(statuses, issues=(), no_ink=False, homography=None, unexplained=0.0):
    strokes = tuple(np.full((3, 2), np.nan) if s.status == "missing"
                    else np.array([[1.0, 2.0], [3.123456, 4.0], [5.0, 6.0]]) for s in statuses)
    third = np.array([[1 / 3, 0.0, 2.0], [0.0, 1 / 3, -1.0]])
    return ExtractedWriting("口", Waypoints(strokes, "px"), tuple(statuses),
                            np.zeros((8, 8), np.uint8), "ink", "adaptive", third, np.eye(2, 3),
                            unexplained, tuple(issues), no_ink, homography, {"sheet": 1})


def test_a_writing_as_json_holds_every_field_rounded():
    w = _writing([StrokeStatus("found", 0.987654), StrokeStatus("doubtful", 0.123456, "why"),
                  StrokeStatus("missing", 0.0, "gone")], issues=["extra"], unexplained=12.3456)
    assert w.as_dict() == {
        "char": "口", "status": "incomplete", "ok": False, "frame": "ink",
        "binarisation": "adaptive",
        "pixel_to_box": [[0.333333333, 0.0, 2.0], [0.0, 0.333333333, -1.0], [0.0, 0.0, 1.0]],
        "detection": {"sheet": 1}, "unexplained_px": 12.35, "issues": ["extra"],
        "strokes": [
            {"status": "found", "score": 0.9877, "reason": "", "n_waypoints": 3,
             "waypoints_px": [[1.0, 2.0], [3.123, 4.0], [5.0, 6.0]]},
            {"status": "doubtful", "score": 0.1235, "reason": "why", "n_waypoints": 3,
             "waypoints_px": [[1.0, 2.0], [3.123, 4.0], [5.0, 6.0]]},
            {"status": "missing", "score": 0.0, "reason": "gone", "n_waypoints": 3,
             "waypoints_px": None},
        ],
    }


def test_a_writing_whose_statuses_and_waypoints_disagree_is_not_written_out_cut_short():
    w = _writing([FOUND, FOUND])
    bad = ExtractedWriting("口", Waypoints(w.waypoints.strokes[:1], "px"), w.statuses,
                           w.normalised_image, "ink", "adaptive", w.transform, w.registration,
                           0.0)
    with pytest.raises(ValueError):
        bad.as_dict()


def test_a_writing_s_status():
    found, doubtful = StrokeStatus("found", 1.0), StrokeStatus("doubtful", 0.5, "x")
    missing = StrokeStatus("missing", 0.0, "x")
    assert _writing([found, found]).status == "ok" and _writing([found, found]).ok
    assert _writing([found, doubtful]).status == "doubtful"
    assert _writing([found, doubtful, missing]).status == "incomplete"
    issue = _writing([found, found], issues=["extra ink"])
    assert issue.status == "doubtful" and not issue.ok
    blank = _writing([found], no_ink=True)
    assert blank.status == "no_ink" and not blank.ok
    h = np.array([[2.0, 0, 1], [0, 2.0, 1], [0.001, 0, 1]])
    np.testing.assert_array_equal(_writing([found], homography=h).pixel_to_box, h)


@pytest.mark.parametrize("name, why", [("white", "the image holds no ink"),
                                       ("specks", "the page holds only specks, no writing")])
def test_a_blank_page_says_why_in_its_frame(refs, name, why):
    page = np.full((400, 400), 255, np.uint8)
    if name == "specks":
        for u, v in ((40, 50), (300, 120), (200, 330)):
            cv2.circle(page, (u, v), 1, 40, -1)
    w = extract_writing(page, refs["口"], frame="ink")
    assert w.no_ink and w.frame == "ink"
    assert w.statuses[0].reason.startswith(f"no ink: {why}; if the participant wrote")


def test_a_page_without_writing_has_every_stroke_missing_and_says_why(refs):
    ref = refs["口"]
    h = np.diag([2.0, 2.0, 1.0])
    w = segment.no_ink_writing(ref, "ink", "nothing here", {"sheet": "A"}, h)
    reason = ("no ink: nothing here; if the participant wrote, retake the picture with the "
              "writing dark and in view, otherwise record the writing as not done")
    assert w.char == "口" and w.frame == "ink" and w.binarisation == "none"
    assert w.statuses == (StrokeStatus("missing", 0.0, reason),) * 3
    assert w.issues == (reason,) and w.no_ink and w.unexplained_px == 0.0
    assert w.waypoints.unit == "px" and w.waypoints.counts == ref.counts
    assert all(np.isnan(s).all() and s.dtype == float for s in w.waypoints)
    np.testing.assert_array_equal(w.transform, np.eye(2, 3))
    np.testing.assert_array_equal(w.registration, np.eye(2, 3))
    assert w.normalised_image.dtype == np.uint8 and w.normalised_image.shape == (128, 128)
    assert (w.normalised_image == 255).all()
    assert w.pixel_to_box is h and w.detection == {"sheet": "A"}
    plain = segment.no_ink_writing(ref, "box", "x")
    assert plain.detection == {} and plain.homography is None
    np.testing.assert_array_equal(plain.pixel_to_box, np.eye(3))
    assert plain.as_dict()["strokes"][0]["waypoints_px"] is None


# --------------------------------------------------------------------- dry-pen gaps

def _graph(pixels, shape=(48, 64)):
    img = np.zeros(shape, bool)
    for r, c in pixels:
        img[r, c] = True
    return skeleton.skeleton_graph(img)


def _row(r, c0, c1):
    return [(r, c) for c in range(c0, c1 + 1)]


def _node(graph, r, c):
    return int(np.flatnonzero((graph.rc[:, 0] == r) & (graph.rc[:, 1] == c))[0])


def _edges(graph):
    """{(i, j): length} of every edge i → j of a skeleton graph."""
    adj = graph.adjacency
    return {(int(i), int(j)): float(w) for i, j, w in zip(adj.rows, adj.indices, adj.data,
                                                          strict=True)}


def _added(before, after):
    """The edges a bridging added: {(i, j): length} with i < j."""
    old = _edges(before)
    new = _edges(after)
    assert all(new[e] == w for e, w in old.items())
    return {e: w for e, w in new.items() if e[0] < e[1] and e not in old}


def test_facing_ends_across_a_gap_are_joined_by_an_edge_of_twice_its_length():
    g = _graph(_row(20, 10, 29) + _row(20, 37, 55))  # an 8 px gap between cols 29 and 37
    pair = tuple(sorted((_node(g, 20, 29), _node(g, 20, 37))))
    for max_px in (8.0, 10.0):
        b = segment.bridge_gaps(g, max_px)
        assert _added(g, b) == {pair: 2 * 8.0}
        edges = _edges(b)
        assert edges == {(j, i): w for (i, j), w in edges.items()}
        np.testing.assert_array_equal(b.rc, g.rc)
        assert b.shape == g.shape
    assert _added(g, segment.bridge_gaps(g, 7.9)) == {}


def test_a_gap_is_bridged_to_the_nearest_node_the_end_faces():
    """From the end at (20, 29), heading +u: a pixel 45° off (nearer) and one 27° off."""
    g = _graph(_row(20, 10, 29) + [(24, 33), (23, 35)])
    end, off45, off27 = _node(g, 20, 29), _node(g, 24, 33), _node(g, 23, 35)
    assert _added(g, segment.bridge_gaps(g, 10.0)) == {
        (min(end, off27), max(end, off27)): pytest.approx(2 * np.hypot(6, 3))}
    assert _added(g, segment.bridge_gaps(g, 10.0, max_turn_deg=50.0)) == {
        (min(end, off45), max(end, off45)): pytest.approx(2 * np.hypot(4, 4))}
    assert _added(g, segment.bridge_gaps(g, 6.0, max_turn_deg=50.0)) == {
        (min(end, off45), max(end, off45)): pytest.approx(2 * np.hypot(4, 4))}
    assert _added(g, segment.bridge_gaps(g, 5.0, max_turn_deg=50.0)) == {}


def test_an_end_facing_its_own_stroke_is_not_bridged():
    """A hook whose end points back at its own top bar, 12 px away: one piece, no gap."""
    hook = (_row(10, 10, 40) + [(r, 10) for r in range(11, 31)] + _row(30, 11, 40)
            + [(r, 40) for r in range(22, 30)])
    g = _graph(hook)
    assert _added(g, segment.bridge_gaps(g, 16.0)) == {}


def test_graphs_without_gaps_to_bridge_come_back_unchanged():
    single = _graph([(5, 5)])
    assert segment.bridge_gaps(single, 10.0) is single
    ring = _graph([(10, 10), (10, 11), (10, 12), (11, 13), (12, 12), (12, 11), (12, 10),
                   (11, 9)])
    assert segment.bridge_gaps(ring, 10.0) is ring
    lone = _graph(_row(20, 10, 29))
    assert _added(lone, segment.bridge_gaps(lone, 30.0)) == {}


def test_the_facing_cone_is_35_degrees_wide_and_includes_straight_ahead():
    g = _graph(_row(20, 10, 29) + [(25, 36)])  # 35.5° off the end's heading
    assert _added(g, segment.bridge_gaps(g, 10.0)) == {}
    assert len(_added(g, segment.bridge_gaps(g, 10.0, max_turn_deg=36.0))) == 1
    line = _graph(_row(20, 10, 29) + [(20, 37)])
    assert len(_added(line, segment.bridge_gaps(line, 10.0, max_turn_deg=0.0))) == 1


def test_the_end_s_heading_is_taken_over_its_last_4_px():
    """A stroke rising diagonally, then running level for its last 4 (or 3) px, and a pixel
    34° below its level heading: from a level last 4 px it is in the 35° cone; a heading
    taken over more of the stroke (or, with 3 level px, over 4 px) tilts up and misses it."""
    rise = [(30 - i, 10 + i) for i in range(9)]  # (30, 10) … (22, 18)
    four = _graph(rise + [(22, 19), (22, 20), (22, 21), (22, 22), (26, 28)])
    assert len(_added(four, segment.bridge_gaps(four, 10.0))) == 1
    three = _graph(rise + [(22, 19), (22, 20), (22, 21), (26, 27)])
    assert _added(three, segment.bridge_gaps(three, 10.0)) == {}


def test_short_pieces_single_ends_and_the_first_node_are_bridged_too():
    dash = _graph([(20, 11), (20, 12), (20, 16)])  # a 2 px dash, then a dot (no free end)
    assert _added(dash, segment.bridge_gaps(dash, 6.0)) == {
        (_node(dash, 20, 12), _node(dash, 20, 16)): 8.0}
    # a loop with a tail: one free end only
    ring = [(10, 10), (10, 11), (10, 12), (11, 13), (12, 12), (12, 11), (12, 10), (11, 9)]
    tailed = _graph(ring + _row(11, 14, 20) + [(11, 25)])
    assert len(_added(tailed, segment.bridge_gaps(tailed, 6.0))) == 1
    # the end is node 0 (the first pixel in row order), the pixel it faces comes later
    first = _graph(_row(10, 10, 29) + [(12, 4)])
    assert _node(first, 10, 10) == 0
    assert _added(first, segment.bridge_gaps(first, 8.0)) == {
        (0, _node(first, 12, 4)): pytest.approx(2 * np.hypot(6, 2))}


# --------------------------------------------------------------------- binarising, normalising

def _bars(shape=(128, 128), ink=0, paper=255, width=6):
    img = np.full(shape, paper, np.uint8)
    for v in (30, 60, 90):
        img[v:v + width, 20:108] = ink
    return img


def test_an_evenly_lit_page_is_thresholded_by_otsu_with_its_contrast():
    img = _bars(ink=51, paper=230)
    b = segment.binarise_ink(to_grey(img), CFG)
    assert b.method == "otsu"
    np.testing.assert_array_equal(b.ink, img < 128)
    assert b.contrast == pytest.approx(1 - 51 / 230, abs=0.01)
    assert b.lighting_spread == pytest.approx(0.0, abs=0.01)


def test_otsu_s_class_means_and_the_missing_class_of_a_page_of_one_grey():
    two = np.full((9, 9), 0.8, np.float32)  # an odd number of pixels
    two[:3] = 0.2
    assert segment._otsu(two) == (pytest.approx(0.2), pytest.approx(0.2), pytest.approx(0.8))
    # one grey: no pixel is above the threshold (0) but black; no dark class but for black,
    # taken as black ink on that paper, or black paper (1) under black
    assert segment._otsu(np.full((8, 8), 0.5, np.float32)) == (0.0, 0.0, pytest.approx(128 / 255))
    assert segment._otsu(np.zeros((8, 8), np.float32)) == (0.0, 0.0, 1.0)
    odd = _bars(shape=(127, 127), ink=51, paper=230)
    np.testing.assert_array_equal(segment.binarise_ink(to_grey(odd), CFG).ink, odd < 128)


def test_a_page_lit_from_one_side_is_thresholded_against_its_paper():
    light = np.linspace(0.45, 1.0, 128)[None, :]
    img = np.round(_bars() * light).astype(np.uint8)  # paper 115 … 255, ink 0
    grey = to_grey(img)
    b = segment.binarise_ink(grey, CFG)
    assert b.method == "adaptive"
    np.testing.assert_array_equal(b.ink, _bars() == 0)
    assert b.contrast == pytest.approx(1.0, abs=0.05)
    spread = b.lighting_spread
    assert 0.4 < spread < 0.6  # the paper spans 0.45 … 1.0 of white, the ink contrast ~1
    # the same page, allowed more unevenness than it has, is thresholded globally
    lenient = SegmentationConfig(uneven_lighting=spread + 0.01)
    assert segment.binarise_ink(grey, lenient).method == "otsu"
    assert segment.binarise_ink(grey, SegmentationConfig(uneven_lighting=spread - 0.01)
                                ).method == "adaptive"
    assert segment.binarise_ink(grey, SegmentationConfig(uneven_lighting=spread)).method \
        == "otsu"  # adaptive only beyond the bound


def test_the_lighting_spread_is_the_paper_s_1_to_99_percentile_range_over_the_contrast():
    light = np.linspace(0.45, 1.0, 128)[None, :]
    img = np.round(_bars(ink=51) * light).astype(np.uint8)
    grey = to_grey(img)
    b = segment.binarise_ink(grey, CFG)
    assert 0.7 < b.contrast < 0.9
    paper = segment._paper_brightness(grey)
    spread = (np.percentile(paper, 99) - np.percentile(paper, 1)) / b.contrast
    assert b.lighting_spread == pytest.approx(spread, rel=1e-6)
    # a contrast just at the bound holds ink
    assert segment.binarise_ink(grey, SegmentationConfig(min_contrast=b.contrast)).ink.any()


def test_specks_are_dropped_by_their_share_of_all_ink():
    img = _bars()
    img[10, 10] = 0  # 1 px: under 0.5 % of the ~1600 px of ink
    img[115:118, 10:13] = 0  # 9 px: over it
    b = segment.binarise_ink(to_grey(img), CFG)
    assert not b.ink[10, 10] and b.ink[115:118, 10:13].all()
    kept_all = segment.binarise_ink(to_grey(img), SegmentationConfig(speck_fraction=0.0))
    assert kept_all.ink[10, 10]
    share = 9 / int((img == 0).sum())
    at = segment.binarise_ink(to_grey(img), SegmentationConfig(speck_fraction=share))
    assert at.ink[115:118, 10:13].all()  # a blob of exactly the share is kept


def test_too_little_contrast_is_no_ink_and_too_much_ink_an_error():
    faint = _bars(ink=185, paper=205)  # contrast 1 − 185/205 ≈ 0.10
    with pytest.raises(segment.NoInk) as e:
        segment.binarise_ink(to_grey(faint), CFG)
    assert str(e.value) == "the image holds no ink (contrast 0.10 < 0.15)"
    assert segment.binarise_ink(to_grey(faint), SegmentationConfig(min_contrast=0.09)).ink.any()
    dark = np.zeros((64, 64), np.uint8)
    dark[:, 40:] = 255  # 62.5 % ink
    with pytest.raises(DataError) as e:
        segment.binarise_ink(to_grey(dark), CFG)
    assert str(e.value) == ("more than half of the image is ink: expected dark writing on "
                            "light paper (is the image inverted or badly exposed?)")
    half = np.zeros((64, 64), np.uint8)
    half[:, 32:] = 255
    assert segment.binarise_ink(to_grey(half), CFG).ink.mean() == 0.5


def test_the_mean_line_width_of_a_band():
    band = np.zeros((64, 64), bool)
    band[20:30, 5:60] = True  # 10 px wide
    assert segment._line_width(band) == pytest.approx(10.0, rel=0.15)
    assert segment._line_width(np.zeros((8, 8), bool)) == 0.0


def test_a_box_image_may_be_up_to_10_percent_off_square():
    ink = np.zeros((100, 109), bool)
    ink[40:60, 20:90] = True
    cov, tr = segment.normalise(ink, 128, "box")
    np.testing.assert_allclose(tr, [[128 / 109, 0, 0], [0, 1.28, 0]])
    assert segment.normalise(ink.T.copy(), 128, "box")[1][0, 0] == pytest.approx(1.28)
    for h, w in ((100, 110), (110, 100), (1000, 1100)):  # exactly 10 % off: still a box
        assert segment.normalise(np.zeros((h, w), bool), 128, "box")[1][0, 0] == 128 / w
    for h, w in ((100, 111), (111, 100)):  # the same rule whichever side is the longer
        with pytest.raises(DataError) as e:
            segment.normalise(np.zeros((h, w), bool), 128, "box")
        assert str(e.value) == (f"the image is {w}×{h}: frame 'box' expects the square character "
                                "box (crop it to the box, or use frame 'ink' for a photo)")
    with pytest.raises(DataError) as e:
        segment.normalise(ink, 128, "page")
    assert str(e.value) == "unknown frame 'page': use 'box' or 'ink'"
    with pytest.raises(ValueError) as e:
        segment.normalise(ink, 128, "ink")
    assert str(e.value) == "frame 'ink' needs the reference's ink box"


def test_the_ink_frame_scales_the_ink_box_onto_the_reference_s_keeping_its_aspect():
    ink = np.zeros((200, 300), bool)
    ink[50:90, 100:180] = True  # 80 × 40 px
    ref_box = (20.0, 30.0, 100.0, 110.0)  # 80 × 80 px
    cov, tr = segment.normalise(ink, 128, "ink", ref_box)
    np.testing.assert_allclose(tr, [[1.0, 0, 60 - 140], [0, 1.0, 70 - 70]])
    rows, cols = np.nonzero(cov >= 0.5)
    assert (cols.min(), cols.max() + 1, rows.min(), rows.max() + 1) == (20, 100, 50, 90)
    tall = np.zeros((200, 300), bool)
    tall[20:180, 150:190] = True  # 40 × 160 px: the height decides
    _, tr = segment.normalise(tall, 128, "ink", ref_box)
    assert tr[0, 0] == tr[1, 1] == pytest.approx(0.5)
    dot = np.zeros((64, 64), bool)
    dot[10, 10] = True  # a single pixel's box counts as 1 px wide, not 0
    _, tr = segment.normalise(dot, 128, "ink", (60.0, 60.0, 61.0, 62.0))
    assert tr[0, 0] == pytest.approx(1.0)
    _, tr = segment.normalise(dot, 128, "ink", (60.0, 60.0, 62.0, 61.0))
    assert tr[0, 0] == pytest.approx(1.0)


def test_specks_only_is_decided_by_the_widest_blob_s_extent():
    img = np.zeros((100, 100), bool)
    img[10:13, 10:13] = True
    img[50, 50:55] = True  # 5 px wide
    assert segment.specks_only(img, 5.5)
    assert not segment.specks_only(img, 5.0)
    assert segment.specks_only(np.zeros((10, 10), bool), 1.0)


# --------------------------------------------------------------------- judging a stroke

def _line(u0, u1, v):
    n = int((u1 - u0) * 2) + 1
    return np.c_[np.linspace(u0, u1, n), np.full(n, float(v))]


FOUND = StrokeStatus("found", 1.0)


def _judged(found, registered, cfg=CFG):
    return segment._judge([FOUND] * len(found), found, registered, cfg)


def test_a_path_along_its_registered_stroke_is_found():
    assert _judged([_line(10, 50, 20)], [_line(10, 50, 20)]) == [FOUND]
    assert _judged([_line(10, 50, 25)], [_line(10, 50, 20)]) == [FOUND]  # 5 px: near


def test_a_path_covering_part_of_its_stroke_is_doubtful_for_low_coverage():
    """Found over u = 10 … 30 of a stroke over 10 … 50: the stroke is covered up to 6 px
    (the tolerance) past its end, 26 of 40 px = 65 %."""
    got = _judged([_line(10, 30, 20)], [_line(10, 50, 20)])
    assert got == [StrokeStatus(
        "doubtful", pytest.approx(0.65),
        f"covers only 65% of the registered reference stroke (low ink coverage): "
        f"{segment.LOW_COVER_DO}")]
    at_found = SegmentationConfig(found_score=0.65)
    assert _judged([_line(10, 30, 20)], [_line(10, 50, 20)], at_found)[0].status == "found"
    at_doubtful = SegmentationConfig(found_score=0.9, doubtful_score=0.65)
    assert _judged([_line(10, 30, 20)], [_line(10, 50, 20)], at_doubtful)[0].status \
        == "doubtful"
    below = SegmentationConfig(found_score=0.9, doubtful_score=0.66)
    assert _judged([_line(10, 30, 20)], [_line(10, 50, 20)], below)[0].status == "missing"


def test_a_path_away_from_its_stroke_is_missing_as_far():
    got = _judged([_line(10, 50, 27)], [_line(10, 50, 20)])  # 7 px off a 40 px stroke
    assert got == [StrokeStatus("missing", 0.0, "100% of its path is far from the registered "
                                f"reference stroke: {segment.FAR_DO}")]


def test_a_long_stroke_may_stray_15_percent_of_its_length():
    """100 px long: near is within 15 px (not the 6 px tolerance)."""
    assert _judged([_line(10, 110, 34)], [_line(10, 110, 20)]) == [FOUND]
    assert _judged([_line(10, 110, 36)], [_line(10, 110, 20)])[0].status == "missing"


def test_strokes_sharing_their_path_are_penalised_beyond_30_percent():
    """Two strokes 1 px apart over u = 30 … 50 of 40 px each: each path has ~53 % within
    1.5 px of the other's, the score is 1 − (0.53 − 0.3) / 0.7."""
    a, b = _line(10, 50, 20), _line(30, 70, 21)
    got = _judged([a, b], [a, b])
    shared = (50 - (30 - np.sqrt(1.5**2 - 1))) / 40
    for k, s in enumerate(got):
        assert s.status == "doubtful"
        assert s.score == pytest.approx(1 - (shared - 0.3) / 0.7, abs=0.02)
        assert s.reason == (f"shares {shared:.0%} of its path with stroke {2 - k}: "
                            f"{segment.SHARED_DO}")
    same = _judged([a, a.copy()], [a, a.copy()])
    assert [s.status for s in same] == ["missing", "missing"]
    assert same[0].reason.startswith("shares 100% of its path with stroke 2")
    # under 30 % shared costs nothing; 3 px apart is not shared
    assert _judged([_line(10, 50, 20), _line(40, 80, 21)],
                   [_line(10, 50, 20), _line(40, 80, 21)])[0] == FOUND
    assert _judged([a, _line(10, 50, 23)], [a, _line(10, 50, 23)]) == [FOUND, FOUND]


def test_a_stroke_without_a_path_keeps_its_status_and_the_next_is_judged():
    missing = StrokeStatus("missing", 0.0, segment.NO_INK_NEAR)
    got = segment._judge([missing, FOUND], [None, _line(10, 30, 20)],
                         [_line(10, 50, 20), _line(10, 50, 20)], CFG)
    assert got[0] == missing
    assert got[1].status == "doubtful" and got[1].score == pytest.approx(0.65)


def test_near_is_within_the_tolerance_and_shared_within_1_5_px_inclusive():
    """Paths sampled where their strokes are (same abscissae): 6 px off is still near, 1.5 px
    from another stroke is still shared."""
    ref = skeleton.resample(_line(10, 50, 20), 80)
    assert _judged([ref + [0, 6]], [ref]) == [FOUND]
    other = ref + [0, 1.5]
    assert [s.status for s in _judged([ref, other], [ref, other])] == ["missing", "missing"]


def test_a_path_shared_with_two_strokes_names_the_first():
    a = _line(10, 50, 20)
    got = _judged([a, a.copy(), a.copy()], [a, a, a])
    assert got[0].reason.startswith("shares 100% of its path with stroke 2:")
    assert got[2].reason.startswith("shares 100% of its path with stroke 1:")


def test_a_path_half_off_its_stroke_says_how_much_is_far():
    """Along the stroke over u = 10 … 30, then 15 px below it to u = 50: about half of the
    path is far, and that is its worst."""
    import re

    path = np.r_[_line(10, 30, 20), _line(30, 50, 35)]
    got = _judged([path], [_line(10, 50, 20)])[0]
    m = re.match(r"(\d+)% of its path is far from the registered reference stroke: ", got.reason)
    assert m and 40 <= int(m.group(1)) <= 60, got.reason


# --------------------------------------------------------------------- unexplained ink

MAIN = _row(20, 10, 49)


def _unexplained(pixels, radius=0.0, end_hooks=False, registered=None, gap_px=0.0):
    g = _graph(MAIN + pixels)
    found = [g.uv[[_node(g, r, c) for r, c in MAIN]]]
    registered = registered or [_line(10.5, 49.5, 20.5), _line(10.5, 49.5, 45.5)]
    return segment._unexplained(g, np.full(g.shape, radius, np.float32), found, registered,
                                CFG, end_hooks, gap_px)


def test_a_piece_of_skeleton_far_from_every_found_stroke_is_extra_ink():
    """A 20 px bar 15 px below the found stroke, nearer to stroke 2's registered place."""
    total, issues, near = _unexplained(_row(35, 10, 29))
    assert total == 20.0
    assert issues == ["20 px of ink near stroke 2 belong to no stroke (an extra stroke?)"]
    assert near == {1}
    total, issues, near = _unexplained(_row(35, 10, 29),
                                       registered=[_line(10.5, 49.5, 20.5),
                                                   _line(10.5, 49.5, 60.5)])
    assert near == {0} and issues[0].endswith("near stroke 1 belong to no stroke "
                                              "(an extra stroke?)")
    two = _unexplained(_row(35, 10, 29) + _row(42, 10, 24))
    assert two[0] == 35.0 and len(two[1]) == 2


def test_short_spurs_are_extra_ink_only_if_they_reach_far_for_their_width():
    """A 5 px piece 4 … 8 px from the stroke: a thinning spur of a 4 px half-width stroke
    (reach 8 < 2.5 × 4), but extra ink next to a hairline (8 ≥ 0.6 × extra_ink_px)."""
    spur = [(r, 30) for r in range(24, 29)]
    assert _unexplained(spur, radius=4.0) == (0.0, [], set())
    total, issues, near = _unexplained(spur, radius=0.0)
    assert total == 5.0 and near == {0}
    # a long piece counts however close: 4 px below over 12 px
    assert _unexplained(_row(24, 20, 31), radius=4.0)[0] == 12.0
    assert _unexplained(_row(24, 20, 29), radius=4.0)[0] == 10.0  # exactly extra_ink_px
    assert _unexplained(_row(24, 20, 28), radius=4.0)[0] == 0.0
    # skeleton 3 px from a found stroke is explained by it
    assert _unexplained(_row(23, 10, 49)) == (0.0, [], set())
    # a spur reaching exactly 0.6 × extra_ink_px (6 px) is extra
    assert _unexplained([(r, 30) for r in range(24, 27)])[0] == 3.0
    # an ignored spur does not end the search: a bar further on is still found
    spur_above = [(r, 30) for r in range(14, 17)]
    assert _unexplained(spur_above + _row(35, 10, 29), radius=4.0)[0] == 20.0


def test_a_hook_at_a_stroke_s_end_is_not_extra_with_end_hooks():
    hook = [(r, 50) for r in range(22, 28)]
    total, _, _ = _unexplained(hook)
    assert total == 5.0  # rows 23 … 27 are more than 3 px from the found stroke
    assert _unexplained(hook, end_hooks=True) == (0.0, [], set())
    away = [(r, 30) for r in range(24, 29)]  # as short, but off the stroke's ends
    assert _unexplained(away, end_hooks=True)[0] == 5.0
    # hooks are a photo's: by default a hook is extra ink
    g = _graph(MAIN + hook)
    found = [g.uv[[_node(g, r, c) for r, c in MAIN]]]
    assert segment._unexplained(g, np.zeros(g.shape, np.float32), found,
                                [_line(10.5, 49.5, 20.5)], CFG)[0] == 5.0
    # a hook is shorter than extra_ink_px and starts within 5 px of the stroke's end
    long_hook = [(r, 50) for r in range(22, 33)]  # 10 px beyond 3 px from the stroke
    assert _unexplained(long_hook, end_hooks=True)[0] == 10.0
    at_5 = [(r, 49) for r in range(25, 29)]  # its first pixel 5 px below the end
    assert _unexplained(at_5)[0] == 4.0 and _unexplained(at_5, end_hooks=True)[0] == 0.0
    at_6 = [(r, 49) for r in range(26, 30)]
    assert _unexplained(at_6, end_hooks=True)[0] == 4.0
    # a hook does not end the search: an extra bar further on is still found
    assert _unexplained(hook + _row(35, 10, 29), end_hooks=True)[0] == 20.0


def test_a_short_piece_past_a_dry_pen_gap_in_line_with_a_stroke_s_end_is_not_extra():
    """The found stroke ends at column 49; a 5 px piece 8 px further along its row is the
    pen going on after a dry gap (or its landing blot): not extra within the gap reach
    (``gap_px`` + 3 px) and the bridging angle, extra otherwise."""
    beyond = _row(20, 57, 61)
    assert _unexplained(beyond, end_hooks=True)[0] == 5.0  # 8 px: no hook
    assert _unexplained(beyond, end_hooks=True, gap_px=8.0) == (0.0, [], set())
    before = _row(20, 0, 2)  # 8 px before its start
    assert _unexplained(before, end_hooks=True)[0] == 3.0
    assert _unexplained(before, end_hooks=True, gap_px=8.0) == (0.0, [], set())
    assert _unexplained(_row(20, 62, 63), end_hooks=True, gap_px=8.0)[0] == 2.0  # 13 px on
    below = [(r, 49) for r in range(27, 32)]  # as near, but across the stroke's way
    assert _unexplained(below, end_hooks=True, gap_px=8.0)[0] == 5.0
    long_piece = _row(20, 53, 63)  # 11 px: a stroke's worth (extra_ink_px), extra
    assert _unexplained(long_piece, end_hooks=True, gap_px=8.0)[0] == 11.0
    # only with end hooks (photos)
    assert _unexplained(beyond, gap_px=8.0)[0] == 5.0


def test_skeleton_without_found_strokes_is_all_unexplained():
    g = _graph(MAIN)
    r = np.zeros(g.shape, np.float32)
    assert segment._unexplained(g, r, [None], [_line(10, 50, 20)], CFG) == (
        40.0, ["no stroke was found"], set())
    empty = _graph([])
    assert segment._unexplained(empty, r, [None], [_line(10, 50, 20)], CFG) == (0.0, [], set())
    assert _unexplained([]) == (0.0, [], set())


# --------------------------------------------------------------------- the path of a stroke

def _cells(graph, path):
    return [tuple(int(x) for x in graph.rc[i]) for i in path]


def test_a_stroke_s_path_runs_from_near_its_start_to_near_its_end():
    g = _graph(_row(20, 10, 60))
    stroke = _line(15.5, 45.5, 20.5)
    path = _cells(g, segment._stroke_path(g, stroke, 3.0, 12.0))
    assert path == _row(20, 15, 45)
    assert _cells(g, segment._stroke_path(g, stroke[::-1], 3.0, 12.0)) == _row(20, 15, 45)[::-1]
    assert len(segment._stroke_path(g, _line(15.5, 45.5, 40.5), 3.0, 12.0)) == 0  # no ink


def test_a_path_begins_later_or_ends_earlier_only_where_the_ink_does():
    late = _graph(_row(20, 30, 60))  # the stroke's first 15 px were not written
    assert _cells(late, segment._stroke_path(late, _line(15.5, 45.5, 20.5), 3.0, 12.0)) \
        == _row(20, 30, 45)
    early = _graph(_row(20, 10, 25))  # nor its last 20
    assert _cells(early, segment._stroke_path(early, _line(15.5, 45.5, 20.5), 3.0, 12.0)) \
        == _row(20, 15, 25)
    # no ink within reach (2 px) of the stroke's last half: no path
    assert len(segment._stroke_path(early, _line(15.5, 45.5, 20.5), 3.0, 2.0)) == 0
    gap = _graph(_row(20, 10, 17) + _row(20, 43, 60))  # ink near one half each, not joined
    assert len(segment._stroke_path(gap, _line(15.5, 45.5, 20.5), 3.0, 12.0)) == 0


@pytest.mark.parametrize("v, route", [(30.5, 30), (20.5, 20), (28.5, 30), (22.5, 20)])
def test_of_two_routes_a_stroke_takes_the_one_nearer_to_it(v, route):
    ring = _graph(_row(20, 10, 50) + _row(30, 10, 50) + [(r, 10) for r in range(21, 30)]
                  + [(r, 50) for r in range(21, 30)])
    path = _cells(ring, segment._stroke_path(ring, _line(15.5, 45.5, v), 3.0, 12.0))
    assert {r for r, _ in path} == {route} and len(path) > 25


def _prolonged(graph, cols_on_path, max_px=100.0, stroke=None):
    path = np.array([_node(graph, 20, c) for c in cols_on_path])
    stroke = _line(20.5, 40.5, 20.5) if stroke is None else stroke
    return _cells(graph, segment._prolong_along_branch(graph, path, max_px, stroke, 3.0))


def test_an_overshooting_stroke_is_followed_along_its_branch_up_to_max_px():
    g = _graph(_row(20, 10, 60))
    assert _prolonged(g, range(20, 41)) == _row(20, 10, 60)
    assert _prolonged(g, range(20, 41), 10.0) == _row(20, 10, 50)
    assert _prolonged(g, range(20, 41), 9.5) == _row(20, 11, 49)
    assert _prolonged(g, [30, 31]) == _row(20, 10, 60)  # a path of two nodes
    single = np.array([_node(g, 20, 30)])
    assert _cells(g, segment._prolong_along_branch(g, single, 10.0, _line(20.5, 40.5, 20.5),
                                                   3.0)) == [(20, 30)]


def test_the_walk_stops_at_a_junction_a_turn_of_30_degrees_and_outside_the_cone():
    junction = _graph(_row(20, 10, 60) + [(r, 50) for r in range(21, 36)])
    assert _prolonged(junction, range(20, 41))[-1] == (20, 49)
    # a walk is kept only once it is 2 px long: 1 px before a junction it is dropped
    for branch, end in ((42, (20, 40)), (43, (20, 42))):
        forked = _graph(_row(20, 10, 60) + [(r, branch) for r in range(21, 30)])
        assert _prolonged(forked, range(20, 41))[-1] == end
    # a bend into a 45° diagonal: followed while the chord from the path's end stays within
    # 30° of its heading, (11, 6) at 28.6°, not (12, 7) at 30.3°
    diagonal = _graph(_row(20, 10, 45) + [(20 + i, 45 + i) for i in range(1, 15)])
    assert _prolonged(diagonal, range(20, 41))[-1] == (26, 51)
    # the registered stroke's end turns down: the row going on to the right leaves the cone
    # around its end tangent 3 px (the corridor) after the path's end
    turning = np.r_[_line(20.5, 40.5, 20.5), np.c_[np.full(10, 40.5), np.linspace(21.5, 30.5,
                                                                                  10)]]
    assert _prolonged(_graph(_row(20, 10, 60)), range(20, 41), stroke=turning)[-1] == (20, 43)


# --------------------------------------------------------------------- resampling to S × S

def test_up_sampling_a_box_is_bilinear_in_the_continuous_pixel_frame():
    """Output pixel centre x + ½ samples the input at (x + ½)/s − ½ (pixel centres at
    integers + ½ in both frames), linearly interpolated, paper outside."""
    from scipy import ndimage

    ink = np.zeros((100, 100), bool)
    ink[20:41, 30:71] = True
    ink[60:63, 10:90] = True
    ink[0:5, 95:100] = True  # ink at the edge: no ink beyond it
    cov, tr = segment.normalise(ink, 128, "box")
    yy, xx = np.mgrid[0:128, 0:128]
    s = 1.28
    truth = ndimage.map_coordinates(ink.astype(float), [(yy + 0.5) / s - 0.5,
                                                        (xx + 0.5) / s - 0.5],
                                    order=1, mode="grid-constant", cval=0.0)
    assert cov.dtype == np.float32 and cov.shape == (128, 128)
    np.testing.assert_allclose(cov, truth, atol=1e-5)


def test_down_sampling_averages_the_ink_over_each_output_pixel():
    """A 1024 px box: each normalised pixel is the mean of its 8 × 8 input pixels; an ink
    frame at scale ½ places the 2 × 2 means by the ink box's shift."""
    rng = np.random.default_rng(0)
    ink = np.zeros((1024, 1024), bool)
    for _ in range(40):
        r, c = rng.integers(100, 900, 2)
        ink[r:r + rng.integers(20, 60), c:c + rng.integers(20, 200)] = True
    cov, _ = segment.normalise(ink, 128, "box")
    np.testing.assert_allclose(cov, ink.reshape(128, 8, 128, 8).mean(axis=(1, 3)), atol=1e-5)
    page = np.zeros((256, 256), bool)
    page[60, 40] = page[219, 199] = True  # the ink box: u 40 … 200, v 60 … 220
    for _ in range(12):  # inside that box
        r, c = rng.integers(60, 200), rng.integers(40, 170)
        page[r:r + rng.integers(3, 12), c:c + rng.integers(3, 30)] = True
    cov, tr = segment.normalise(page, 128, "ink", (24.0, 24.0, 104.0, 104.0))
    np.testing.assert_allclose(tr, [[0.5, 0, 4.0], [0, 0.5, -6.0]])
    means = page.reshape(128, 2, 128, 2).mean(axis=(1, 3))
    truth = np.zeros((128, 128))
    truth[0:122, 4:128] = means[6:128, 0:124]  # u' = u/2 + 4, v' = v/2 − 6
    np.testing.assert_allclose(cov, truth, atol=1e-5)


def _pen_scan(ref, size, width_px):
    img = np.full((size, size), 255, np.uint8)
    f = size / 128
    for m in ref.medians_px:
        pts = np.round((m * f - 0.5) * 16).astype(np.int32)
        cv2.polylines(img, [pts.reshape(-1, 1, 2)], False, 0, width_px, cv2.LINE_AA, shift=4)
    return img


@pytest.mark.parametrize("size, low, high", [(1024, 1.8, 2.3), (400, 1.5, 2.0)])
def test_thin_lines_come_out_about_2_px_wide_at_s(refs, size, low, high):
    """2 px pen lines (diagonal strokes of 人) scanned at 1024 px (⅛ px at S) or 400 px: the
    mean width at S, ink area over the medians' length, is about MIN_LINE_WIDTH_PX — not
    the scan's (under ¼ px at 1024, ~1.2 px at 400), nor much more."""
    ref = refs["人"]
    length = sum(float(np.linalg.norm(np.diff(m, axis=0), axis=1).sum()) for m in ref.medians_px)
    ink = segment.binarise_ink(to_grey(_pen_scan(ref, size, 2)), CFG).ink
    f = size / 128
    assert ink.sum() / (length * f) / f < low - 0.3  # as scanned
    cov, _ = segment.normalise(ink, 128, "box")
    assert low <= cov.sum() / length <= high


def test_an_edge_costs_its_length_times_one_plus_its_squared_distance_over_sigma():
    g = _graph([(5, 5), (5, 6), (6, 7)])
    node_dist = np.array([0.0, 3.0, 6.0])
    rows, cols, costs = segment._edge_costs(g, node_dist, 3.0)
    got = {(int(r), int(c)): float(w) for r, c, w in zip(rows, cols, costs, strict=True)}
    d01, d12 = 1.5, 4.5  # the mean of the two ends' distances
    assert got == {(0, 1): pytest.approx(1 + (d01 / 3) ** 2),
                   (1, 0): pytest.approx(1 + (d01 / 3) ** 2),
                   (1, 2): pytest.approx(np.sqrt(2) * (1 + (d12 / 3) ** 2)),
                   (2, 1): pytest.approx(np.sqrt(2) * (1 + (d12 / 3) ** 2))}


def test_entering_a_stroke_costs_twice_the_distance_plus_20_per_px_along_it():
    stroke = _line(10.0, 50.0, 20.0)
    uv = np.array([[10.0, 23.0], [30.0, 20.0], [10.0, 33.0], [49.0, 20.0], [30.0, 25.0]])
    nodes, cost = segment._entry_costs(uv, stroke, 12.0)
    # 3 px from the stroke's start: 2 × 3. On the stroke 20 px along, the start out of reach
    # (12 px): entered 12 px away at s = 8, 2 × 12 + 20 × 8; 5 px off that point: entered
    # 12 px away at s = 20 − √119. 13 px off, and beyond the first half: not entry nodes.
    assert nodes.tolist() == [0, 1, 4]
    np.testing.assert_allclose(cost, [6.0, 184.0, 24 + 20 * (20 - np.sqrt(119))], atol=2.0)
    assert cost[0] == pytest.approx(6.0)
    nodes, cost = segment._entry_costs(np.array([[10.0, 32.0], [10.0, 32.5]]), stroke, 12.0)
    assert nodes.tolist() == [0] and cost.tolist() == [24.0]  # reach inclusive


def test_a_stroke_s_path_may_start_or_end_at_a_single_node():
    stroke = _line(15.5, 45.5, 20.5)
    starts_one = _graph(_row(20, 30, 60))  # only (20, 30) within 0.9 px of the first half
    assert _cells(starts_one, segment._stroke_path(starts_one, stroke, 3.0, 0.9)) \
        == _row(20, 30, 45)
    ends_one = _graph(_row(20, 10, 30))  # only (20, 30) within 0.9 px of the last half
    assert _cells(ends_one, segment._stroke_path(ends_one, stroke, 3.0, 0.9)) \
        == _row(20, 15, 30)
    late = _graph(_row(20, 33, 60))  # ink only along the last half
    assert len(segment._stroke_path(late, stroke, 3.0, 2.0)) == 0


# --------------------------------------------------------------------- segmenting a coverage

def test_a_landing_hook_at_a_stroke_s_end_is_extra_ink_unless_gaps_are_bridged(refs):
    """一 with a 10 px flick down-left at its end, as a pen lands: the simulated study (no
    bridging) reports it; the photo pipeline (bridging dry-pen gaps) takes it as the stroke's
    own hook."""
    ref = refs["一"]
    img = draw(ref)
    u, v = (int(x) for x in ref.medians_px[0][-1])
    cv2.line(img, (u, v), (u - 5, v + 10), 0, 4, cv2.LINE_AA)
    cov, tr = _coverage(img)
    plain = segment.segment_coverage(cov, ref, CFG, "box", "otsu", tr)
    assert plain.status == "doubtful" and plain.unexplained_px > 5
    assert plain.issues[0].endswith("px of ink near stroke 1 belong to no stroke "
                                    "(an extra stroke?)")
    assert plain.statuses[0].reason == segment.EXTRA_NEXT_TO
    assert segment.segment_coverage(cov, ref, CFG, "box", "otsu", tr, 8.0).ok
    assert segment.segment_coverage(cov, ref, CFG, "box", "otsu", tr, 1.0).ok


def test_coverage_of_one_half_is_ink_and_the_normalised_image_is_its_grey(refs):
    ref = refs["口"]
    cov, tr = _coverage(draw(ref))
    half = np.where(cov >= 0.5, 0.5, 0.0).astype(np.float32)
    w = segment.segment_coverage(half, ref, CFG, "box", "otsu", tr)
    assert w.ok, w.statuses
    quarter = np.where(cov >= 0.5, 0.75, 0.25 * (cov > 0)).astype(np.float32)
    w = segment.segment_coverage(quarter, ref, CFG, "box", "otsu", tr)
    np.testing.assert_array_equal(w.normalised_image, np.round(255 * (1 - quarter)))
    assert w.binarisation == "otsu" and w.frame == "box" and w.transform is tr


def test_a_coverage_without_ink_is_a_one_line_error(refs):
    with pytest.raises(DataError) as e:
        segment.segment_coverage(np.full((128, 128), 0.49, np.float32), refs["口"], CFG, "box",
                                 "otsu", np.eye(2, 3))
    assert str(e.value) == ("no ink is left after normalising the image to 128×128: the "
                            "writing is too faint or too small")


def test_a_stroke_s_free_ends_reach_to_the_ink_s_edge_less_the_margin(refs):
    """Thinning leaves a line's skeleton about a half-width short of its ends: the found
    stroke is prolonged to end_margin_px inside the ink, at both ends."""
    ref = refs["一"]
    img = draw(ref)
    cols = np.nonzero((img < 128).any(axis=0))[0]
    margin = ref.extraction.end_margin_px
    w = extract_writing(img, ref)
    got = w.waypoints[0]
    assert got[0][0] == pytest.approx(cols.min() + margin, abs=1.0)
    assert got[-1][0] == pytest.approx(cols.max() + 1 - margin, abs=1.0)


def test_an_implausible_registration_makes_every_found_stroke_doubtful(refs):
    """口 written at 45 % of the reference's size in the box: the registration has to shrink
    the reference beyond what a learner does; the strokes it finds are doubtful for that
    reason, a stroke not written stays missing for its own."""
    ref = refs["口"]
    img = np.full((128, 128), 255, np.uint8)
    for m in ref.medians_px[:2]:
        pts = np.round(((m - 64) * 0.45 + 64 - 0.5) * 16).astype(np.int32)
        cv2.polylines(img, [pts.reshape(-1, 1, 2)], False, 0, 6, cv2.LINE_AA, shift=4)
    w = extract_writing(img, ref)
    implausible = w.issues[0]
    assert implausible.startswith("the registration scales the reference by 0.4")
    for s in w.statuses[:2]:
        assert s == StrokeStatus("doubtful", pytest.approx(CFG.found_score - 1e-3),
                                 f"{implausible}: {segment.IMPLAUSIBLE_DO}")
    assert w.statuses[2] == StrokeStatus("missing", 0.0, segment.NO_INK_NEAR)
    assert w.status == "incomplete"
    assert not np.isnan(w.waypoints[0]).any() and np.isnan(w.waypoints[2]).all()


def test_a_diagonal_overshoot_is_followed_inside_the_cone_of_the_stroke_s_end():
    """A 45° stroke going on along its diagonal is followed to the branch's end; a straight
    branch leaving a stroke whose end turns 45° down is left some 10 px after the end, where
    it leaves the 30° cone (widened by the 3 px corridor) around that end's tangent (taken
    over its last 8 px), well before the branch ends."""
    diag = _graph([(10 + i, 10 + i) for i in range(36)])
    path = np.array([_node(diag, 10 + i, 10 + i) for i in range(5, 20)])
    stroke = np.c_[np.arange(15.5, 30.5), np.arange(15.5, 30.5)]
    out = _cells(diag, segment._prolong_along_branch(diag, path, 100.0, stroke, 3.0))
    assert out[0] == (10, 10) and out[-1] == (45, 45)
    g = _graph(_row(20, 10, 60))
    bends = np.r_[_line(20.5, 40.5, 20.5), np.c_[np.arange(41.5, 46.5), np.arange(21.5, 26.5)]]
    end = _prolonged(g, range(20, 41), stroke=bends)[-1]
    assert (20, 46) <= end <= (20, 57)


def test_an_end_is_prolonged_by_at_most_its_half_width_plus_1_px_and_a_junction_not_at_all():
    """Inside a wide blob of ink the march is capped: r + 1 px, less the margin; an end of
    radius 0 (on another stroke) stays where it is, whatever the margin."""
    ink = np.zeros((64, 64), bool)
    ink[10:50, 5:60] = True
    pts = _line(20.0, 40.0, 30.0)
    np.testing.assert_array_equal(segment._extend_ends(pts, ink, [0.0, 0.0], 0.5), pts)
    out = segment._extend_ends(pts, ink, [1.0, 1.0], 0.5)
    np.testing.assert_allclose(out[[0, -1]], [[20.0 - 1.5, 30.0], [40.0 + 1.5, 30.0]])
    out = segment._extend_ends(pts, ink, [2.0, 0.0], 0.5)
    np.testing.assert_allclose(out[[0, -1]], [[20.0 - 2.5, 30.0], [40.0, 30.0]])


def test_the_line_width_on_the_inks_box_is_the_one_on_the_whole_picture():
    """``_line_width`` measures on the ink's bounding box and a pixel around it: the same
    figure, bit for bit, as the distance map of the whole picture gives, ink at the picture's
    edges included."""
    rng = np.random.default_rng(3)
    for k in range(40):
        shape = (int(rng.integers(20, 200)), int(rng.integers(20, 200)))
        u8 = random_lines(rng, shape, 1, 5, 11)
        if k % 4 == 0:
            u8[:, : int(rng.integers(1, 6))] = 1  # ink along an edge
        ink = u8 > 0
        whole = cv2.distanceTransform(u8, cv2.DIST_L2, 3)
        assert segment._line_width(ink) == 4.0 * float(whole[ink].mean())


def test_thin_ink_grown_on_its_box_is_the_whole_pictures_dilation():
    """``_dilated`` (on the ink's box and the kernel's reach) gives ``cv2.dilate`` of the
    whole picture, pixel for pixel, ink at the picture's edges included."""
    rng = np.random.default_rng(5)
    for _ in range(40):
        shape = (int(rng.integers(10, 200)), int(rng.integers(10, 200)))
        u8 = random_lines(rng, shape, 0, 4, 3)
        size = 2 * int(rng.integers(1, 9)) + 1
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
        whole = cv2.dilate(u8, kernel) > 0
        assert np.array_equal(segment._dilated(u8 > 0, kernel), whole)
