"""Batch-framed sample messages are byte-for-byte what mcap's own add_message writes."""

from __future__ import annotations

import io

import numpy as np
import pytest
from mcap.writer import CompressionType, Writer

from teachingbot_cli.record.mcap_batch import add_fixed_messages


def _file(batch: bool, n: int, size: int, chunk_size: int, split: int,
          single: int = -1) -> bytes:
    """``single``: that one message of the batched channel goes through add_message."""
    rng = np.random.default_rng(n + size)
    payloads = rng.integers(0, 256, size=(n, size), dtype=np.uint8)
    times = 10**18 + np.cumsum(rng.integers(900_000, 1_100_000, size=n)).astype(np.int64)
    buf = io.BytesIO()
    w = Writer(buf, chunk_size=chunk_size, compression=CompressionType.ZSTD)
    w.start(profile="", library="test")
    sid = w.register_schema("s", "protobuf", b"x")
    other = w.register_channel("/other", "json", 0)
    cid = w.register_channel("/control/state", "protobuf", sid)
    w.add_message(other, int(times[0]) - 5, b"{}", int(times[0]) - 5, 0)
    for lo, hi in ((0, split), (split, n)):
        if batch and lo <= single < hi:
            add_fixed_messages(w, cid, times[lo:single], payloads[lo:single], lo)
            w.add_message(cid, int(times[single]), payloads[single].tobytes(),
                          int(times[single]), single)
            add_fixed_messages(w, cid, times[single + 1:hi], payloads[single + 1:hi], single + 1)
        elif batch:
            add_fixed_messages(w, cid, times[lo:hi], payloads[lo:hi], lo)
        else:
            for i in range(lo, hi):
                w.add_message(cid, int(times[i]), payloads[i].tobytes(), int(times[i]), i)
    w.add_message(other, int(times[-1]) + 5, b"{}", int(times[-1]) + 5, 1)
    w.finish()
    return buf.getvalue()


@pytest.mark.parametrize("n, size, chunk_size, split", [
    (1, 10, 1 << 20, 0), (5000, 365, 1 << 20, 2500), (3000, 200, 4096, 1), (777, 64, 1000, 400),
])
def test_batch_equals_per_message(n, size, chunk_size, split):
    assert _file(True, n, size, chunk_size, split) == _file(False, n, size, chunk_size, split)


@pytest.mark.parametrize("single", [0, 1, 1499, 2999])
def test_batch_mixed_with_single_messages_in_one_chunk(single):
    """Entries from add_message and from batches share one chunk index, in arrival order."""
    assert _file(True, 3000, 40, 1 << 20, 1500, single) == _file(False, 3000, 40, 1 << 20, 1500)


def test_batch_file_reads_back():
    from mcap.reader import make_reader

    data = _file(True, 2000, 50, 8192, 700)
    msgs = list(make_reader(io.BytesIO(data)).iter_messages(topics=["/control/state"]))
    assert len(msgs) == 2000
    assert [m.sequence for _, _, m in msgs] == list(range(2000))


def _chunks(data: bytes):
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    return [r for r in StreamReader(io.BytesIO(data), emit_chunks=True).records
            if isinstance(r, Chunk)]


def test_recordings_chunks_are_zstd_at_the_chosen_level(tmp_path):
    """A recorded writing's chunks are zstd at CHUNK_ZSTD_LEVEL (not mcap's level 3), hold
    the bytes their CRC names, and the file reads back whole."""
    import zlib

    import zstandard
    from mcap.reader import make_reader

    from teachingbot_cli.record.mcap_batch import CHUNK_ZSTD_LEVEL
    from tests.record.conftest import write_full

    w = write_full(tmp_path / "w.mcap", n=6000, chunk_size=1 << 18)
    data = w.path.read_bytes()
    chunks = _chunks(data)
    assert len(chunks) >= 2 and all(c.compression == "zstd" for c in chunks)
    for c in chunks:
        raw = zstandard.ZstdDecompressor().decompress(c.data, max_output_size=c.uncompressed_size)
        assert len(raw) == c.uncompressed_size and zlib.crc32(raw) == c.uncompressed_crc
        assert c.data == zstandard.compress(raw, CHUNK_ZSTD_LEVEL)
    big = max(chunks, key=lambda c: c.uncompressed_size)
    raw = zstandard.decompress(big.data)
    assert zstandard.compress(raw, 3) != big.data  # the level did change what is written
    msgs = list(make_reader(io.BytesIO(data)).iter_messages(topics=["/control/state"]))
    assert len(msgs) == 6000


