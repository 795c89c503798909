"""A study: every session under the given folders, read back, checked to share one protocol.

Sessions are pooled only when they were run under the same protocol (the manifest's protocol
digest covers every value of the protocol file): a study whose sessions differ is refused with
one line naming two digests and their folders, unless ``allow_mixed`` is set — then the
mixture is flagged and every session is analysed with its own protocol's settings. Sessions are
read in worker processes when ``jobs > 1`` (reading the 1 kHz samples of guided writings is
most of the cost).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from teachingbot_cli.analysis.records import (
    Flag,
    SessionRecords,
    find_sessions,
    load_session,
    unlisted_folders,
)
from teachingbot_cli.errors import DataError


@dataclass
class Study:
    """The sessions of one analysis, sorted by participant id, and study-wide flags."""

    sessions: list[SessionRecords]
    flags: list[Flag]
    roots: list[Path]

    @property
    def digests(self) -> dict[str, str]:
        return {s.participant: s.protocol_digest for s in self.sessions}

    @property
    def protocol(self) -> dict | None:
        """The resolved protocol of the first session that has one (all share it unless mixed)."""
        return next((s.protocol for s in self.sessions if s.protocol), None)

    @property
    def kinds(self) -> set[str]:
        return {s.kind for s in self.sessions}

    def session(self, participant: str) -> SessionRecords:
        for s in self.sessions:
            if s.participant == participant:
                return s
        known = ", ".join(s.participant for s in self.sessions)
        raise DataError(f"participant {participant} is not in this study (participants: {known})")

    def all_flags(self) -> list[Flag]:
        return self.flags + [f for s in self.sessions for f in s.flags]


def check_protocols(folders: list[Path], allow_mixed: bool = False) -> list[Flag]:
    """Refuse sessions of different protocols (by digest), or flag them if allowed."""
    from teachingbot_cli.record.manifest import load_manifest

    refs = []
    for f in folders:
        m = load_manifest(f)
        refs.append((f, m.protocol.name, m.protocol.digest, m.participant.id))
    ids = [r[3] for r in refs]
    dup = next((i for i in ids if ids.count(i) > 1), None)
    if dup is not None:
        where = [str(r[0]) for r in refs if r[3] == dup]
        raise DataError(f"participant {dup} has two sessions ({where[0]} and {where[1]}): "
                        "analyse one of them")
    first = refs[0]
    other = next((r for r in refs if r[2] != first[2]), None)
    if other is None:
        return []
    if not allow_mixed:
        raise DataError(f"sessions use different protocols: {first[1]} (digest {first[2]}) in "
                        f"{first[0]} and {other[1]} (digest {other[2]}) in {other[0]}; analyse "
                        "them separately or pass --allow-mixed-protocols")
    digests = sorted({f"{r[1]} ({r[2]})" for r in refs})
    return [Flag("mixed_protocols", f"sessions of {len(digests)} protocols are pooled: "
                 f"{', '.join(digests)} — each session is analysed with its own protocol")]


def load_study(paths: list[str | Path], *, allow_mixed: bool = False,
               jobs: int | None = None, unit: str | None = "mm") -> Study:
    """Find, check and read every session under ``paths`` (see the module docstring); with
    ``unit``, each session's writing distances are computed where it was read."""
    folders = find_sessions(list(paths))
    flags = check_protocols(folders, allow_mixed) + unlisted_folders(list(paths))
    jobs = default_jobs() if jobs is None else max(1, int(jobs))
    if jobs <= 1 or len(folders) <= 1:
        sessions = [_load_one(str(f), unit) for f in folders]
    else:
        sessions = _load_parallel(folders, jobs, unit)
    sessions.sort(key=lambda s: s.participant)
    return Study(sessions, flags, [Path(p) for p in paths])


def default_jobs() -> int:
    return max(1, min(2, os.cpu_count() or 1))


def _load_one(folder: str, unit: str | None) -> SessionRecords:
    session = load_session(folder)
    if unit is not None:
        from teachingbot_cli.analysis.cells import session_cells

        session_cells(session, unit)  # fills session.metric_cache
    return session


def _load_parallel(folders: list[Path], jobs: int, unit: str | None) -> list[SessionRecords]:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[name] = "1"  # inherited by the workers: small products, two cores
    with ProcessPoolExecutor(max_workers=min(jobs, len(folders)),
                             mp_context=mp.get_context("spawn")) as pool:
        return list(pool.map(_load_one, [str(f) for f in folders], [unit] * len(folders)))
