"""Many MCAP message records at once, for the 1 kHz control samples.

``mcap.writer.Writer.add_message`` costs ~6 µs of Python per message — a third of the cost of
simulating the tick that produced it. The samples of a writing all have the same payload size
(``record.samples``), so their Message records (opcode 0x05, length, channel id, sequence,
log and publish time, payload) have one fixed layout too; here they are framed as one numpy
structured array and handed to the writer's current chunk in slices, with the chunk's message
index, time range and the file's statistics updated exactly as ``add_message`` would. The
result is byte-for-byte what ``add_message`` writes (a test compares the two); if the installed
``mcap`` does not have the internals this relies on, messages go through ``add_message``.

The chunk's message index is kept the same way: ``mcap`` writes each (time, offset) entry with
two Python calls (~1.5 µs a message); :class:`BlockMessageIndex` holds the entries as numpy
blocks and writes them in one piece, the same bytes.

The chunks' zstd level: ``mcap`` 1.x compresses a chunk with ``zstandard.compress(data)``, zstd's
default level 3, and has no setting for it. :func:`use_chunk_zstd_level` gives its writer the
level :data:`CHUNK_ZSTD_LEVEL` instead (for every ``mcap`` writer in the process): level 1 makes
a session's chunks in half the time for 1 % more bytes (one quick-protocol session's 50 chunks,
19.2 MB: 102 → 51 ms, 10.86 → 10.96 MB). The format, the CRCs and every decoded byte are
unchanged; any zstd reader reads either level.
"""

from __future__ import annotations

import numpy as np
from mcap.records import MessageIndex, Opcode

#: zstd level of the recordings' chunks (see the module docstring)
CHUNK_ZSTD_LEVEL = 1

MESSAGE_OPCODE = 0x05
MESSAGE_HEADER = 1 + 8 + 2 + 4 + 8 + 8  # opcode, record length, channel, sequence, log, publish
_HEADER_DTYPE = np.dtype([("op", "u1"), ("len", "<u8"), ("ch", "<u2"), ("seq", "<u4"),
                          ("log", "<u8"), ("pub", "<u8")])  # packed: MESSAGE_HEADER bytes


class BlockMessageIndex(MessageIndex):
    """A chunk's message index for one channel whose entries arrive in numpy blocks.

    ``records`` still takes single (time, offset) tuples from ``add_message``; they are folded
    into the blocks in arrival order, so the written index is exactly the list's.
    """

    def __init__(self, channel_id: int, records: list | None = None):
        super().__init__(channel_id=channel_id, records=list(records or []))
        self.blocks: list[np.ndarray] = []

    def _fold(self) -> None:
        if self.records:
            self.blocks.append(np.array(self.records, dtype="<u8").reshape(-1, 2))
            self.records.clear()

    def extend(self, times: np.ndarray, offsets: np.ndarray) -> None:
        self._fold()
        block = np.empty((len(times), 2), dtype="<u8")  # uint64 with int64 would be float
        block[:, 0] = times
        block[:, 1] = offsets
        self.blocks.append(block)

    def write(self, stream) -> None:
        self._fold()
        entries = np.concatenate(self.blocks) if self.blocks else np.zeros((0, 2), "<u8")
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(entries.size * 8)
        stream.write(entries.tobytes())
        stream.finish_record()


def _block_index(builder, channel_id: int) -> BlockMessageIndex:
    """The chunk's index for ``channel_id`` as a block index (taking over any entries)."""
    index = builder.message_indices.get(channel_id)
    if not isinstance(index, BlockMessageIndex):
        index = BlockMessageIndex(channel_id, index.records if index else None)
        builder.message_indices[channel_id] = index
    return index


def _internals(writer):
    try:
        return (writer._Writer__chunk_builder, writer._Writer__statistics,
                writer._Writer__chunk_size, writer._Writer__maybe_finalize_chunk)
    except AttributeError:
        return None


def add_fixed_messages(writer, channel_id: int, log_times: np.ndarray, payloads: np.ndarray,
                       first_sequence: int) -> None:
    """Add ``len(log_times)`` messages whose payloads are the rows of ``payloads`` (uint8,
    ``(n, size)``); publish time = log time; sequence numbers count up from ``first_sequence``."""
    payloads = np.asarray(payloads, dtype=np.uint8)
    framed = np.empty((len(payloads), MESSAGE_HEADER + payloads.shape[1]), dtype=np.uint8)
    framed[:, MESSAGE_HEADER:] = payloads
    add_framed_messages(writer, channel_id, log_times, framed, first_sequence)


