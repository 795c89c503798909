"""Damaged, cut and unfinished files: read what can be read, say what was skipped, never crash."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from teachingbot_cli.errors import DataError
from teachingbot_cli.record import topics
from teachingbot_cli.record.reader import read_writing
from teachingbot_cli.record.writer import WritingMeta, WritingRecorder
from tests.record.conftest import make_samples, write_full


@pytest.fixture(scope="module")
def small_chunks(tmp_path_factory):
    """A writing in ~8 chunks, so that damage to one leaves others readable."""
    return write_full(tmp_path_factory.mktemp("rob") / "w.mcap", seed=1, n=3000,
                      chunk_size=128 << 10)


def chunk_offsets(path):
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return [(c.chunk_start_offset, c.chunk_length, c.message_start_time)
                for c in make_reader(f).get_summary().chunk_indexes]


def assert_rows_are_original(d, written):
    """Whatever samples were read back are exactly the written ones, at the right ticks."""
    if not d.samples:
        return
    tick = np.rint(d.samples["t"] * 1000).astype(int)
    for name in ("x", "tau", "f_h", "stroke"):
        assert np.array_equal(d.samples[name], written.samples[name][tick]), name


def test_abandoned_writing_stays_partial(tmp_path):
    meta = WritingMeta("p", "一", "rgw", "teaching", 0, "k", "paper", "d")
    rng = np.random.default_rng(0)
    s = make_samples(100, rng, optional=False)
    with pytest.raises(RuntimeError), WritingRecorder(tmp_path / "a.mcap", meta) as rec:
        rec.samples(s.pop("t"), s)
        raise RuntimeError("robot fault")
    assert not (tmp_path / "a.mcap").exists()
    d = read_writing(tmp_path / "a.mcap.partial")
    assert not d.finished
    assert any("unfinished" in p for p in d.problems)
    assert d.writing["status"] == "failed" and "robot fault" in d.writing["stop_reason"]
    assert len(d.samples["t"]) == 100  # the data is kept for inspection


def test_killed_writer_leaves_a_readable_partial(tmp_path):
    """A process killed mid-writing: no footer, no summary; completed chunks are still read."""
    meta = WritingMeta("p", "一", "rgw", "teaching", 0, "k", "paper", "d")
    rng = np.random.default_rng(1)
    s = make_samples(3000, rng, optional=False)
    rec = WritingRecorder(tmp_path / "a.mcap", meta, chunk_size=64 << 10)
    rec.samples(s.pop("t"), s)
    rec._file.flush()  # what a crash would leave on disk: the chunks written so far
    snapshot = (tmp_path / "a.mcap.partial").read_bytes()
    rec.abandon("test")
    cut = tmp_path / "cut.mcap.partial"
    cut.write_bytes(snapshot)
    d = read_writing(cut)
    assert not d.finished and d.writing is None
    assert any("unfinished" in p for p in d.problems)
    assert any("no footer" in p or "file is cut" in p for p in d.problems), d.problems
    assert 0 < len(d.samples["t"]) < 3000
    assert d.meta["key"] == "k"  # written at open: a cut file still says what it was


def test_truncated_at_random_offsets(small_chunks, tmp_path):
    raw = small_chunks.path.read_bytes()
    rng = np.random.default_rng(2)
    cuts = sorted({0, 1, 7, 8, 9, 20, len(raw) - 1, len(raw) - 8, len(raw) - 9,
                   *rng.integers(10, len(raw) - 10, 40).tolist()})
    full = read_writing(small_chunks.path)
    for cut in cuts:
        p = tmp_path / f"cut{cut}.mcap"
        p.write_bytes(raw[:cut])
        d = read_writing(p)
        assert not d.finished, cut
        assert d.problems, cut
        assert all(str(cut) in line or "no footer" in line or "nothing recorded" in line
                   or "gap" in line or "magic" in line for line in d.problems), d.problems
        assert_rows_are_original(d, small_chunks)
        n = len(d.samples.get("t", ()))
        assert n <= len(full.samples["t"])
        p.unlink()
    # a cut in the summary section loses nothing of the data
    d = read_writing_cut(raw, tmp_path, len(raw) - 9)
    assert len(d.samples["t"]) == 3000 and d.writing is not None


def read_writing_cut(raw, tmp_path, cut):
    p = tmp_path / "c.mcap"
    p.write_bytes(raw[:cut])
    return read_writing(p)


def test_flipped_bytes_are_reported_or_harmless(small_chunks, tmp_path):
    raw = small_chunks.path.read_bytes()
    full = read_writing(small_chunks.path)
    rng = np.random.default_rng(3)
    reported = 0
    for trial in range(60):
        damaged = bytearray(raw)
        for pos in rng.integers(0, len(raw), rng.integers(1, 4)):
            damaged[pos] ^= 1 << int(rng.integers(0, 8))
        p = tmp_path / f"flip{trial}.mcap"
        p.write_bytes(bytes(damaged))
        d = read_writing(p)  # must not raise
        if d.problems:
            reported += 1
            assert not d.finished
            assert_rows_are_original(d, small_chunks)
        else:  # the flip hit bytes the reader does not use (indexes): content is intact
            assert d.finished
            for k, v in full.samples.items():
                assert np.array_equal(d.samples[k], v)
            assert {k: [m.data for m in v] for k, v in d.messages.items()} == \
                {k: [m.data for m in v] for k, v in full.messages.items()}
        p.unlink()
    assert reported > 30  # most bytes are data; nearly all damage is detected


def test_one_damaged_chunk_skips_only_that_chunk(small_chunks, tmp_path):
    raw = bytearray(small_chunks.path.read_bytes())
    chunks = chunk_offsets(small_chunks.path)
    assert len(chunks) >= 4
    start, length, _ = chunks[1]
    raw[start + length // 2] ^= 0xFF
    p = tmp_path / "d.mcap"
    p.write_bytes(bytes(raw))
    d = read_writing(p)
    assert not d.finished
    assert any(f"damaged chunk at byte {start}" in line for line in d.problems), d.problems
    assert any("gap" in line for line in d.problems), d.problems
    assert 0 < len(d.samples["t"]) < 3000
    assert d.samples["t"][-1] == small_chunks.samples["t"][-1]  # chunks after it were read
    assert d.writing is not None and d.topic(topics.CAMERA)
    assert_rows_are_original(d, small_chunks)
    assert str(p) in d.report()


def test_garbage_and_empty_files(tmp_path):
    for name, data in (("empty.mcap", b""), ("text.mcap", b"hello world, not mcap" * 100),
                       ("zeros.mcap", bytes(5000))):
        p = tmp_path / name
        p.write_bytes(data)
        d = read_writing(p)
        assert not d.finished and d.problems and not d.samples
    with pytest.raises(DataError, match="no such recording"):
        read_writing(tmp_path / "missing.mcap")
    with pytest.raises(DataError, match="is a folder"):
        read_writing(tmp_path)


def test_renaming_a_partial_does_not_make_it_finished(tmp_path):
    """Even renamed to .mcap, a file without footer or /writing is not a finished writing."""
    meta = WritingMeta("p", "一", "rgw", "teaching", 0, "k", "paper", "d")
    rec = WritingRecorder(tmp_path / "a.mcap", meta)
    rec.event("trial_start", t=0.0)
    rec._file.flush()
    shutil.copy(tmp_path / "a.mcap.partial", tmp_path / "b.mcap")
    rec.abandon("test")
    d = read_writing(tmp_path / "b.mcap")
    assert not d.finished and d.writing is None


@pytest.mark.parametrize("recorded_skips, finished", [(2, True), (0, False), (1, False)])
def test_ticks_the_robot_skipped_are_not_lost_samples(tmp_path, recorded_skips, finished):
    """A real arm's clock may skip ticks (the writing's samples follow it, 2 ms apart there);
    the writer records how many in ``robot_loop``. Gaps that add up to that are complete data;
    any other gap is still reported as missing samples."""
    meta = WritingMeta("p", "一", "rgw", "teaching", 0, "k", "paper", "d")
    s = make_samples(400, np.random.default_rng(3), optional=False)
    keep = np.ones(400, bool)
    keep[[100, 250]] = False  # two states the client never saw
    s = {k: v[keep] for k, v in s.items()}
    with WritingRecorder(tmp_path / "a.mcap", meta) as rec:
        rec.samples(s.pop("t"), s)
        rec.metadata("robot_loop", {"ticks": "398", "skipped_ticks": str(recorded_skips)})
        rec.close("completed")
    d = read_writing(tmp_path / "a.mcap")
    assert d.finished is finished, d.problems
    if not finished:
        assert any("2 tick(s) missing" in p for p in d.problems)
