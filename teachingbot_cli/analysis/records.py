"""Recorded sessions read back into what the analysis needs — from the files only.

A study is a set of session folders (``manifest.json`` + one MCAP file per writing). For each
listed writing this module keeps its description (from the ``/writing`` message, else the
description stored when the file was opened, else the key), its waypoint sets
(``/waypoints/*`` and ``/plan/*``, workspace metres), and for a guided writing the interaction
force per waypoint computed from its 1 kHz samples (:func:`metrics.mean_interaction_force`),
so that the samples themselves need not be kept. Every problem met on the way — a file missing
or changed since it was listed, a damaged or cut file, an unfinished ``.partial`` file, a file
the manifest does not list — becomes a :class:`Flag` naming the file and what was skipped;
nothing here raises for a damaged recording.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from teachingbot_cli.characters.sheet import parse_key
from teachingbot_cli.errors import DataError
from teachingbot_cli.record import topics

#: Waypoint sets kept per writing, by topic → short name (the export's ``kind`` column).
WAYPOINT_KINDS = {
    topics.REFERENCE: "reference",
    topics.WRITTEN: "written",
    topics.TRAINING: "training",
    topics.VIAPOINTS: "viapoints",
    topics.STYLE_MEAN: "style",
    topics.POSTERIOR: "posterior",
}


@dataclass(frozen=True)
class Flag:
    """Something the reader of the results must know: what, where, and what it cost.

    ``kind`` is one of a fixed vocabulary (see ``docs/analysis.md``): ``session_incomplete``,
    ``session_aborted``, ``character_excluded``, ``writing_skipped``, ``file_missing``,
    ``file_outside``, ``file_changed``, ``file_damaged``, ``file_unfinished``,
    ``file_unlisted``, ``manifest_missing``, ``trial_missing``, ``trial_unreadable``,
    ``guided_stopped``, ``samples_incomplete``, ``force_uncounted``,
    ``improvement_undefined``, ``protocol_file_missing``, ``mixed_protocols``.
    """

    kind: str
    message: str
    participant: str = ""
    char: str = ""
    key: str = ""
    file: str = ""

    def line(self) -> str:
        where = " ".join(x for x in (self.participant, self.key or self.char) if x)
        return f"{where}: {self.message}" if where else self.message

    def to_json(self) -> dict[str, str]:
        return {"kind": self.kind, "participant": self.participant, "char": self.char,
                "key": self.key, "file": self.file, "message": self.message}


@dataclass
class WaypointSet:
    """One ``teachingbot.Waypoints`` message: per stroke points (n, 2), status, and where
    recorded, the phase of each point (via-points) and per-axis variance."""

    unit: str
    strokes: list[np.ndarray]
    statuses: list[str]
    phases: list[np.ndarray | None]
    variances: list[np.ndarray | None]

    @property
    def counts(self) -> tuple[int, ...]:
        return tuple(len(s) for s in self.strokes)

    @property
    def complete(self) -> bool:
        """Every stroke has points, all finite (what M1/M2 need)."""
        return bool(self.strokes) and all(len(s) > 0 and np.all(np.isfinite(s))
                                          for s in self.strokes)

    @classmethod
    def from_message(cls, msg: dict[str, Any]) -> WaypointSet:
        strokes, statuses, phases, variances = [], [], [], []
        for s in msg.get("strokes", []):
            pts = np.asarray(s.get("points", []), dtype=float).reshape(-1, 2)
            strokes.append(pts)
            statuses.append(str(s.get("status", "")))
            ph = s.get("phase")
            phases.append(None if ph is None else np.asarray(ph, dtype=float))
            var = s.get("variance")
            variances.append(None if var is None else np.asarray(var, dtype=float).reshape(-1, 2))
        return cls(str(msg.get("unit", "m")), strokes, statuses, phases, variances)


@dataclass
class WritingRecord:
    """One recorded writing as the analysis sees it."""

    participant: str
    key: str
    file: str
    char: str
    phase: str
    trial: int | None
    attempt: int
    iteration: int | None
    method: str
    guided: bool
    status: str
    stop_reason: str
    usable: bool
    duration_s: float | None
    waypoints: dict[str, WaypointSet] = field(default_factory=dict)
    #: ``/plan/stiffness`` per stroke: "k_d" (and "k_r" where recorded) as (n, axes) arrays
    stiffness: dict[str, list[np.ndarray]] = field(default_factory=dict)
    ticks: int | None = None  #: control samples read back
    ticks_expected: int | None = None  #: control samples the writing recorded
    force_n: float | None = None  #: mean |F̂_h| per waypoint (N), guided writings
    force_true_n: float | None = None  #: the same from the true hand force (simulation)
    readable: bool = True  #: the file could be read at all (it may still be damaged)
    damaged: bool = False  #: something in the file was skipped
    problems: list[str] = field(default_factory=list)

    @property
    def samples_complete(self) -> bool:
        if self.ticks is None:
            return False
        return self.ticks_expected is None or self.ticks == self.ticks_expected


@dataclass
class SessionRecords:
    """One session folder read back."""

    folder: Path
    participant: str
    level: int | str | None
    kind: str
    status: str
    protocol_name: str
    protocol_digest: str
    protocol: dict[str, Any] | None  #: ``protocol.json`` (the resolved protocol), if present
    plan_characters: list[str]
    plan_methods: dict[str, str]
    page: dict[str, Any]
    excluded: dict[str, str]  #: character → reason (``character_excluded`` events)
    writings: list[WritingRecord]
    flags: list[Flag]
    questionnaire: dict[str, Any] | None = None
    #: M1, M2 per writing key, by distance unit (filled by ``cells.session_cells``, so that the
    #: worker process that read a session also computes its distances)
    metric_cache: dict[str, dict[str, tuple[float, float]]] = field(default_factory=dict)

    def writing(self, key: str) -> WritingRecord | None:
        return next((w for w in self.writings if w.key == key), None)


# ---------------------------------------------------------------------------------------------
# Discovery


def find_sessions(paths: list[str | Path]) -> list[Path]:
    """Every session folder (one holding ``manifest.json``) at or under ``paths``, sorted."""
    from teachingbot_cli.record.manifest import MANIFEST_NAME

    found: list[Path] = []
    for p in map(Path, paths):
        if p.is_file() and p.name == MANIFEST_NAME:
            found.append(p.parent)
        elif (p / MANIFEST_NAME).is_file():
            found.append(p)
        elif p.is_dir():
            found += sorted(m.parent for m in p.rglob(MANIFEST_NAME))
        else:
            raise DataError(f"{p}: no such folder; give folders that hold session folders "
                            "(each with a manifest.json)")
    unique = sorted({f.resolve(): f for f in found}.values(), key=lambda f: str(f))
    if not unique:
        orphans = unlisted_folders(paths)
        also = (f" ({orphans[0].message})" if orphans else "")
        raise DataError(f"no session folders (manifest.json) under {', '.join(map(str, paths))}"
                        f": give the --out folder of `tb session run`{also}")
    return unique


def unlisted_folders(paths: list[str | Path]) -> list[Flag]:
    """A flag for every folder at or under ``paths`` that holds recordings (``*.mcap``, also
    unfinished ones) but no session manifest: nothing in it can be analysed, and saying so is
    the difference between a smaller study and a silently smaller one."""
    from teachingbot_cli.record.manifest import MANIFEST_NAME

    counts: dict[Path, int] = {}
    for p in map(Path, paths):
        if not p.is_dir():
            continue
        for f in sorted(p.rglob("*.mcap*")):
            if f.is_file() and (f.suffix == ".mcap" or ".mcap.partial" in f.name):
                counts[f.parent] = counts.get(f.parent, 0) + 1
    return [Flag("manifest_missing", f"{folder} holds {n} recording(s) but no {MANIFEST_NAME}: "
                 "not analysed — restore the session's manifest (e.g. from a backup) to "
                 "include it", file=str(folder))
            for folder, n in sorted(counts.items()) if not (folder / MANIFEST_NAME).is_file()]


# ---------------------------------------------------------------------------------------------
# One session


def _parse_key(key: str) -> tuple[str, str, int | None, int]:
    parts = parse_key(key)
    return ("", "", None, 0) if parts is None else tuple(parts)


def _meta_value(meta: dict[str, str], name: str) -> str:
    return str(meta.get(name, "") or "")


def _int_or_none(v: Any) -> int | None:
    try:
        return None if v is None or v == "" else int(v)
    except (TypeError, ValueError):
        return None


SamplesSink = Callable[[WritingRecord, dict[str, np.ndarray]], None]


def load_session(folder: str | Path, *, on_samples: SamplesSink | None = None,
                 lean: bool = True) -> SessionRecords:
    """Read one session folder. ``on_samples(record, samples)`` is called with each guided
    writing's control samples as it is read (the export streams them; nothing keeps them).
    ``lean=False`` reads every file with the robust reader even when it is intact (for
    comparison; the results are the same). A damaged manifest raises a one-line DataError;
    damaged writings never raise."""
    from teachingbot_cli.record.manifest import entry_path, load_manifest

    folder = Path(folder)
    manifest = load_manifest(folder)
    pid = manifest.participant.id
    flags: list[Flag] = []

    protocol = None
    pfile = folder / "protocol.json"
    try:
        protocol = json.loads(pfile.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        flags.append(Flag("protocol_file_missing", f"{pfile.name} missing or unreadable: the "
                          "protocol's metric settings and L, M are taken from defaults",
                          pid, file=pfile.name))

    if manifest.status == "in_progress":
        flags.append(Flag("session_incomplete", "session is not complete (in progress or "
                          "interrupted): analysed with the writings recorded so far", pid))
    elif manifest.status == "aborted":
        reason = next((e.reason for e in reversed(manifest.operator_events) if e.kind == "abort"),
                      "")
        flags.append(Flag("session_aborted", f"session was aborted ({reason or 'no reason'}): "
                          "analysed with the writings recorded before", pid))
    excluded: dict[str, str] = {}
    for e in manifest.operator_events:
        if e.kind == "character_excluded":
            excluded[e.key] = e.reason
            flags.append(Flag("character_excluded", f"character excluded by the session: "
                              f"{e.reason}", pid, char=e.key))
        elif e.kind == "skip":
            flags.append(Flag("writing_skipped", f"skipped by the operator: {e.reason}", pid,
                              char=_parse_key(e.key)[0], key=e.key))

    writings: list[WritingRecord] = []
    for entry in manifest.writings:
        if entry.key == "questionnaire":
            continue
        path = entry_path(folder, entry)
        char = _parse_key(entry.key)[0]
        problems: list[str] = []
        if path is None:
            flags.append(Flag("file_outside", f"the manifest lists {entry.file}, outside the "
                              "session folder: not read, writing not analysed", pid, char,
                              entry.key, entry.file))
            writings.append(_from_manifest_only(pid, entry, manifest, readable=False))
            continue
        if not path.is_file():
            flags.append(Flag("file_missing", f"file {entry.file} is missing: writing not "
                              "analysed", pid, char, entry.key, entry.file))
            writings.append(_from_manifest_only(pid, entry, manifest, readable=False))
            continue
        raw = path.read_bytes()
        changed = ""
        if len(raw) != entry.size:
            changed = f"has {len(raw)} bytes, the manifest says {entry.size}"
        elif hashlib.sha256(raw).hexdigest() != entry.sha256:
            changed = "differs from the recorded file (SHA-256)"
        rec, samples = _read_writing(pid, entry, manifest, path,
                                     raw if lean and not changed else None)
        del raw
        if changed:
            problems.append(f"file {changed}")
            flags.append(Flag("file_changed", f"file {entry.file} {changed}; what can be read "
                              "is used", pid, rec.char, entry.key, entry.file))
        if rec.damaged:
            flags.append(Flag("file_damaged", f"{entry.file}: {'; '.join(rec.problems)}",
                              pid, rec.char, entry.key, entry.file))
        rec.problems = problems + rec.problems
        writings.append(rec)
        if on_samples is not None and samples:
            on_samples(rec, samples)

    from teachingbot_cli.record.writer import PARTIAL_SUFFIX

    listed = {w.file for w in manifest.writings}
    for p in sorted(folder.glob(f"*.mcap{PARTIAL_SUFFIX}*")):
        flags.append(Flag("file_unfinished", f"{p.name}: unfinished writing (did not close "
                          "cleanly): not analysed", pid, file=p.name))
    for p in sorted(folder.glob("*.mcap")):
        if p.name not in listed and p.name != "questionnaire.mcap":
            flags.append(Flag("file_unlisted", f"{p.name}: finished file the manifest does not "
                              "list: not analysed", pid, file=p.name))
    return SessionRecords(
        folder=folder, participant=pid, level=manifest.participant.level,
        kind=manifest.participant.kind, status=manifest.status,
        protocol_name=manifest.protocol.name, protocol_digest=manifest.protocol.digest,
        protocol=protocol, plan_characters=list(manifest.plan.characters),
        plan_methods=dict(manifest.plan.methods), page=dict(manifest.plan.extra.get("page") or {}),
        excluded=excluded, writings=writings, flags=flags,
        questionnaire=manifest.plan.extra.get("questionnaire"),
    )


def _from_manifest_only(pid: str, entry: Any, manifest: Any, readable: bool) -> WritingRecord:
    char, phase, trial, attempt = _parse_key(entry.key)
    s = entry.summary
    stop = "" if entry.status == "completed" else str(s.get("stop_reason", s.get("reason", "")))
    return WritingRecord(
        participant=pid, key=entry.key, file=entry.file, char=char, phase=phase, trial=trial,
        attempt=attempt, iteration=trial if phase == "teaching" else None,
        method=manifest.plan.methods.get(char, ""), guided="ticks" in s, status=entry.status,
        stop_reason=stop, usable=bool(s.get("usable", False)),
        duration_s=s.get("duration_s"), ticks_expected=_int_or_none(s.get("ticks")),
        readable=readable)


def _read(path: Path, intact: bytes | None):
    """The file's contents: the lean reader when its bytes (``intact``) are the recorded ones,
    else (or if that meets anything unexpected) the robust reader."""
    from teachingbot_cli.record.reader import read_writing

    if intact is not None and path.suffix == ".mcap":
        from teachingbot_cli.analysis.fastread import read_intact

        try:
            return read_intact(path, data=intact)
        except Exception:  # noqa: BLE001 - anything odd: let the robust reader say what
            pass
    return read_writing(path)


def _read_writing(pid: str, entry: Any, manifest: Any, path: Path, intact: bytes | None
                  ) -> tuple[WritingRecord, dict[str, np.ndarray] | None]:
    data = _read(path, intact)
    rec = _from_manifest_only(pid, entry, manifest, readable=True)
    w = data.writing or {}
    meta = data.meta
    # the /writing message (written at close) is the authority; the description stored at open
    # survives a cut file; the key and the manifest are the last resort
    rec.char = str(w.get("char") or _meta_value(meta, "char") or rec.char)
    rec.phase = str(w.get("phase") or _meta_value(meta, "phase") or rec.phase)
    rec.method = str(w.get("method") or _meta_value(meta, "method") or rec.method)
    trial = w.get("trial", _int_or_none(_meta_value(meta, "trial")))
    rec.trial = rec.trial if trial is None else int(trial)
    it = w.get("iteration") if "iteration" in w else _int_or_none(_meta_value(meta, "iteration"))
    rec.iteration = it if it is not None else rec.iteration
    guided = w.get("guided")
    if guided is None and meta.get("guided"):
        guided = meta["guided"] == "True"
    rec.guided = bool(guided) if guided is not None else rec.guided
    rec.status = str(w.get("status") or entry.status)
    if "stop_reason" in w:  # "" for a writing that completed
        rec.stop_reason = str(w["stop_reason"])
    extra = w.get("extra") or {}
    summary = extra.get("measured") or extra.get("guided") or {}
    if "usable" in summary:
        rec.usable = bool(summary["usable"])
    if w.get("duration_s") is not None:
        rec.duration_s = float(w["duration_s"])
    if w.get("n_samples") is not None and rec.guided:
        rec.ticks_expected = int(w["n_samples"])
    rec.problems = list(data.problems)
    rec.damaged = bool(data.problems)
    for topic, kind in WAYPOINT_KINDS.items():
        msgs = data.topic(topic)
        if msgs:
            try:
                rec.waypoints[kind] = WaypointSet.from_message(msgs[-1])
            except (TypeError, ValueError) as e:
                rec.problems.append(f"{topic}: malformed waypoints skipped ({e})")
                rec.damaged = True
    for msg in data.topic(topics.STIFFNESS)[-1:]:
        for name in ("k_d", "k_r"):
            try:
                per = [np.asarray(st[name], dtype=float) for st in msg.get("strokes", [])]
            except (KeyError, TypeError, ValueError):
                continue
            rec.stiffness[name] = per
    samples = data.samples or None
    if rec.guided:
        _guided_force(rec, samples)
    return rec, samples


def _guided_force(rec: WritingRecord, samples: dict[str, np.ndarray] | None) -> None:
    """Interaction force per waypoint of a guided writing, when its samples are complete."""
    from teachingbot_cli.analysis.metrics import mean_interaction_force

    if not samples or "f_h" not in samples or "stroke" not in samples:
        rec.ticks = 0 if samples is not None else None
        return
    rec.ticks = int(len(samples["t"]))
    if not rec.samples_complete or rec.status != "completed":
        return
    plan = rec.waypoints.get("training") or rec.waypoints.get("reference")
    if plan is None:
        return
    counts = plan.counts
    try:
        rec.force_n = mean_interaction_force(samples["f_h"], samples["stroke"], counts)
        if "f_hand" in samples and np.all(np.isfinite(samples["f_hand"])):
            rec.force_true_n = mean_interaction_force(samples["f_hand"], samples["stroke"],
                                                      counts)
    except DataError as e:
        rec.problems.append(f"interaction force not computed: {e}")
