"""Record one writing to one MCAP file.

A session records each writing in its own file, so an interrupted session loses at most the
writing in progress. The file is written as ``<name>.mcap.partial`` and becomes ``<name>.mcap``
only when :meth:`WritingRecorder.close` has finished it, flushed it and fsync'd it; a writing
that fails part-way keeps the ``.partial`` name (with whatever it holds, for inspection), so
nothing incomplete looks finished.

Times: the recorder is opened with the writing's start (``start_ns``, Unix nanoseconds); every
message is given ``t``, seconds since that start, and gets ``log_time = publish_time =
start_ns + round(t·1e9)``. Times must not go backwards within a topic (Foxglove and the
reader rely on it).

Usage::

    with WritingRecorder(folder / "003_u6728_teaching_2.mcap", meta) as rec:
        rec.waypoints(topics.TRAINING, plan.training)
        rec.stiffness(k_d, b_d)
        rec.samples(t, {"x": x, "v": v, ...})
        rec.close("completed")            # or leave the block: closes as completed
"""

from __future__ import annotations

import base64
import contextlib
import hashlib
import json
import os
import platform
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from teachingbot_cli import __version__
from teachingbot_cli.characters.types import Waypoints
from teachingbot_cli.errors import naming_path
from teachingbot_cli.record import samples as sample_codec
from teachingbot_cli.record import schemas, topics
from teachingbot_cli.record.mcap_batch import (
    MESSAGE_HEADER,
    add_framed_messages,
    use_chunk_zstd_level,
)

PARTIAL_SUFFIX = ".partial"

#: Which schema each fixed topic uses (waypoint topics share ``teachingbot.Waypoints``).
TOPIC_SCHEMAS = {
    topics.WRITING: "teachingbot.Writing",
    topics.EVENTS: "teachingbot.Event",
    topics.LOG: "foxglove.Log",
    topics.CAMERA: "foxglove.CompressedImage",
    topics.STIFFNESS: "teachingbot.Stiffness",
    topics.CONTROL: schemas.CONTROL_SAMPLE,
    topics.SAFETY: "teachingbot.SafetyEvent",
    topics.QUESTIONNAIRE: "teachingbot.Questionnaire",
    topics.SCENE: "foxglove.SceneUpdate",
    **{t: "teachingbot.Waypoints" for t in topics.WAYPOINT_TOPICS},
}

_SCENE_COLOURS = {  # r, g, b: reference blue, written red, plan black/purple
    topics.REFERENCE: (0.1, 0.35, 0.9),
    topics.WRITTEN: (0.85, 0.15, 0.1),
    topics.TRAINING: (0.0, 0.0, 0.0),
    topics.VIAPOINTS: (0.9, 0.1, 0.1),
    topics.STYLE_MEAN: (0.85, 0.4, 0.1),
    topics.POSTERIOR: (0.5, 0.1, 0.6),
}


@dataclass(frozen=True)
class WritingMeta:
    """What a writing is: the runner fills it in; it goes into the file twice (an MCAP metadata
    record at open, so a cut file still says what it was, and the ``/writing`` message at close)."""

    participant: str
    char: str
    method: str
    phase: str
    trial: int
    key: str
    protocol_name: str
    protocol_digest: str
    iteration: int | None = None
    guided: bool = False
    extra: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class SafetyEvent:
    """A safety rule that acted ``count`` times, first at control tick ``tick`` (``t`` seconds
    into the writing); ``value`` is the worst measured value against ``limit`` (NaN: none)."""

    t: float
    tick: int
    rule: str
    value: float
    limit: float
    action: str
    message: str = ""
    count: int = 1
    unit: str = ""


def writing_filename(index: int, key: str) -> str:
    """A file name a person can read for the ``index``-th writing with ``key`` (e.g.
    ``木/pretest/2`` → ``003_木_pretest_2.mcap``), ordered by index in a listing. Letters and
    digits of any script are kept (file systems store UTF-8 names); separators become ``_`` and
    anything else ``uXXXX``, so the name has no spaces, slashes or shell specials."""
    parts = []
    for ch in key:
        if ch.isalnum() or ch in "-.":
            parts.append(ch)
        elif ch in "/_ ":
            parts.append("_")
        else:
            parts.append(f"u{ord(ch):04x}")
    return f"{index:03d}_{''.join(parts)}.mcap"


