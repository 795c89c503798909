"""An image's size is checked from its header before it is decoded: a small file declaring an
enormous picture (a decompression bomb) or an enormous file is refused at once, by name."""

from __future__ import annotations

import struct
import zlib

import cv2
import numpy as np
import pytest

from teachingbot_cli.characters import segment
from teachingbot_cli.errors import DataError


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def png_declaring(width: int, height: int) -> bytes:
    """A valid-looking PNG whose header declares width × height grey pixels, holding only the
    first rows (a few kB): what a hostile or broken file looks like."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    rows = zlib.compress(b"\x00" + b"\xff" * width)  # one white row
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", rows)
            + _chunk(b"IEND", b""))


def jpeg_declaring(width: int, height: int) -> bytes:
    """A real small JPEG with its frame header (SOF0) patched to declare width × height."""
    ok, buf = cv2.imencode(".jpg", np.full((16, 16), 255, np.uint8))
    data = bytearray(buf.tobytes())
    sof = data.index(b"\xff\xc0")
    data[sof + 5:sof + 9] = struct.pack(">HH", height, width)
    return bytes(data)


@pytest.fixture
def no_decoding(monkeypatch):
    def refuse(*_a, **_k):
        raise AssertionError("the image was decoded although its header is out of bounds")

    monkeypatch.setattr(cv2, "imdecode", refuse)


@pytest.mark.parametrize("name, make, size", [
    ("bomb.png", png_declaring, (30000, 30000)),
    ("bomb.jpg", jpeg_declaring, (60000, 40000)),
])
def test_a_picture_too_large_is_refused_from_its_header(tmp_path, no_decoding, name, make, size):
    path = tmp_path / name
    path.write_bytes(make(*size))
    assert path.stat().st_size < 200_000
    with pytest.raises(DataError) as e:
        segment.read_image(path)
    msg = str(e.value)
    assert str(path) in msg and f"{size[0]} × {size[1]}" in msg, msg
    assert "megapixels" in msg


def test_a_file_too_large_is_refused_before_it_is_read(tmp_path, monkeypatch):
    path = tmp_path / "huge.png"
    with open(path, "wb") as f:
        f.write(png_declaring(64, 64))
        f.truncate(segment.MAX_IMAGE_BYTES + 1)  # sparse: takes no disk space

    def refuse(*_a, **_k):
        raise AssertionError("the file was read although it is too large")

    monkeypatch.setattr(np, "fromfile", refuse)
    with pytest.raises(DataError) as e:
        segment.read_image(path)
    assert str(path) in str(e.value) and "MB" in str(e.value)


def test_a_picture_within_bounds_still_reads(tmp_path):
    path = tmp_path / "ok.png"
    path.write_bytes(png_declaring(3000, 1))
    image = segment.read_image(path)
    assert image.shape == (1, 3000)