def test_chunk_level_leaves_a_writer_without_module_zstandard_alone(monkeypatch):
    import mcap.writer as mcap_writer

    from teachingbot_cli.record.mcap_batch import use_chunk_zstd_level

    monkeypatch.setattr(mcap_writer, "zstandard", None)
    assert use_chunk_zstd_level(1) is False
    assert mcap_writer.zstandard is None


def test_chunk_level_is_set_once_and_can_be_changed(monkeypatch):
    import mcap.writer as mcap_writer
    import zstandard

    from teachingbot_cli.record.mcap_batch import use_chunk_zstd_level

    monkeypatch.setattr(mcap_writer, "zstandard", zstandard)
    payload = bytes(range(256)) * 4000
    assert use_chunk_zstd_level(1) and use_chunk_zstd_level(1)
    assert mcap_writer.zstandard.module is zstandard  # not wrapped twice
    assert mcap_writer.zstandard.compress(payload) == zstandard.compress(payload, 1)
    assert use_chunk_zstd_level(5)
    assert mcap_writer.zstandard.module is zstandard
    assert mcap_writer.zstandard.compress(payload) == zstandard.compress(payload, 5)
    assert mcap_writer.zstandard.ZstdDecompressor is zstandard.ZstdDecompressor


def test_samples_framed_in_place_are_the_fixed_messages():
    """The recorder encodes the samples straight into rows with room for the record header
    (``encode_rows(head=...)``) and frames them there: the same file as framing a copy."""
    from teachingbot_cli.record import samples as sample_codec
    from teachingbot_cli.record.mcap_batch import MESSAGE_HEADER, add_framed_messages
    from tests.record.conftest import make_samples

    s = make_samples(2500, np.random.default_rng(5))
    times = 10**18 + np.arange(2500, dtype=np.int64) * 1_000_000
    plain = sample_codec.encode_rows(s)
    for head in (1, MESSAGE_HEADER, 40):
        assert np.array_equal(sample_codec.encode_rows(s, head=head)[:, head:], plain)

    def written(framed_in_place: bool) -> bytes:
        buf = io.BytesIO()
        w = Writer(buf, chunk_size=100_000, compression=CompressionType.ZSTD)
        w.start(profile="", library="test")
        cid = w.register_channel("/control/state", "protobuf", w.register_schema("s", "x", b""))
        if framed_in_place:
            rows = sample_codec.encode_rows(s, head=MESSAGE_HEADER)
            add_framed_messages(w, cid, times[:1000], rows[:1000], 0)
            add_framed_messages(w, cid, times[1000:], rows[1000:], 1000)
        else:
            add_fixed_messages(w, cid, times, plain, 0)
        w.finish()
        return buf.getvalue()

    assert written(True) == written(False)
    rows = sample_codec.encode_rows(s, head=MESSAGE_HEADER)
    w = Writer(io.BytesIO())
    w.start()
    with pytest.raises(ValueError, match="C-contiguous uint8 rows"):
        add_framed_messages(w, 1, times[:10], rows[:20:2], 0)
    with pytest.raises(ValueError, match="C-contiguous uint8 rows"):
        add_framed_messages(w, 1, times[:10], rows[:10, :MESSAGE_HEADER - 1].copy(), 0)