def add_framed_messages(writer, channel_id: int, log_times: np.ndarray, framed: np.ndarray,
                        first_sequence: int) -> None:
    """:func:`add_fixed_messages` of payloads that already sit in the last bytes of the rows of
    ``framed`` (uint8, ``(n, MESSAGE_HEADER + size)``, C-contiguous); each row's first
    ``MESSAGE_HEADER`` bytes are overwritten with its Message record header, and the rows are
    written as they are."""
    log_times = np.ascontiguousarray(log_times, dtype=np.uint64)
    n = len(log_times)
    if n == 0:
        return
    if framed.dtype != np.uint8 or framed.ndim != 2 or len(framed) != n \
            or framed.shape[1] < MESSAGE_HEADER or not framed.flags.c_contiguous:
        raise ValueError("framed messages: need C-contiguous uint8 rows of header + payload")
    size_rec = framed.shape[1]
    parts = _internals(writer)
    if parts is None or parts[0] is None:
        data = framed.tobytes()
        for i in range(n):
            t = int(log_times[i])
            writer.add_message(channel_id, t, data[i * size_rec + MESSAGE_HEADER:(i + 1) * size_rec],
                               t, (first_sequence + i) & 0xFFFFFFFF)
        return
    builder, stats, chunk_size, maybe_finalize = parts
    rec = framed[:, :MESSAGE_HEADER].view(_HEADER_DTYPE)[:, 0]
    rec["op"] = MESSAGE_OPCODE
    rec["len"] = size_rec - 9
    rec["ch"] = channel_id
    rec["seq"] = (first_sequence + np.arange(n, dtype=np.uint64)) & 0xFFFFFFFF
    rec["log"] = log_times
    rec["pub"] = log_times

    if stats.message_count == 0:
        stats.message_start_time = int(log_times.min())
    else:
        stats.message_start_time = min(stats.message_start_time, int(log_times.min()))
    stats.message_end_time = max(stats.message_end_time, int(log_times.max()))
    stats.channel_message_counts[channel_id] += n
    stats.message_count += n

    flat = framed.reshape(-1)
    i = 0
    while i < n:
        start = builder.count
        # add_message finalises the chunk after the first message that takes it past chunk_size
        room = (chunk_size - start) // size_rec + 1 if start <= chunk_size else 1
        j = min(n, i + room)
        offsets = start + size_rec * np.arange(j - i, dtype=np.int64)
        builder.record_writer.write(flat[i * size_rec:j * size_rec].data)
        _block_index(builder, channel_id).extend(log_times[i:j], offsets)
        lo, hi = int(log_times[i:j].min()), int(log_times[i:j].max())
        if builder.num_messages == 0:
            builder.message_start_time = lo
        else:
            builder.message_start_time = min(builder.message_start_time, lo)
        builder.message_end_time = max(builder.message_end_time, hi)
        builder.num_messages += j - i
        maybe_finalize()
        i = j


class _LevelledZstd:
    """The ``zstandard`` module as ``mcap.writer`` sees it, with ``compress`` at one level."""

    def __init__(self, module, level: int):
        self.module, self.level = module, int(level)

    def compress(self, data, level: int | None = None) -> bytes:
        # zstandard.compress makes its own compressor per call, so this is thread-safe
        return self.module.compress(data, self.level if level is None else level)

    def __getattr__(self, name: str):
        return getattr(self.module, name)


def use_chunk_zstd_level(level: int = CHUNK_ZSTD_LEVEL) -> bool:
    """Make ``mcap``'s writer compress zstd chunks at ``level``; False (nothing changed, level 3
    stays) if the installed ``mcap`` does not compress through a module-level ``zstandard``."""
    import mcap.writer as mcap_writer

    z = getattr(mcap_writer, "zstandard", None)
    if z is None or not callable(getattr(z, "compress", None)):
        return False
    if isinstance(z, _LevelledZstd):
        if z.level == level:
            return True
        z = z.module
    mcap_writer.zstandard = _LevelledZstd(z, level)
    return True
