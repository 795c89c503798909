"""``tb view``: a recorded session replayed to the live view's server.

The session folder's writings are read in the manifest's order (with the robust reader: a
damaged file plays as far as it can be read, and says what was skipped) and sent on the same
channels a live session uses: every JSON message with its recorded bytes, topic, schema and
time; the control samples decimated as the live stream decimates them (every ``1/rate_hz`` s of
the writing's time — each a message of the file, byte for byte); the pen tip, the workspace and
the session's progress as the live view derives them.

Within a writing the messages keep their recorded spacing, divided by ``speed``; between two
writings the replay waits ``gap_s`` (a real session's pauses, or a simulated session's 100 s
slots, are not replayed). Time stamps stay those of the files.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from teachingbot_cli.errors import DataError, TBError
from teachingbot_cli.live import progress as live_progress
from teachingbot_cli.live import scene
from teachingbot_cli.live.stream import DEFAULT_RATE_HZ, PEN_HZ, decimation
from teachingbot_cli.record import samples as sample_codec
from teachingbot_cli.record import schemas, topics
from teachingbot_cli.record.manifest import entry_path

Item = tuple[int, int, str, str, bytes]  #: (log time, order, topic, schema name, payload)


@dataclass
class ReplayResult:
    writings: int = 0
    messages: int = 0
    problems: list[str] = field(default_factory=list)


class Replay:
    """A session folder to replay; checked on construction (one-line errors)."""

    def __init__(self, folder: str | Path, *, start: str | None = None):
        from teachingbot_cli.record.manifest import check_files, load_manifest

        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise DataError(f"{self.folder}: no such session folder (give RUNS/<protocol>/"
                            "<participant>)")
        self.manifest = load_manifest(self.folder)
        entries = list(self.manifest.writings)
        if not entries:
            raise DataError(f"{self.folder}: the session has no recorded writings yet")
        if start is not None:
            keys = [w.key for w in entries]
            if start not in keys:
                raise TBError(f"--from {start!r}: {self.folder} has no such writing (its first "
                              f"are {', '.join(keys[:3])}, …)")
            entries = entries[keys.index(start):]
        self.entries = entries
        self.problems = list(check_files(self.folder, self.manifest))
        self.repetitions, self.iterations = _phase_counts(self.folder)

    # -- before playing -----------------------------------------------------------------------
    def advertise(self, server) -> None:
        """Open the channels the files use (read from their summaries), so that a client can
        subscribe before anything plays."""
        from mcap.reader import make_reader

        seen: dict[str, str] = {}
        for w in self.entries:
            path = entry_path(self.folder, w)
            if path is None:  # outside the session folder: never read (check_files says so)
                continue
            try:
                with open(path, "rb") as f:
                    summary = make_reader(f).get_summary()
            except Exception:  # a damaged file: its channels open when it plays
                continue
            if summary is None:
                continue
            for ch in summary.channels.values():
                sch = summary.schemas.get(ch.schema_id)
                if sch is not None and sch.name in schemas.SCHEMAS:
                    seen.setdefault(ch.topic, sch.name)
        for topic, name in seen.items():
            server.channel(topic, name)
        server.channel(live_progress.PROGRESS, live_progress.SESSION_PROGRESS)
        server.channel(scene.WORKSPACE, "foxglove.SceneUpdate")
        if topics.CONTROL in seen:
            server.channel(scene.PEN, "foxglove.SceneUpdate")

    # -- playing ------------------------------------------------------------------------------
    def run(self, server, *, speed: float = 1.0, rate_hz: float = DEFAULT_RATE_HZ,
            gap_s: float = 1.0, stop: threading.Event | None = None,
            say: Callable[[str], None] | None = None) -> ReplayResult:
        """Play the writings to ``server``; returns what was sent and what could not be read."""
        from teachingbot_cli.record.reader import read_writing

        if not speed > 0:
            raise TBError(f"--speed {speed!r}: must be positive")
        stop = stop or threading.Event()
        out = ReplayResult(problems=list(self.problems))
        for p in self.problems:
            (say or (lambda _m: None))(f"warning: {p}")
        tracker = live_progress.ProgressTracker()
        m = self.manifest
        tracker.start({"participant": m.participant.id, "characters": m.plan.characters,
                       "methods": m.plan.methods, "repetitions": self.repetitions,
                       "iterations": self.iterations,
                       "total": len(m.plan.characters) * (2 * self.repetitions + self.iterations),
                       "done": len(m.writings) - len(self.entries)})
        clock = time.monotonic()
        page = None
        for w in self.entries:
            if stop.is_set():
                break
            path = entry_path(self.folder, w)
            if path is None:  # reported by check_files among the problems
                continue
            try:
                data = read_writing(path)
            except DataError as e:
                out.problems.append(str(e))
                continue
            for p in data.problems:
                out.problems.append(f"{w.key}: {p}")
                if say:
                    say(f"warning: {w.key}: {p}")
            meta = data.meta
            start_ns = _start_ns(data)
            guided = meta.get("guided") == "True" or bool(len(data.samples.get("t", ())))
            items = list(_messages(data, start_ns, rate_hz))
            extra = _json(meta.get("extra", "{}"))
            if extra.get("page") and extra["page"] != page:
                page = extra["page"]
                items.append((start_ns, -1, scene.WORKSPACE, "foxglove.SceneUpdate",
                              schemas.encode_json(scene.workspace(page, start_ns))))
            tracker.writing_opened(w.key, meta.get("method", m.plan.methods.get(
                w.key.split("/")[0], "")), guided)
            items.append((start_ns, -2, live_progress.PROGRESS, live_progress.SESSION_PROGRESS,
                          schemas.encode_json(tracker.message())))
            items.sort(key=lambda it: (it[0], it[1]))
            end_ns = items[-1][0]
            tracker.writing_done(w.key, w.status, len(m.writings) - len(self.entries)
                                 + out.writings + 1)
            if w is self.entries[-1]:
                tracker.finished()
            items.append((end_ns, 1 << 30, live_progress.PROGRESS,
                          live_progress.SESSION_PROGRESS, schemas.encode_json(tracker.message())))
            server.begin_writing(start_ns)
            clock = self._play(server, items, clock, speed, stop)
            out.writings += 1
            out.messages += len(items)
            if not stop.wait(gap_s if w is not self.entries[-1] else 0):
                clock = time.monotonic()
        return out

    @staticmethod
    def _play(server, items: list[Item], clock: float, speed: float,
              stop: threading.Event) -> float:
        first = items[0][0]
        for ns, _, topic, schema, payload in items:
            due = clock + (ns - first) / 1e9 / speed
            wait = due - time.monotonic()
            if wait > 0 and stop.wait(wait):
                break
            server.publish(topic, schema, payload, ns)
        return time.monotonic()


def _messages(data, start_ns: int, rate_hz: float) -> Iterator[Item]:
    """The writing's messages as the live view sends them."""
    for topic, msgs in data.messages.items():
        schema = data.schemas.get(topic, "")
        if schema not in schemas.SCHEMAS:
            continue
        for i, msg in enumerate(msgs):
            yield msg.log_time, i, topic, schema, schemas.encode_json(msg.data)
    s = data.samples
    t = s.get("t")
    if t is None or len(t) == 0:
        return
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1e-3
    ticks = np.rint(np.asarray(t) / dt).astype(np.int64)
    idx = np.flatnonzero(ticks % decimation(dt, rate_hz) == 0)
    if len(idx) == 0:
        return
    fields = {f.name: s[f.name][idx] for f in schemas.SAMPLE_FIELDS if f.name in s}
    rows = sample_codec.encode_rows(fields)
    ns = s["log_time"][idx]
    for i, (row, n) in enumerate(zip(rows, ns.tolist(), strict=True)):
        yield int(n), i, topics.CONTROL, schemas.CONTROL_SAMPLE, row.tobytes()
    # the pen as the live stream moves it on the robot: one update per 1/PEN_HZ s
    x, contact = fields["x"], fields.get("pen_contact")
    batch = np.floor(np.asarray(fields["t"]) * PEN_HZ).astype(np.int64)
    cuts = np.flatnonzero(np.diff(batch)) + 1
    previous = None
    for j, (a, b) in enumerate(zip(np.r_[0, cuts], np.r_[cuts, len(idx)], strict=True)):
        n_last = int(ns[b - 1])
        msg = scene.pen(x[a:b], None if contact is None else contact[a:b], n_last, j, previous)
        previous = x[b - 1]
        yield n_last, b - 1, scene.PEN, "foxglove.SceneUpdate", schemas.encode_json(msg)


def _start_ns(data) -> int:
    try:
        return int(data.meta["start_ns"])
    except (KeyError, ValueError):
        times = [m.log_time for msgs in data.messages.values() for m in msgs]
        return min(times) if times else 0


def _json(text: str) -> dict[str, Any]:
    try:
        value = json.loads(text)
    except ValueError:
        return {}
    return value if isinstance(value, dict) else {}


def _phase_counts(folder: Path) -> tuple[int, int]:
    """L and M of the protocol the session ran under (its ``protocol.json``; 0 if unknown)."""
    try:
        study = json.loads((folder / "protocol.json").read_text(encoding="utf-8"))["study"]
        return int(study["repetitions"]), int(study["iterations"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0, 0
