"""Read writings back: metadata, messages by topic as dicts, the 1 kHz samples as arrays.

The reader never trusts a file to be whole. It walks the file front to back with ``mcap``'s
non-seeking stream reader (so a missing summary or footer costs nothing), takes each chunk as a
unit — a chunk whose CRC or compression is damaged is skipped and named, the chunks after it
are still read — checks the data-section and attachment CRCs, and stops at the first byte it
cannot parse, keeping everything before it. Whatever was skipped is listed in
:attr:`WritingData.problems`; reading never raises for a damaged file (only for a path that is
not a file). A ``.partial`` file is read the same way but is never ``finished``.
"""

from __future__ import annotations

import io
import json
import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from teachingbot_cli.errors import DataError
from teachingbot_cli.record import samples as sample_codec
from teachingbot_cli.record import topics
from teachingbot_cli.record.manifest import (
    SessionManifest,
    check_files,
    entry_path,
    load_manifest,
)
from teachingbot_cli.record.writer import PARTIAL_SUFFIX

MAGIC = b"\x89MCAP0\r\n"


@dataclass(frozen=True)
class Message:
    """One decoded message: MCAP times (ns) and the message as a dict."""

    topic: str
    log_time: int
    publish_time: int
    data: dict[str, Any]


@dataclass(frozen=True)
class Attachment:
    name: str
    media_type: str
    log_time: int
    data: bytes


@dataclass
class WritingData:
    """What could be read from one writing's file.

    ``finished`` is true only for a ``.mcap`` (not ``.partial``) file that was read to its
    footer with nothing skipped and holds its ``/writing`` message. ``samples`` maps each
    control-sample field (``t``, ``x``, …) to an array over ticks, plus ``log_time`` (ns).
    """

    path: Path
    finished: bool = False
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, Attachment] = field(default_factory=dict)
    messages: dict[str, list[Message]] = field(default_factory=dict)
    samples: dict[str, np.ndarray] = field(default_factory=dict)
    schemas: dict[str, str] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)

    def topic(self, name: str) -> list[dict[str, Any]]:
        """The messages of topic ``name`` as dicts, in time order (empty if none)."""
        return [m.data for m in self.messages.get(name, [])]

    @property
    def writing(self) -> dict[str, Any] | None:
        """The ``/writing`` message (what the writing was and how it ended), if present."""
        msgs = self.messages.get(topics.WRITING)
        return msgs[-1].data if msgs else None

    @property
    def meta(self) -> dict[str, str]:
        """The writing's description as stored at open (survives a cut file)."""
        return self.metadata.get("teachingbot.writing", {})

    def report(self) -> str:
        """One line per problem, naming the file; ``ok`` if nothing was skipped."""
        if not self.problems:
            return f"{self.path}: ok"
        return "\n".join(f"{self.path}: {p}" for p in self.problems)


def is_partial(path: str | os.PathLike[str]) -> bool:
    return str(path).endswith(PARTIAL_SUFFIX)