class WritingRecorder:
    """An MCAP file being written for one writing (see the module docstring).

    ``validate=True`` checks every JSON message against its schema before writing (needs the
    ``jsonschema`` package; slower, for tests and new integrations).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        meta: WritingMeta,
        *,
        start_ns: int | None = None,
        compression: str = "zstd",
        chunk_size: int = 1 << 20,
        validate: bool = False,
    ):
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        if self.path.suffix != ".mcap":
            raise ValueError(f"{self.path}: a writing's file must end in .mcap")
        self.partial_path = self.path.with_name(self.path.name + PARTIAL_SUFFIX)
        self.meta = meta
        self.start_ns = time.time_ns() if start_ns is None else int(start_ns)
        self.validate = validate
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE}
        if compression not in comp:
            raise ValueError(f"compression {compression!r}: use one of {', '.join(comp)}")
        if compression == "zstd":
            use_chunk_zstd_level()
        self.partial_path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.partial_path, "wb")  # noqa: SIM115 - closed in close()/abandon()
        self._hashed = _HashingWriter(self._file)
        #: SHA-256 (hex) of the finished file, hashed as it was written (the manifest lists it
        #: without reading the file back); None until :meth:`close`.
        self.sha256: str | None = None
        self._writer = Writer(self._hashed, chunk_size=chunk_size, compression=comp[compression],
                              enable_data_crcs=True)
        self._writer.start(profile="", library=f"teachingbot {__version__}")
        self._schema_ids: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._last_time: dict[str, int] = {}
        self._sequence: dict[str, int] = {}
        self._latest_t = 0.0
        self._n_samples = 0
        self._scene: dict[str, dict[str, Any]] = {}
        self.closed = False
        #: Called as ``tap(topic, schema name, payload, log_time)`` after each JSON message is
        #: written (a live view); whatever it raises is dropped, the file never depends on it.
        self.tap: Callable[[str, str, bytes, int], None] | None = None
        self._writer.add_metadata("teachingbot.writing", _meta_strings(meta, self.start_ns))
        self._writer.add_metadata("teachingbot.software", {
            "teachingbot": __version__, "python": platform.python_version(),
            "numpy": np.__version__,
        })

    # -- context manager -----------------------------------------------------------------------

    def __enter__(self) -> WritingRecorder:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if isinstance(exc, OSError) and exc.filename is None:
            exc.filename = str(self.partial_path)  # a failed write or fsync names no file
        if self.closed:
            return
        if exc_type is None:
            with naming_path(self.partial_path):
                self.close("completed")
        else:
            self.abandon(f"{exc_type.__name__}: {exc}")

    # -- channels and timing -------------------------------------------------------------------

    def _channel(self, topic: str, schema_name: str) -> int:
        cid = self._channels.get(topic)
        if cid is not None:
            return cid
        if not topic.startswith("/"):
            raise ValueError(f"topic {topic!r} must start with '/'")
        sid = self._schema_ids.get(schema_name)
        if sid is None:
            if schema_name == schemas.CONTROL_SAMPLE:
                sid = self._writer.register_schema(schema_name, "protobuf",
                                                   sample_codec.file_descriptor_set())
            else:
                sid = self._writer.register_schema(schema_name, "jsonschema",
                                                   schemas.schema_bytes(schema_name))
            self._schema_ids[schema_name] = sid
        encoding = "protobuf" if schema_name == schemas.CONTROL_SAMPLE else "json"
        cid = self._writer.register_channel(topic, encoding, sid,
                                            metadata={"teachingbot.schema": schema_name})
        self._channels[topic] = cid
        return cid

    def _ns(self, t: float) -> int:
        t = float(t)
        if not np.isfinite(t) or t < 0:
            raise ValueError(f"message time t = {t!r} s: must be finite and ≥ 0")
        return self.start_ns + int(round(t * 1e9))

    def _check_order(self, topic: str, first_ns: int, last_ns: int) -> None:
        prev = self._last_time.get(topic)
        if prev is not None and first_ns < prev:
            raise ValueError(f"{topic}: time went backwards ({(prev - first_ns) / 1e9:.6f} s)")
        self._last_time[topic] = last_ns

    def _write_json(self, topic: str, schema_name: str, message: Mapping[str, Any],
                    t: float) -> None:
        self._ensure_open()
        if self.validate:
            errors = schemas.validation_errors(schema_name, message)
            if errors:
                raise ValueError(f"{topic}: message breaks {schema_name}: {errors[0]}")
        cid = self._channel(topic, schema_name)
        ns = self._ns(t)
        self._check_order(topic, ns, ns)
        data = schemas.encode_json(message)
        seq = self._sequence.get(topic, 0)
        self._writer.add_message(cid, ns, data, ns, seq)
        self._sequence[topic] = seq + 1
        self._latest_t = max(self._latest_t, float(t))
        if self.tap is not None:
            with contextlib.suppress(Exception):
                self.tap(topic, schema_name, data, ns)

    def _ensure_open(self) -> None:
        if self.closed:
            raise ValueError(f"{self.path}: recorder already closed")

    def _time(self, t: float) -> dict[str, int]:
        ns = self._ns(t)
        return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}

    # -- messages ------------------------------------------------------------------------------

    def event(self, kind: str, *, t: float, actor: str = "system", reason: str = "",
              phase: str | None = None, trial: int | None = None,
              data: Mapping[str, Any] | None = None, log_level: str = "INFO") -> None:
        """A phase/trial marker or an operator action (``pause``, ``skip``, ``abort`` …), also
        shown as a ``/log`` line."""
        msg = {
            "t": float(t), "kind": kind, "actor": actor,
            "phase": self.meta.phase if phase is None else phase,
            "trial": self.meta.trial if trial is None else trial,
            "key": self.meta.key, "reason": reason, "data": _plain(dict(data or {})),
        }
        self._write_json(topics.EVENTS, "teachingbot.Event", msg, t)
        text = f"{actor} {kind}" + (f": {reason}" if reason else "")
        self._log(text, t=t, level=log_level)

    def _log(self, message: str, *, t: float, level: str) -> None:
        self._write_json(topics.LOG, "foxglove.Log", {
            "timestamp": self._time(t), "level": schemas.LOG_LEVELS[level],
            "message": message, "name": "teachingbot", "file": "", "line": 0,
        }, t)

    def waypoints(self, topic: str, wp: Waypoints, *, t: float = 0.0,
                  variance: Sequence[np.ndarray] | None = None,
                  phase: Sequence[np.ndarray] | None = None,
                  status: Sequence[str] | str = "ok", frame: str | None = None) -> None:
        """A waypoint set (reference, written, training, via-points, style or posterior mean):
        per stroke the points, optionally their phase and per-axis variance, and a status."""
        frame = frame or ("image" if wp.unit == "px" else "workspace")
        n = len(wp)
        statuses = [status] * n if isinstance(status, str) else list(status)
        for name, seq in (("variance", variance), ("phase", phase), ("status", statuses)):
            if seq is not None and len(seq) != n:
                raise ValueError(f"{topic}: {name} has {len(seq)} entries for {n} strokes")
        strokes = []
        for i, s in enumerate(wp.strokes):
            entry: dict[str, Any] = {"points": s.tolist(), "status": statuses[i]}
            if phase is not None:
                entry["phase"] = _column(phase[i], len(s), f"{topic}: phase of stroke {i}")
            if variance is not None:
                v = np.asarray(variance[i], dtype=float)
                if v.shape != s.shape:
                    raise ValueError(f"{topic}: variance of stroke {i} has shape {v.shape}, "
                                     f"expected {s.shape}")
                entry["variance"] = v.tolist()
            strokes.append(entry)
        msg = {"t": float(t), "unit": wp.unit, "frame": frame, "n_points": wp.n_points,
               "strokes": strokes}
        self._write_json(topic, "teachingbot.Waypoints", msg, t)
        if wp.unit == "m":
            self._scene_entity(topic, wp, t)

    def _scene_entity(self, topic: str, wp: Waypoints, t: float) -> None:
        r, g, b = _SCENE_COLOURS.get(topic, (0.3, 0.3, 0.3))
        colour = {"r": r, "g": g, "b": b, "a": 1.0}
        identity = {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                    "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}
        entity: dict[str, Any] = {
            "timestamp": self._time(t), "frame_id": "workspace", "id": topic,
            "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False,
            "metadata": [{"key": "topic", "value": topic}],
            **{kind: [] for kind in schemas.SCENE_PRIMITIVES},
        }
        if topic == topics.VIAPOINTS:
            for s in wp.strokes:
                for x, y in s.tolist():
                    entity["spheres"].append({
                        "pose": {"position": {"x": x, "y": y, "z": 0.0},
                                 "orientation": identity["orientation"]},
                        "size": {"x": 0.004, "y": 0.004, "z": 0.004}, "color": colour})
        else:
            for s in wp.strokes:
                entity["lines"].append({
                    "type": schemas.LINE_STRIP, "pose": identity, "thickness": 2.0,
                    "scale_invariant": True,
                    "points": [{"x": x, "y": y, "z": 0.0} for x, y in s.tolist()],
                    "color": colour, "colors": [], "indices": []})
        self._write_json(topics.SCENE, "foxglove.SceneUpdate",
                         {"deletions": [], "entities": [entity]}, t)

    def stiffness(self, k_d: Sequence[np.ndarray], b_d: Sequence[np.ndarray], *,
                  k_r: Sequence[np.ndarray] | None = None,
                  k_s: Sequence[np.ndarray] | None = None, t: float = 0.0,
                  iteration: int | None = None, axes: Sequence[str] = ("x", "y", "z"),
                  damping_law: str = "") -> None:
        """The impedance schedule: per stroke ``(n_s, n_axes)`` arrays of K_d, B_d (and K_r,
        K_s if known)."""
        n = len(k_d)
        parts = {"k_d": k_d, "b_d": b_d, "k_r": k_r, "k_s": k_s}
        strokes: list[dict[str, Any]] = [{} for _ in range(n)]
        for name, seq in parts.items():
            if seq is None:
                continue
            if len(seq) != n:
                raise ValueError(f"stiffness: {name} has {len(seq)} strokes, k_d has {n}")
            for i, a in enumerate(seq):
                arr = np.asarray(a, dtype=float)
                if arr.ndim != 2 or arr.shape[1] != len(axes):
                    raise ValueError(f"stiffness: {name} of stroke {i} has shape {arr.shape}, "
                                     f"expected (n, {len(axes)})")
                if len(arr) != len(np.asarray(k_d[i])):
                    raise ValueError(f"stiffness: {name} of stroke {i} has {len(arr)} waypoints, "
                                     f"k_d has {len(np.asarray(k_d[i]))}")
                strokes[i][name] = arr.tolist()
        msg = {"t": float(t), "iteration": iteration, "axes": list(axes),
               "damping_law": damping_law, "strokes": strokes}
        self._write_json(topics.STIFFNESS, "teachingbot.Stiffness", msg, t)

    def image(self, image: bytes | np.ndarray, *, t: float, topic: str = topics.CAMERA,
              frame_id: str = "camera") -> None:
        """The writing as ``foxglove.CompressedImage`` (PNG): PNG bytes, or a uint8 array
        (grey ``(h, w)`` or BGR ``(h, w, 3)``) that is PNG-encoded losslessly here."""
        if isinstance(image, np.ndarray):
            png = encode_png(image)
        else:
            png = bytes(image)
            if not png.startswith(b"\x89PNG\r\n\x1a\n"):
                raise ValueError(f"{topic}: image bytes are not a PNG file")
        msg = {"timestamp": self._time(t), "frame_id": frame_id,
               "data": base64.b64encode(png).decode("ascii"), "format": "png"}
        self._write_json(topic, "foxglove.CompressedImage", msg, t)

    def samples(self, t: np.ndarray, arrays: Mapping[str, np.ndarray] | None = None,
                **fields: np.ndarray) -> int:
        """Every 1 kHz tick of a guided writing, from whole per-tick arrays.

        ``t`` is ``(n,)`` seconds since the writing started; the fields (``x``, ``v``, ``x_d``,
        ``v_d``, ``k_d``, ``b_d``, ``f_h``, ``tau``, ``stroke`` required; ``pen_contact``,
        ``f_hand``, ``f_contact``, ``q``, ``dq``, ``zeta`` optional) are ``(n, size)`` arrays, see
        :data:`~teachingbot_cli.record.schemas.SAMPLE_FIELDS`. May be called more than once
        (e.g. per stroke), with times continuing. Returns the number of ticks written.
        """
        self._ensure_open()
        all_fields = {"t": t, **(arrays or {}), **fields}
        rows = sample_codec.encode_rows(all_fields, head=MESSAGE_HEADER)  # framed in place
        if len(rows) == 0:
            return 0
        tt = np.asarray(t, dtype=float)
        if not np.all(np.isfinite(tt)) or tt[0] < 0 or np.any(np.diff(tt) < 0):
            raise ValueError("control samples: t must be finite, ≥ 0 and non-decreasing")
        ns = self.start_ns + np.rint(tt * 1e9).astype(np.int64)
        cid = self._channel(topics.CONTROL, schemas.CONTROL_SAMPLE)
        self._check_order(topics.CONTROL, int(ns[0]), int(ns[-1]))
        seq0 = self._sequence.get(topics.CONTROL, 0)
        add_framed_messages(self._writer, cid, ns, rows, seq0)
        self._sequence[topics.CONTROL] = seq0 + len(rows)
        self._n_samples += len(rows)
        self._latest_t = max(self._latest_t, float(tt[-1]))
        return len(rows)

    def safety(self, events: Iterable[Any]) -> None:
        """Safety events in time order: :class:`SafetyEvent`, a mapping, or any object with
        its fields (``control.safety.SafetyEvent`` fits: its ``kind`` is taken as the action).
        Each also becomes a ``/log`` line: an error if it stopped the writing, else a warning."""
        for ev in sorted(events, key=lambda e: float(_get(e, "t"))):
            value, limit = _finite_or_none(_get(ev, "value")), _finite_or_none(_get(ev, "limit"))
            msg = {
                "t": float(_get(ev, "t")), "tick": int(_get(ev, "tick")),
                "count": int(_get(ev, "count", 1)), "rule": str(_get(ev, "rule")),
                "value": value, "limit": limit, "unit": str(_get(ev, "unit", "")),
                "action": str(_get(ev, "action", None) or _get(ev, "kind", "")),
                "message": str(_get(ev, "message", "")),
            }
            self._write_json(topics.SAFETY, "teachingbot.SafetyEvent", msg, msg["t"])
            level = "ERROR" if msg["action"] == "stop" else "WARNING"
            text = f"safety {msg['rule']} ({msg['action']})"
            if value is not None and limit is not None:
                text += f": {value:.4g} vs limit {limit:.4g} {msg['unit']}".rstrip()
            if msg["message"]:
                text += f": {msg['message']}"
            self._log(text, t=msg["t"], level=level)

    def questionnaire(self, answers: Mapping[str, Mapping[str, int]], *, scale: Sequence[int],
                      anchors: Sequence[str], t: float) -> None:
        """Likert answers ``{group: {item_id: value}}`` on the scale ``(low, high)``."""
        lo, hi = (int(v) for v in scale)
        groups = []
        for group, items in answers.items():
            rows = []
            for item, value in items.items():
                if not lo <= int(value) <= hi:
                    raise ValueError(f"questionnaire: {group}/{item} = {value} is off the "
                                     f"scale {lo}..{hi}")
                rows.append({"item": str(item), "value": int(value)})
            groups.append({"group": str(group), "answers": rows})
        msg = {"t": float(t), "scale": [lo, hi], "anchors": [str(a) for a in anchors],
               "groups": groups}
        self._write_json(topics.QUESTIONNAIRE, "teachingbot.Questionnaire", msg, t)

    def attach(self, name: str, data: bytes, media_type: str, *, t: float = 0.0) -> None:
        """An MCAP attachment (e.g. the protocol file: ``protocol.toml``, ``text/x-toml``)."""
        self._ensure_open()
        ns = self._ns(t)
        self._writer.add_attachment(create_time=ns, log_time=ns, name=name,
                                    media_type=media_type, data=bytes(data))

    def metadata(self, name: str, values: Mapping[str, Any]) -> None:
        """An MCAP metadata record (values are stored as strings)."""
        self._ensure_open()
        self._writer.add_metadata(name, {str(k): str(v) for k, v in values.items()})

    # -- closing -------------------------------------------------------------------------------

    def _writing_message(self, status: str, stop_reason: str, end_t: float,
                         extra: Mapping[str, Any] | None) -> dict[str, Any]:
        m = self.meta
        return {
            "participant": m.participant, "char": m.char, "method": m.method,
            "phase": m.phase, "trial": int(m.trial), "iteration": m.iteration, "key": m.key,
            "guided": bool(m.guided),
            "protocol": {"name": m.protocol_name, "digest": m.protocol_digest},
            "software_version": __version__,
            "start_time": self._time(0.0), "end_time": self._time(end_t),
            "duration_s": float(end_t), "status": status, "stop_reason": stop_reason,
            "n_samples": self._n_samples,
            "extra": _plain({**dict(m.extra), **dict(extra or {})}),
        }

    def close(self, status: str = "completed", stop_reason: str = "", *,
              end_t: float | None = None, extra: Mapping[str, Any] | None = None) -> Path:
        """Finish the file: write ``/writing``, the MCAP summary, fsync, and rename
        ``.partial`` → ``.mcap``. ``end_t`` (seconds) defaults to the latest message time."""
        if status not in schemas.WRITING_STATUSES:
            raise ValueError(f"status {status!r}: use one of {', '.join(schemas.WRITING_STATUSES)}")
        self._ensure_open()
        end = self._latest_t if end_t is None else float(end_t)
        self._write_json(topics.WRITING, "teachingbot.Writing",
                         self._writing_message(status, stop_reason, end, extra), end)
        self._finish()
        os.replace(self.partial_path, self.path)
        _fsync_dir(self.path.parent)
        return self.path

    def abandon(self, reason: str) -> Path:
        """Finish the file as ``failed`` but keep it as ``.partial``: it is never taken for a
        finished writing. Returns the ``.partial`` path."""
        if self.closed:
            return self.partial_path
        try:
            self._write_json(topics.WRITING, "teachingbot.Writing",
                             self._writing_message("failed", reason, self._latest_t, None),
                             self._latest_t)
        except Exception:  # the message itself may be what failed; the file is kept regardless
            pass
        try:
            self._finish()
        except Exception:
            self.closed = True
            self._file.close()
        return self.partial_path

    def _finish(self) -> None:
        self._writer.finish()
        self.sha256 = self._hashed.hash.hexdigest()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        self.closed = True


class _HashingWriter:
    """The recording's file as the MCAP writer sees it: every byte written is also hashed.
    (The writer only writes and asks for the position; it never seeks.)"""

    def __init__(self, file):
        self._file = file
        self.hash = hashlib.sha256()

    def write(self, data) -> int:
        self.hash.update(data)
        return self._file.write(data)

    def tell(self) -> int:
        return self._file.tell()

    def flush(self) -> None:
        self._file.flush()


# ---------------------------------------------------------------------------------------------


def encode_png(image: np.ndarray) -> bytes:
    """Lossless PNG of a uint8 grey or BGR image."""
    import cv2

    a = np.asarray(image)
    if a.dtype != np.uint8 or a.ndim not in (2, 3):
        raise ValueError(f"image must be a uint8 (h, w) or (h, w, 3) array, got {a.dtype} "
                         f"{a.shape}")
    ok, buf = cv2.imencode(".png", a)
    if not ok:
        raise ValueError("image could not be PNG-encoded")
    return buf.tobytes()


_MISSING = object()


def _get(obj: Any, name: str, default: Any = _MISSING) -> Any:
    """Field ``name`` of a mapping or an object (``default`` if absent and one is given)."""
    value = obj.get(name, _MISSING) if isinstance(obj, Mapping) else getattr(obj, name, _MISSING)
    if value is _MISSING:
        if default is _MISSING:
            raise ValueError(f"safety event {obj!r} has no field {name!r}")
        return default
    return value


def _finite_or_none(value: Any) -> float | None:
    v = float(value)
    return v if np.isfinite(v) else None


def _column(values: Any, n: int, what: str) -> list[float]:
    a = np.asarray(values, dtype=float).reshape(-1)
    if len(a) != n:
        raise ValueError(f"{what} has {len(a)} values for {n} points")
    return a.tolist()


def _plain(obj: Any) -> Any:
    """JSON-ready copy: numpy scalars/arrays to Python, tuples to lists, keys to strings."""
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def _meta_strings(meta: WritingMeta, start_ns: int) -> dict[str, str]:
    d = asdict(meta)
    extra = d.pop("extra")
    out = {k: ("" if v is None else str(v)) for k, v in d.items()}
    out["start_ns"] = str(start_ns)
    out["extra"] = json.dumps(_plain(extra), ensure_ascii=False, sort_keys=True)
    return out


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
