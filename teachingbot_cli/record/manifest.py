"""The session manifest: what a session folder holds and how far the session got.

A session folder holds one MCAP file per writing and ``manifest.json``. The study runner
rewrites the manifest atomically after every finished writing
(:func:`teachingbot_cli.config.atomic_write_bytes`: readers see the old or the new file, never
half of one), so that ``--resume`` knows exactly which writings are done. It records:

- the protocol (name and digest: a session is resumed only under the protocol it started with),
  the participant (id, level, kind: ``human`` or ``simulated``) and the software version;
- the plan (character order, the method of each character, anything else the runner decides
  up front, such as the group split and seed);
- one entry per completed writing: key, file (relative to the folder), its SHA-256 and size,
  status and summary numbers given by the runner;
- ``source_snapshot``: an opaque dict the runner passes in (what the writing source must
  remember across an interruption, e.g. the simulated learner's state);
- operator events (pause, skip with reason, abort) with wall-clock times.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
from datetime import UTC, datetime
from functools import cached_property
from pathlib import Path
from typing import Any, Literal

import orjson
import pydantic_core
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from teachingbot_cli import __version__
from teachingbot_cli.config import atomic_write_bytes, describe_validation_error
from teachingbot_cli.errors import DataError

MANIFEST_NAME = "manifest.json"
FORMAT = "teachingbot-session/1"


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")


class ProtocolRef(_Model):
    name: str = Field(min_length=1)
    digest: str = Field(min_length=1)


class ParticipantRef(_Model):
    id: str = Field(min_length=1)
    level: int | str | None = None
    kind: Literal["human", "simulated"]


class Plan(_Model):
    """Decided before the first writing: the character order and each character's method."""

    characters: list[str] = Field(min_length=1)
    methods: dict[str, str]
    extra: dict[str, Any] = {}

    @model_validator(mode="after")
    def _every_character_has_a_method(self) -> Plan:
        missing = [c for c in self.characters if c not in self.methods]
        if missing:
            raise ValueError(f"no method for character(s) {', '.join(missing)}")
        return self