def read_writing(path: str | os.PathLike[str], *, decode_samples: bool = True) -> WritingData:
    """Read one writing's MCAP file as far as it is readable (see the module docstring)."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise DataError(f"{p}: no such recording") from None
    except IsADirectoryError:
        raise DataError(f"{p}: is a folder, expected an .mcap file") from None
    except OSError as e:
        raise DataError(f"{p}: cannot be read ({e.strerror})") from None
    out = WritingData(path=p)
    if is_partial(p):
        out.problems.append("unfinished writing (.partial): recording did not close cleanly")
    state = _Scan(raw, out)
    state.run()
    state.decode(decode_samples)
    out.finished = (not is_partial(p) and state.footer_seen and not out.problems
                    and out.writing is not None)
    return out


class _Scan:
    """One pass over the records of a file, collecting what it can."""

    def __init__(self, raw: bytes, out: WritingData):
        self.raw = raw
        self.out = out
        self.schemas: dict[int, Any] = {}
        self.channels: dict[int, Any] = {}
        self.pending: list[Any] = []  # mcap Message records, decoded after the scan
        self.footer_seen = False
        self.data_end_seen = False
        self.stopped = False

    def problem(self, text: str) -> None:
        self.out.problems.append(text)

    def run(self) -> None:
        from mcap.records import (
            Attachment as AttachmentRecord,
        )
        from mcap.records import (
            Channel,
            Chunk,
            DataEnd,
            Footer,
            Metadata,
            Schema,
        )
        from mcap.records import (
            Message as MessageRecord,
        )
        from mcap.stream_reader import StreamReader

        raw = self.raw
        size = len(raw)
        if size < len(MAGIC):
            self.problem(f"file has only {size} bytes: nothing recorded")
            return
        if raw[: len(MAGIC)] != MAGIC:
            self.problem("bad MCAP magic at the start (damaged or not an MCAP file); "
                         "reading on from byte 8")
        stream = io.BytesIO(raw)
        stream.seek(len(MAGIC))
        reader = StreamReader(stream, skip_magic=True, emit_chunks=True,
                              record_size_limit=size)
        records = reader.records
        while True:
            start = stream.tell()
            try:
                rec = next(records)
            except StopIteration:
                break
            except Exception as e:  # any parse failure ends the readable part
                self.problem(self._stop_reason(start, e))
                break
            end = stream.tell()
            if isinstance(rec, Chunk):
                self._chunk(rec, start)
            elif isinstance(rec, Schema):
                self.schemas.setdefault(rec.id, rec)
            elif isinstance(rec, Channel):
                self.channels.setdefault(rec.id, rec)
            elif isinstance(rec, MessageRecord):
                self.pending.append(rec)
            elif isinstance(rec, Metadata):
                self.out.metadata[rec.name] = dict(rec.metadata)
            elif isinstance(rec, AttachmentRecord):
                self._attachment(rec, start, end)
            elif isinstance(rec, DataEnd):
                self.data_end_seen = True
                crc = zlib.crc32(raw[:start])
                if rec.data_section_crc and rec.data_section_crc != crc:
                    self.problem(f"data-section CRC mismatch (bytes before {start} are "
                                 "damaged; what was read from them may be wrong)")
            elif isinstance(rec, Footer):
                self.footer_seen = True
                if raw[end : end + len(MAGIC)] != MAGIC:
                    self.problem("bad MCAP magic at the end")
                break
        if not self.footer_seen and not self.stopped:
            self.problem("no footer: the file was cut short or is still being written")

    def _stop_reason(self, start: int, e: Exception) -> str:
        """Say why reading stopped at record ``start`` and what that cost."""
        self.stopped = True
        size = len(self.raw)
        lost = f"the remaining {size - start} bytes are lost"
        if self.data_end_seen:
            lost = "the summary section is unreadable, no recorded data is lost"
        head = self.raw[start : start + 9]
        if len(head) < 9 or start + 9 + struct.unpack("<Q", head[1:])[0] > size:
            return f"file is cut: the record at byte {start} runs past the end ({size} bytes); {lost}"
        return f"unreadable record at byte {start} of {size} ({_describe(e)}); {lost}"

    def _chunk(self, chunk: Any, start: int) -> None:
        from mcap.records import Channel, Schema
        from mcap.records import Message as MessageRecord
        from mcap.stream_reader import breakup_chunk

        try:
            _check_chunk_size(chunk)
            records = breakup_chunk(chunk, validate_crc=True)
        except Exception as e:
            span = _span(chunk.message_start_time, chunk.message_end_time)
            self.problem(f"damaged chunk at byte {start} ({_describe(e)}): its messages "
                         f"{span} are skipped")
            return
        for rec in records:
            if isinstance(rec, Schema):
                self.schemas.setdefault(rec.id, rec)
            elif isinstance(rec, Channel):
                self.channels.setdefault(rec.id, rec)
            elif isinstance(rec, MessageRecord):
                self.pending.append(rec)

    def _attachment(self, rec: Any, start: int, end: int) -> None:
        stored = struct.unpack("<I", self.raw[end - 4 : end])[0]
        if stored and zlib.crc32(self.raw[start + 9 : end - 4]) != stored:
            self.problem(f"attachment {rec.name!r} at byte {start} is damaged (CRC): skipped")
            return
        self.out.attachments[rec.name] = Attachment(rec.name, rec.media_type, rec.log_time,
                                                    bytes(rec.data))

    def decode(self, decode_samples: bool) -> None:
        by_channel: dict[int, list[Any]] = {}
        unknown = 0
        for m in self.pending:
            if m.channel_id in self.channels:
                by_channel.setdefault(m.channel_id, []).append(m)
            else:
                unknown += 1
        if unknown:
            self.problem(f"{unknown} message(s) on unknown channels skipped (their channel "
                         "record was damaged)")
        for cid, msgs in by_channel.items():
            ch = self.channels[cid]
            schema = self.schemas.get(ch.schema_id)
            self.out.schemas[ch.topic] = schema.name if schema else ""
            msgs.sort(key=lambda m: m.log_time)
            if ch.message_encoding == "json":
                self._decode_json(ch.topic, msgs)
            elif ch.message_encoding == "protobuf" and ch.topic == topics.CONTROL:
                if decode_samples:
                    self._decode_samples(msgs, schema.data if schema else None)
            else:
                self.problem(f"{ch.topic}: {len(msgs)} message(s) in encoding "
                             f"{ch.message_encoding!r} not decoded")

    def _decode_json(self, topic: str, msgs: list[Any]) -> None:
        out = []
        bad = 0
        for m in msgs:
            try:
                data = json.loads(m.data)
            except (UnicodeDecodeError, json.JSONDecodeError):
                bad += 1
                continue
            if not isinstance(data, dict):
                bad += 1
                continue
            out.append(Message(topic, m.log_time, m.publish_time, data))
        if bad:
            self.problem(f"{topic}: {bad} message(s) not valid JSON, skipped")
        self.out.messages[topic] = out

    def _decode_samples(self, msgs: list[Any], schema_data: bytes | None) -> None:
        try:
            arrays = sample_codec.decode([m.data for m in msgs], schema_data)
        except Exception as e:
            self.problem(f"{topics.CONTROL}: {len(msgs)} samples not decodable ({_describe(e)})")
            return
        arrays["log_time"] = np.fromiter((m.log_time for m in msgs), dtype=np.int64,
                                         count=len(msgs))
        self.out.samples = arrays
        t = arrays.get("t")
        if t is not None and len(t) > 2:
            dt = np.diff(t)
            step = float(np.median(dt))
            gaps = np.flatnonzero(dt > 1.5 * step) if step > 0 else np.array([], int)
            if len(gaps):
                missing = int(np.sum(np.rint(dt[gaps] / step) - 1))
                # a real arm's clock may skip a tick (a state the client never saw); the
                # writer records how many, and those gaps are the robot's, not lost samples
                if missing != self._skipped_by_robot():
                    self.problem(f"{topics.CONTROL}: {len(gaps)} gap(s) in the samples, about "
                                 f"{missing} tick(s) missing (first after t = "
                                 f"{t[gaps[0]]:.3f} s)")

    def _skipped_by_robot(self) -> int:
        """Ticks the robot's clock skipped during the writing, as its writer recorded them
        (``robot_loop`` metadata of a writing on a real arm; 0 in simulation)."""
        try:
            return int(self.out.metadata.get("robot_loop", {}).get("skipped_ticks", "0"))
        except ValueError:
            return 0


#: A chunk claiming to decompress to more than this is taken as damaged (the writer's chunks
#: are ~1 MiB), so a flipped length byte cannot make the reader allocate gigabytes.
MAX_CHUNK_BYTES = 256 << 20


def _check_chunk_size(chunk: Any) -> None:
    declared = [chunk.uncompressed_size]
    if chunk.compression == "zstd":
        import zstandard

        size = zstandard.get_frame_parameters(chunk.data).content_size
        if size != zstandard.CONTENTSIZE_UNKNOWN:
            declared.append(size)
    elif chunk.compression == "lz4":
        import lz4.frame

        size = lz4.frame.get_frame_info(chunk.data).get("content_size") or 0
        if size:  # 0: the frame does not store its size
            declared.append(size)
    if max(declared) > MAX_CHUNK_BYTES or len(set(declared)) > 1:
        raise ValueError(f"implausible chunk size {declared}")


def _span(t0: int, t1: int) -> str:
    return f"from log time {t0} to {t1} ns"


def _describe(e: Exception) -> str:
    text = str(e).strip()
    return f"{type(e).__name__}: {text}" if text else type(e).__name__


# ---------------------------------------------------------------------------------------------
# Session folders


@dataclass
class SessionData:
    """A session folder read back: its manifest, each listed writing, and what is wrong."""

    folder: Path
    manifest: SessionManifest
    writings: dict[str, WritingData]
    problems: list[str]

    @property
    def unfinished(self) -> list[Path]:
        return sorted(self.folder.glob(f"*.mcap{PARTIAL_SUFFIX}"))


def read_session(folder: str | os.PathLike[str], *, decode_samples: bool = True) -> SessionData:
    """Read a session folder: the manifest (a damaged one raises a one-line DataError), every
    writing it lists, files missing or changed since they were listed, unfinished ``.partial``
    files and ``.mcap`` files the manifest does not list."""
    folder = Path(folder)
    manifest = load_manifest(folder)
    problems = check_files(folder, manifest)
    writings: dict[str, WritingData] = {}
    for w in manifest.writings:
        path = entry_path(folder, w)
        if path is None or not path.is_file():
            continue
        data = read_writing(path, decode_samples=decode_samples)
        writings[w.key] = data
        problems.extend(f"{w.key}: {p}" for p in data.problems)
    listed = {w.file for w in manifest.writings}
    for p in sorted(folder.glob(f"*.mcap{PARTIAL_SUFFIX}")):
        problems.append(f"{p.name}: unfinished writing (not listed, not analysed)")
    for p in sorted(folder.glob("*.mcap")):
        if p.relative_to(folder).as_posix() not in listed:
            problems.append(f"{p.name}: finished file not listed in the manifest (not analysed)")
    return SessionData(folder, manifest, writings, problems)
