"""A photo's EXIF Orientation is applied as a picture viewer would (Pillow's ``exif_transpose``
is the independent truth): a phone held upright often stores its pixels sideways and says so
in that tag, and reading them as stored would hand the pipeline a sideways sheet."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image, ImageOps

from teachingbot_cli.characters import segment


def _save(path, pixels: np.ndarray, orientation: int | None, **kw) -> None:
    im = Image.fromarray(pixels)
    if orientation is not None:
        exif = Image.Exif()
        exif[segment.EXIF_ORIENTATION] = orientation
        kw["exif"] = exif.tobytes()
    im.save(path, **kw)


def _as_pillow_shows(path) -> np.ndarray:
    """As Pillow decodes and turns it, in OpenCV's channel order (BGR)."""
    with Image.open(path) as im:
        rgb = np.asarray(ImageOps.exif_transpose(im))
    return rgb[..., ::-1]


@pytest.mark.parametrize("orientation", range(1, 9))
@pytest.mark.parametrize("fmt", ["webp", "tif"])  # lossless: the two decoders agree exactly
def test_every_orientation_reads_as_pillow_shows_it(tmp_path, fmt, orientation):
    rng = np.random.default_rng(orientation)
    rgb = rng.integers(0, 256, (23, 41, 3), dtype=np.uint8)  # not square: a turn shows
    path = tmp_path / f"photo.{fmt}"
    _save(path, rgb, orientation, **({"lossless": True} if fmt == "webp" else {}))
    got = segment.read_image(path)
    assert got.shape[:2] == ((23, 41) if orientation <= 4 else (41, 23))
    np.testing.assert_array_equal(got, _as_pillow_shows(path))
    assert got.flags.c_contiguous


def test_the_bit_depth_is_kept_when_turned(tmp_path):
    grey = np.arange(6 * 9, dtype=np.uint16).reshape(6, 9) * 1000
    path = tmp_path / "scan.tif"
    _save(path, grey, 8)
    got = segment.read_image(path)
    assert got.dtype == np.uint16
    np.testing.assert_array_equal(got, np.rot90(grey, 1))


@pytest.mark.parametrize("orientation", [1, 3, 6, 8])
def test_a_phone_jpeg_reads_upright(tmp_path, orientation):
    rng = np.random.default_rng(orientation)
    rgb = np.repeat(np.repeat(rng.integers(0, 256, (6, 10, 3), dtype=np.uint8), 8, 0), 8, 1)
    path = tmp_path / "photo.jpg"
    _save(path, rgb, orientation, quality=95)
    got = segment.read_image(path)
    want = _as_pillow_shows(path)
    assert got.shape == want.shape
    assert np.abs(got.astype(int) - want).max() <= 1  # two JPEG decoders


def test_no_or_a_meaningless_tag_leaves_the_pixels_as_stored(tmp_path):
    rgb = np.arange(5 * 7 * 3, dtype=np.uint8).reshape(5, 7, 3)
    for name, orientation in (("none.tif", None), ("zero.tif", 0), ("nine.tif", 9)):
        _save(tmp_path / name, rgb, orientation)
        np.testing.assert_array_equal(segment.read_image(tmp_path / name), rgb[..., ::-1])


def test_the_pixel_bound_applies_to_the_turned_picture_as_to_the_stored_one(tmp_path):
    path = tmp_path / "tall.jpg"
    _save(path, np.zeros((32, 8, 3), np.uint8), 6)
    assert segment.read_image(path, max_pixels=256).shape[:2] == (8, 32)
    with pytest.raises(segment.DataError, match="declares 8 × 32 pixels"):
        segment.read_image(path, max_pixels=255)


def test_a_sideways_stored_photo_is_read_as_the_upright_one(tmp_path, tb):
    """The same phone photo saved upright, and saved as a phone does it (the pixels turned a
    quarter, the tag saying so): the CLI reads the same writing from both."""
    from teachingbot_cli.characters.photoset import CaseSpec, make_case
    from teachingbot_cli.characters.source import open_source

    case = make_case(CaseSpec("photo", False, "十", "normal", 0), open_source().get("十"))
    rgb = np.ascontiguousarray(case.image[..., ::-1])
    lossless = {"lossless": True, "method": 0}  # the same pixels both ways
    _save(tmp_path / "upright.webp", rgb, None, **lossless)
    _save(tmp_path / "sensor.webp", np.ascontiguousarray(np.rot90(rgb, 1)), 6, **lossless)
    out = {}
    for name in ("upright", "sensor"):
        r = tb("characters", "extract", str(tmp_path / f"{name}.webp"), "--char", "十",
                    "--json")
        assert r.exit_code == 0, r.stderr
        doc = json.loads(r.stdout)
        doc.pop("image")
        out[name] = doc
    assert (out["upright"].pop("exif_orientation"), out["sensor"].pop("exif_orientation")) == (1, 6)
    assert out["sensor"] == out["upright"]
    assert out["upright"]["status"] != "no_ink"


def test_a_heic_photo_is_named_with_what_to_do(tmp_path):
    from tests.study.test_capture_sources import _heic_header

    path = tmp_path / "IMG_0001.HEIC"
    path.write_bytes(_heic_header())
    with pytest.raises(segment.DataError) as e:
        segment.read_image(path)
    msg = str(e.value)
    assert msg.startswith(str(path)) and "HEIC" in msg and "JPEG" in msg and "\n" not in msg


def test_an_avif_photo_reads(tmp_path):
    import cv2

    grey = np.full((24, 40, 3), 180, np.uint8)
    ok, buf = cv2.imencode(".avif", grey)
    assert ok
    path = tmp_path / "photo.avif"
    path.write_bytes(buf.tobytes())
    assert path.suffix in segment.IMAGE_SUFFIXES
    got = segment.read_image(path)
    assert got.shape[:2] == (24, 40) and abs(int(got.mean()) - 180) <= 3


def test_a_scanners_pdf_is_named_with_what_to_do(tmp_path):
    path = tmp_path / "scan0001.pdf"
    path.write_bytes(b"%PDF-1.7\n%\xe2\xe3\xcf\xd3\n1 0 obj\n<< /Type /Catalog >>\nendobj\n")
    with pytest.raises(segment.DataError) as e:
        segment.read_image(path)
    msg = str(e.value)
    assert msg.startswith(str(path)) and "PDF" in msg and "PNG or JPEG" in msg and "\n" not in msg