class WritingEntry(_Model):
    """A finished writing as listed: frozen, so that its JSON line is made once
    (:meth:`SessionManifest.to_json_bytes`)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    key: str = Field(min_length=1)
    file: str = Field(min_length=1, description="path relative to the session folder")
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$")
    size: int = Field(ge=0)
    status: str = Field(min_length=1)
    summary: dict[str, Any] = {}
    recorded_at: str

    @cached_property
    def json_line(self) -> bytes:
        """The entry as compact UTF-8 JSON (made on first use; not part of its value)."""
        return self.model_dump_json().encode("utf-8")


class OperatorEvent(_Model):
    time: str
    kind: str = Field(pattern=r"^[a-z_]+$")
    key: str = ""
    reason: str = ""
    data: dict[str, Any] = {}


class SessionManifest(_Model):
    format: Literal["teachingbot-session/1"] = FORMAT
    protocol: ProtocolRef
    participant: ParticipantRef
    software: dict[str, str]
    created: str
    updated: str
    plan: Plan
    status: Literal["in_progress", "complete", "aborted"] = "in_progress"
    writings: list[WritingEntry] = []
    source_snapshot: dict[str, Any] = {}
    operator_events: list[OperatorEvent] = []

    @model_validator(mode="after")
    def _keys_unique(self) -> SessionManifest:
        keys = [w.key for w in self.writings]
        if len(set(keys)) != len(keys):
            dup = next(k for k in keys if keys.count(k) > 1)
            raise ValueError(f"writing {dup!r} is listed twice")
        return self

    # -- queries -------------------------------------------------------------------------------

    def entry(self, key: str) -> WritingEntry | None:
        return next((w for w in self.writings if w.key == key), None)

    def completed_keys(self) -> list[str]:
        """Keys of the writings recorded so far, in the order they were recorded."""
        return [w.key for w in self.writings]

    def check_protocol(self, name: str, digest: str) -> None:
        """Refuse to resume under a different protocol than the session started with."""
        if (name, digest) != (self.protocol.name, self.protocol.digest):
            raise DataError(
                f"session was started with protocol {self.protocol.name} "
                f"(digest {self.protocol.digest}), not {name} (digest {digest}): resume it with "
                "the protocol it started with, or start a new session"
            )

    # -- updates -------------------------------------------------------------------------------

    def add_writing(self, folder: str | os.PathLike[str], key: str, file: str | os.PathLike[str],
                    status: str, summary: dict[str, Any] | None = None,
                    sha256: str | None = None) -> WritingEntry:
        """Hash ``file`` (inside ``folder``) and list it under ``key``; a writing recorded again
        (e.g. after an interruption) replaces its earlier entry. ``sha256``: the file's hash if
        the caller has it already (the recorder hashes what it writes), so the file is not
        read back."""
        folder = Path(folder)
        path = Path(file) if Path(file).is_absolute() else folder / file
        try:
            rel = path.resolve().relative_to(folder.resolve()).as_posix()
        except ValueError:
            raise DataError(f"{path}: a writing's file must be inside the session folder "
                            f"{folder}") from None
        if rel.endswith(".partial"):
            raise DataError(f"{path}: an unfinished (.partial) file cannot be listed as a "
                            "completed writing")
        entry = WritingEntry(
            key=key, file=rel, sha256=sha256 or sha256_file(path), size=path.stat().st_size,
            status=status, summary=dict(summary or {}), recorded_at=_now(),
        )
        self.writings = [w for w in self.writings if w.key != key] + [entry]
        return entry

    def add_operator_event(self, kind: str, *, key: str = "", reason: str = "",
                           data: dict[str, Any] | None = None) -> OperatorEvent:
        ev = OperatorEvent(time=_now(), kind=kind, key=key, reason=reason, data=dict(data or {}))
        self.operator_events.append(ev)
        return ev

    def to_json(self) -> str:
        """The manifest's text (:meth:`to_json_bytes`)."""
        return self.to_json_bytes().decode("utf-8")

    def to_json_bytes(self) -> bytes:
        """The manifest as UTF-8 JSON: one top-level field a line, one line per writing, the
        source's snapshot on one line.

        It is rewritten after every writing, so its cost grows with the session: indented
        throughout by pydantic (a number a line in the snapshot's lists), a paper session's
        last rewrites took ~2.6 ms each, two thirds of it the snapshot; as here, ~0.4 ms. Each
        writing's line is made once (entries are frozen), the rest by orjson: every number
        reads back as the same float64, NaN and ±inf as ``null`` as pydantic writes them."""
        head = self.model_dump(mode="json", exclude={"writings", "source_snapshot"})
        fields = []
        for name in type(self).model_fields:
            if name == "writings":
                rows = [w.json_line for w in self.writings]
                text = b"[\n  " + b",\n  ".join(rows) + b"\n ]" if rows else b"[]"
            else:
                value = self.source_snapshot if name == "source_snapshot" else head[name]
                text = _dumps(value)
            fields.append(b' "' + name.encode() + b'": ' + text)
        return b"{\n" + b",\n".join(fields) + b"\n}\n"

    def save(self, folder: str | os.PathLike[str]) -> Path:
        """Write ``manifest.json`` atomically (old or new content, never half)."""
        self.updated = _now()
        path = Path(folder) / MANIFEST_NAME
        atomic_write_bytes(path, self.to_json_bytes())
        return path


def _dumps(value: Any) -> bytes:
    """Compact JSON of a plain value, by orjson; what it does not encode (an integer beyond 64
    bits, say) as pydantic encodes it."""
    try:
        return orjson.dumps(value, option=orjson.OPT_NON_STR_KEYS)
    except TypeError:  # orjson.JSONEncodeError included
        return pydantic_core.to_json(value, inf_nan_mode="null")


