"""A lean reader for writings known to be intact, to make analysing a whole study fast.

:func:`teachingbot_cli.record.reader.read_writing` trusts nothing: it parses every record with
``mcap``'s pure-Python stream reader, checking CRCs and sizes, so that a damaged file gives up
what it still holds. That costs ~35 ms for a guided writing of ~5 000 control ticks (the
per-record parsing is almost all of it); a paper-protocol study holds ~1 350 of them. When a
file's SHA-256 equals the one its session manifest recorded when the writing was closed, the
file is byte for byte what the writer produced, and none of those checks can fail: this module
then walks the records with ``struct`` directly (MCAP's record framing: opcode byte,
little-endian uint64 length, fields) and decodes the messages with the same decoders as the
reader (JSON; the control samples with :func:`teachingbot_cli.record.samples.decode`). Anything
unexpected raises, and the caller falls back to ``read_writing``. The tests check that both
readers give the same messages and samples.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np

from teachingbot_cli.record import samples as sample_codec
from teachingbot_cli.record import topics
from teachingbot_cli.record.reader import MAGIC, Message, WritingData

_SCHEMA, _CHANNEL, _MESSAGE, _CHUNK, _METADATA, _DATA_END, _FOOTER = (
    0x03, 0x04, 0x05, 0x06, 0x0C, 0x0F, 0x02)
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_MSG_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time


def _string(buf: bytes, pos: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, pos)
    return buf[pos + 4 : pos + 4 + n].decode("utf-8"), pos + 4 + n


def _bytes32(buf: bytes, pos: int) -> tuple[bytes, int]:
    (n,) = _U32.unpack_from(buf, pos)
    return buf[pos + 4 : pos + 4 + n], pos + 4 + n


def _string_map(buf: bytes, pos: int) -> tuple[dict[str, str], int]:
    (n,) = _U32.unpack_from(buf, pos)
    end = pos + 4 + n
    pos += 4
    out = {}
    while pos < end:
        k, pos = _string(buf, pos)
        v, pos = _string(buf, pos)
        out[k] = v
    return out, end


class _Walk:
    def __init__(self) -> None:
        self.schemas: dict[int, tuple[str, bytes]] = {}
        self.channels: dict[int, tuple[str, str, int]] = {}  # topic, encoding, schema id
        # per channel, in file order: (log times, publish times, payloads as rows of bytes)
        self.messages: dict[int, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.footer = False

    def records(self, buf: bytes, pos: int, end: int, top: bool) -> None:
        arr = None
        while pos < end:
            op = buf[pos]
            (length,) = _U64.unpack_from(buf, pos + 1)
            body = pos + 9
            nxt = body + length
            if nxt > end:
                raise ValueError(f"record at {pos} runs past the end")
            if op == _MESSAGE:
                if arr is None:
                    arr = np.frombuffer(buf, dtype=np.uint8)
                pos = self._message_run(buf, arr, pos, nxt - pos, end)
                continue
            if op == _CHUNK and top:
                self._chunk(buf, body)
            elif op == _CHANNEL:
                (cid,) = _U16.unpack_from(buf, body)
                (sid,) = _U16.unpack_from(buf, body + 2)
                topic, p = _string(buf, body + 4)
                enc, p = _string(buf, p)
                self.channels.setdefault(cid, (topic, enc, sid))
            elif op == _SCHEMA:
                (sid,) = _U16.unpack_from(buf, body)
                name, p = _string(buf, body + 2)
                _enc, p = _string(buf, p)
                data, p = _bytes32(buf, p)
                self.schemas.setdefault(sid, (name, bytes(data)))
            elif op == _METADATA and top:
                name, p = _string(buf, body)
                self.metadata[name], _ = _string_map(buf, p)
            elif op == _FOOTER and top:
                self.footer = True
                return
            pos = nxt

    def _message_run(self, buf: bytes, arr: np.ndarray, pos: int, size: int, end: int) -> int:
        """The message at ``pos`` and every following one of the same size on the same channel
        (the 1 kHz samples are thousands in a row): their framing (opcode, length, channel:
        11 bytes) is compared as rows of one array, not record by record."""
        k_max = (end - pos) // size
        block = arr[pos : pos + k_max * size].reshape(k_max, size)
        same = np.all(block[:, :11] == block[0, :11], axis=1)
        k = int(k_max if same.all() else np.argmin(same))
        run = block[:k]
        (cid,) = _U16.unpack_from(buf, pos + 9)
        log_time = np.ascontiguousarray(run[:, 15:23]).view("<u8").ravel().astype(np.int64)
        publish = np.ascontiguousarray(run[:, 23:31]).view("<u8").ravel().astype(np.int64)
        self.messages.setdefault(cid, []).append((log_time, publish, run[:, 31:]))
        return pos + k * size

    def _chunk(self, buf: bytes, body: int) -> None:
        (uncompressed,) = _U64.unpack_from(buf, body + 16)
        compression, p = _string(buf, body + 28)
        (n,) = _U64.unpack_from(buf, p)
        data = buf[p + 8 : p + 8 + n]
        if compression == "zstd":
            import zstandard

            data = zstandard.ZstdDecompressor().decompress(data, max_output_size=uncompressed)
        elif compression == "lz4":
            import lz4.frame

            data = lz4.frame.decompress(data)
        elif compression:
            raise ValueError(f"chunk compression {compression!r}")
        self.records(data, 0, len(data), top=False)


#: Topics the analysis does not look at: their (large) JSON is not decoded.
NOT_ANALYSED = (topics.SCENE, topics.CAMERA, topics.LOG)


def _samples(rows: np.ndarray, schema_data: bytes | None) -> dict[str, np.ndarray]:
    """The control samples from their payloads as rows of one byte array.

    The first message is decoded by :func:`record.samples.decode` (which knows the layouts the
    recorder writes and falls back to the protobuf library for others); its fields give the
    fixed layout (:func:`record.samples.layout_for`), and every row is read through that
    layout's dtype at once. The framing bytes of every row must equal the first row's and the
    first row must decode to the same values, else this raises.
    """
    first = sample_codec.decode([rows[0].tobytes()], schema_data)
    layout = sample_codec.layout_for(list(first))
    dtype = layout.dtype
    if dtype.itemsize != rows.shape[1]:
        raise ValueError("control samples are not in the recorder's fixed layout")
    rec = (rows if rows.flags.c_contiguous else np.ascontiguousarray(rows)).view(dtype).ravel()
    framing = [n for n in dtype.names if n not in layout.names]
    for name in framing:
        if not np.all(rec[name] == rec[name][0]):
            raise ValueError("control samples change layout")
    for f in layout.fields:
        if f.kind == "bool" and np.any(rec[f.name] > 1):
            raise ValueError(f"control samples: {f.name} is not a bool")
    out = sample_codec.columns(rec, layout)
    for name, col in out.items():
        if col[:1].tobytes() != np.asarray(first[name], col.dtype).tobytes():
            raise ValueError("control samples: the fixed layout does not fit")
    return out


def read_intact(path: str | Path, skip: tuple[str, ...] = NOT_ANALYSED,
                data: bytes | None = None) -> WritingData:
    """Read a writing whose bytes are known to be those the writer closed (see the module);
    messages of the topics in ``skip`` are left out. ``data``: the file's bytes, if already
    read (e.g. to check its hash).

    Raises ``ValueError`` (or another exception) on anything unexpected: the caller then uses
    :func:`~teachingbot_cli.record.reader.read_writing`.
    """
    p = Path(path)
    buf = p.read_bytes() if data is None else data
    if buf[: len(MAGIC)] != MAGIC or buf[-len(MAGIC) :] != MAGIC:
        raise ValueError("not a whole MCAP file")
    walk = _Walk()
    walk.records(buf, len(MAGIC), len(buf) - len(MAGIC), top=True)
    if not walk.footer:
        raise ValueError("no footer")
    out = WritingData(path=p, metadata=walk.metadata)
    for cid, pieces in walk.messages.items():
        topic, enc, sid = walk.channels[cid]
        if topic in skip:
            continue
        schema = walk.schemas.get(sid)
        out.schemas[topic] = schema[0] if schema else ""
        log_time = np.concatenate([p[0] for p in pieces])
        publish = np.concatenate([p[1] for p in pieces])
        in_order = bool(np.all(log_time[1:] >= log_time[:-1]))
        # as the reader: time order, stable
        order = np.arange(len(log_time)) if in_order else np.argsort(log_time, kind="stable")
        if enc == "json":
            payloads = [row.tobytes() for p in pieces for row in p[2]]
            out.messages[topic] = [Message(topic, int(log_time[i]), int(publish[i]),
                                           json.loads(payloads[i])) for i in order]
        elif enc == "protobuf" and topic == topics.CONTROL:
            if len({p[2].shape[1] for p in pieces}) != 1:
                raise ValueError("control samples of different sizes")
            rows = np.concatenate([p[2] for p in pieces])
            arrays = _samples(rows if in_order else rows[order], schema[1] if schema else None)
            arrays["log_time"] = log_time if in_order else log_time[order]
            t = arrays.get("t")
            if t is not None and len(t) > 2:
                dt = np.diff(t)
                if np.any(dt > 1.5 * np.median(dt)):
                    raise ValueError("gaps in the control samples")  # the reader reports them
            out.samples = arrays
        else:
            raise ValueError(f"{topic}: encoding {enc!r}")
    out.finished = out.writing is not None
    return out
