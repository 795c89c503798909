"""A simulated study of the paper protocol (15 participants), made once and kept in the cache.

Producing it takes minutes, so benchmarks that need a whole study (analysis, the study itself)
share one: :func:`paper_study` returns ``<cache>/bench/paper-15/<protocol name>``, holding one
session folder per participant of ``participants/``. It is reused when every session is
complete and was run under the current paper protocol (same digest) by the current code and
participants (same :func:`source_digest`); sessions that are unfinished are resumed, sessions of
another protocol are deleted and run again, and a change of code or participants makes the whole
study again. Sessions are
run from a copy of ``protocols/paper.toml`` taken when the making starts, so one study never
mixes protocols when the file is edited meanwhile. Not a benchmark itself (the underscore keeps
``tb bench`` from running it).
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from teachingbot_cli.config import atomic_write_text
from teachingbot_cli.errors import TBError
from teachingbot_cli.paths import PARTICIPANTS_DIR, PROTOCOLS_DIR, cache_dir

PROTOCOL = PROTOCOLS_DIR / "paper.toml"
PACKAGE_DIR = Path(__file__).resolve().parents[1]
SOURCE_FILE = "source.json"
READ_ONLY = ("analysis", "bench", "cli")
"""Packages that only read a study (or measure it): their changes do not stale the cache."""


def source_digest() -> str:
    """Digest of what makes a session's results: the package's code (but the packages that only
    read studies) and the participant and population files. The protocol has its own digest."""
    h = hashlib.sha256()
    files = [f for f in sorted(PACKAGE_DIR.rglob("*")) if f.suffix in (".py", ".xml", ".toml")
             and f.relative_to(PACKAGE_DIR).parts[0] not in READ_ONLY]
    files += sorted(PARTICIPANTS_DIR.glob("*.toml"))
    for f in files:
        h.update(f.relative_to(PACKAGE_DIR.parent).as_posix().encode() + b"\0" + f.read_bytes())
    return h.hexdigest()[:16]


def _source_matches(folder: Path, digest: str) -> bool:
    try:
        return json.loads((folder / SOURCE_FILE).read_text(encoding="utf-8"))["digest"] == digest
    except (OSError, ValueError, KeyError, TypeError):
        return False


def study_root() -> Path:
    """Where the study's ``--out`` folder lives."""
    return cache_dir() / "bench" / "paper-15"


def _state(folder: Path, ids: list[str], digest: str, source: str) -> dict[str, str]:
    """Per participant: ``complete``, ``resume`` (same protocol, unfinished), ``stale``
    (another protocol, code or participants, or an unreadable manifest) or ``missing``."""
    from teachingbot_cli.errors import DataError
    from teachingbot_cli.record.manifest import load_manifest

    if not _source_matches(folder, source):  # other code or participants: nothing is reusable
        return {pid: "stale" if (folder / pid).exists() else "missing" for pid in ids}
    out = {}
    for pid in ids:
        session = folder / pid
        if not (session / "manifest.json").is_file():
            out[pid] = "stale" if session.exists() else "missing"
            continue
        try:
            m = load_manifest(session)
        except DataError:
            out[pid] = "stale"
            continue
        if m.protocol.digest != digest:
            out[pid] = "stale"
        else:
            out[pid] = "complete" if m.status == "complete" else "resume"
    return out


def status(jobs: int = 2) -> dict[str, Any]:
    """What :func:`paper_study` would do now, without doing it."""
    from teachingbot_cli.study.participants import load_participants
    from teachingbot_cli.study.protocol import load_protocol

    protocol = load_protocol(PROTOCOL)
    ids = [p.id for p in load_participants(PARTICIPANTS_DIR, warn=False)]
    folder = study_root() / protocol.protocol.name
    state = _state(folder, ids, protocol.digest(), source_digest())
    return {"folder": str(folder), "digest": protocol.digest(), "sessions": state}


def paper_study(jobs: int = 2, progress: Callable[[dict[str, Any]], None] | None = None,
                info: dict[str, Any] | None = None) -> Path:
    """The folder of the cached paper-protocol study, made (or completed) first if needed.

    ``info``, if given, receives what was done: ``made`` (participants run), ``reused``, and
    ``seconds`` spent running sessions. Callers in several processes are serialised by a lock
    file, so the study is made once.
    """
    root = study_root()
    root.mkdir(parents=True, exist_ok=True)
    with open(root / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # one maker at a time; a second caller waits, then reuses
        return _make(jobs, progress, info)


def _make(jobs: int, progress, info: dict[str, Any] | None) -> Path:
    from teachingbot_cli.simulation import FACTORY
    from teachingbot_cli.study.participants import load_participant, participant_files
    from teachingbot_cli.study.protocol import load_protocol
    from teachingbot_cli.study.runner import plan_jobs, run_study

    root = study_root()
    text = PROTOCOL.read_text(encoding="utf-8")
    protocol = load_protocol(PROTOCOL)
    digest = protocol.digest()
    paths = participant_files(PARTICIPANTS_DIR)
    ids = [load_participant(p, warn=False).id for p in paths]
    folder = root / protocol.protocol.name
    source = source_digest()
    state = _state(folder, ids, digest, source)
    for pid, s in state.items():
        if s == "stale":  # made under another protocol, code or participants: run it again
            shutil.rmtree(folder / pid)
    t0 = time.monotonic()
    if any(s != "complete" for s in state.values()):
        # run from a copy of the protocol file as it is now, so that every session of the study
        # has this digest even if protocols/paper.toml is edited while the study runs
        snapshot = root / PROTOCOL.name
        atomic_write_text(snapshot, text)
        if load_protocol(snapshot).digest() != digest:
            raise TBError(f"{PROTOCOL} changed while the study was being set up: try again")
        jobs_list = plan_jobs(snapshot, paths, root, resume=True, robot="sim", capture=None,
                              factory=FACTORY)
        todo = [j for j, pid in zip(jobs_list, ids, strict=True) if state[pid] != "complete"]
        (folder / "made.json").unlink(missing_ok=True)  # it described another making
        folder.mkdir(parents=True, exist_ok=True)
        atomic_write_text(folder / SOURCE_FILE, json.dumps({"digest": source}) + "\n")
        run_study(todo, jobs, progress)
        if len(todo) == len(ids):  # a whole study in one go: keep its wall time for the benchmark
            (folder / "made.json").write_text(json.dumps({
                "participants": len(ids), "jobs": jobs, "digest": digest,
                "wall_s": round(time.monotonic() - t0, 1),
                "made_at": time.strftime("%Y-%m-%dT%H:%M:%S%z")}) + "\n", encoding="utf-8")
    if info is not None:
        info.update({"folder": str(folder), "digest": digest,
                     "made": [pid for pid in ids if state[pid] != "complete"],
                     "reused": [pid for pid in ids if state[pid] == "complete"],
                     "seconds": round(time.monotonic() - t0, 1)})
    return folder