def new_manifest(*, protocol_name: str, protocol_digest: str, participant_id: str,
                 participant_kind: str, plan_characters: list[str], plan_methods: dict[str, str],
                 participant_level: int | str | None = None,
                 plan_extra: dict[str, Any] | None = None) -> SessionManifest:
    """A manifest for a new session (no writings yet)."""
    now = _now()
    try:
        return SessionManifest(
            protocol=ProtocolRef(name=protocol_name, digest=protocol_digest),
            participant=ParticipantRef(id=participant_id, level=participant_level,
                                       kind=participant_kind),
            software={"teachingbot": __version__, "python": platform.python_version()},
            created=now, updated=now,
            plan=Plan(characters=list(plan_characters), methods=dict(plan_methods),
                      extra=dict(plan_extra or {})),
        )
    except ValidationError as e:
        raise DataError(f"session manifest: {describe_validation_error(e, {})}") from None


def commit_writing(folder: str | os.PathLike[str], manifest: SessionManifest, key: str,
                   file: str | os.PathLike[str], status: str,
                   summary: dict[str, Any] | None = None,
                   source_snapshot: dict[str, Any] | None = None,
                   sha256: str | None = None) -> WritingEntry:
    """After a writing's file is closed: list it, keep the source's snapshot, save atomically
    (``sha256``: the file's hash, if known, as for :meth:`SessionManifest.add_writing`)."""
    entry = manifest.add_writing(folder, key, file, status, summary, sha256)
    if source_snapshot is not None:
        manifest.source_snapshot = dict(source_snapshot)
    manifest.save(folder)
    return entry


def manifest_path(folder_or_file: str | os.PathLike[str]) -> Path:
    p = Path(folder_or_file)
    return p / MANIFEST_NAME if p.is_dir() else p


def load_manifest(folder_or_file: str | os.PathLike[str]) -> SessionManifest:
    """Read and validate a session manifest; a missing or damaged one is a one-line DataError."""
    path = manifest_path(folder_or_file)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DataError(f"{path}: no session manifest here (is this a session folder?)") from None
    except UnicodeDecodeError:
        raise DataError(f"{path}: damaged session manifest (not UTF-8 text)") from None
    except OSError as e:
        raise DataError(f"{path}: cannot read the session manifest ({e.strerror})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise DataError(f"{path}: damaged session manifest (not valid JSON: {e.msg} at line "
                        f"{e.lineno}); restore it from a backup or start a new session") from None
    if not isinstance(data, dict):
        raise DataError(f"{path}: damaged session manifest (expected a JSON object)")
    if data.get("format") != FORMAT:
        raise DataError(f"{path}: format {data.get('format')!r} is not {FORMAT!r}: not a "
                        "TeachingBot session manifest, or from an incompatible version")
    try:
        return SessionManifest.model_validate(data)
    except ValidationError as e:
        raise DataError(f"{path}: damaged session manifest: "
                        f"{describe_validation_error(e, data)}") from None


def entry_path(folder: str | os.PathLike[str], entry: WritingEntry) -> Path | None:
    """The file of a listed writing, or None when the entry points outside the session folder
    (an absolute path, ``..``, or a link leading out): such a file is never read."""
    folder = Path(folder)
    path = folder / entry.file
    try:
        path.resolve().relative_to(folder.resolve())
    except ValueError:
        return None
    return path


def check_files(folder: str | os.PathLike[str], manifest: SessionManifest) -> list[str]:
    """Every listed writing whose file is missing, outside the folder, or differs from what was
    recorded (one line each); an empty list means the folder matches its manifest."""
    folder = Path(folder)
    problems = []
    for w in manifest.writings:
        path = entry_path(folder, w)
        if path is None:
            problems.append(f"{w.key}: file {w.file} lies outside the session folder")
            continue
        if not path.is_file():
            problems.append(f"{w.key}: file {w.file} is missing")
            continue
        size = path.stat().st_size
        if size != w.size:
            problems.append(f"{w.key}: file {w.file} has {size} bytes, the manifest says {w.size}")
        elif sha256_file(path) != w.sha256:
            problems.append(f"{w.key}: file {w.file} differs from the recorded one (SHA-256)")
    return problems


def sha256_file(path: str | os.PathLike[str]) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")
