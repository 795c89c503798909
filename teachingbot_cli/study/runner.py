"""Running a study: several participants' sessions, in this process or in worker processes.

The runner knows participants only as files; who writes (a simulated learner, a person with a
camera, the robot's pen path) is decided by a *participant factory* handed in from outside the
teaching system (``teachingbot_cli.simulation`` for dry runs), so nothing here imports the
simulated learner. With ``jobs > 1`` each session runs in its own process (spawned, one BLAS
thread each, because small matrix products get slower with two threads on two cores) and
reports progress through a queue.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from teachingbot_cli.errors import TBError
from teachingbot_cli.study.participants import check_slots, load_participant
from teachingbot_cli.study.protocol import Protocol, load_protocol
from teachingbot_cli.threads import one_blas_thread


@dataclass(frozen=True)
class SessionJob:
    """Everything a worker process needs to run one session (picklable)."""

    protocol_path: str
    participant_path: str
    out: str
    slot: int
    resume: bool
    robot: str
    capture: str | None
    factory: str  #: "module:function" building (source, hand, operator) for a participant
    lab: str | None = None  #: lab file of a real robot (pen holder, calibrated sheet)


def resolve_factory(spec: str) -> Callable[..., Any]:
    import importlib

    module, _, name = spec.partition(":")
    try:
        return getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as e:
        raise TBError(f"participant factory {spec!r} cannot be loaded ({e})") from None


def run_session(job: SessionJob, progress=None, observer=None):
    """Run one session (in this process); returns its :class:`~.session.SessionResult`.
    ``observer`` follows it (a :class:`~.session.SessionObserver`, e.g. the live view)."""
    from teachingbot_cli.study.session import Session, session_folder

    protocol = load_protocol(job.protocol_path)
    participant = load_participant(job.participant_path, warn=False)
    make = resolve_factory(job.factory)
    extra = {"lab": job.lab} if job.lab else {}
    parts = make(participant, protocol, capture=job.capture, robot=job.robot, **extra)
    folder = session_folder(Path(job.out), protocol, participant)
    session = Session(protocol, participant, folder, parts.source, slot=job.slot,
                      hand=parts.hand, robot_factory=parts.robot_factory,
                      operator=parts.operator, resume=job.resume, progress=progress,
                      observer=observer)
    return session.run()


def _exit_with_parent() -> None:
    """A worker whose parent died (killed, not interrupted) stops too instead of running on
    unseen; what it was writing stays ``.partial`` and ``--resume`` redoes it."""
    import threading

    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(0.5)
            if os.getppid() != parent:
                os._exit(3)

    threading.Thread(target=watch, daemon=True, name="parent-watch").start()


_QUEUE = None  # the progress queue of a worker process (set by _init_worker)


def _init_worker(queue) -> None:
    global _QUEUE
    _QUEUE = queue
    one_blas_thread()
    _exit_with_parent()


def _worker(job: SessionJob) -> Any:
    queue = _QUEUE

    def progress(event: dict[str, Any]) -> None:
        queue.put(event)

    try:
        return run_session(job, progress)
    except TBError as e:
        queue.put({"kind": "error", "participant": Path(job.participant_path).stem,
                   "message": str(e)})
        raise


def run_study(jobs_list: Sequence[SessionJob], jobs: int = 1,
              progress: Callable[[dict[str, Any]], None] | None = None,
              observer=None, scheduler: str | None = None) -> list[Any]:
    """Run the sessions; ``progress`` receives the sessions' events (from every process).
    An ``observer`` follows the sessions in this process, one after the other (so not with
    ``jobs > 1``). ``scheduler`` (``tcp://HOST:8786``, ``local[:N]``) runs them on Dask instead
    (:mod:`~teachingbot_cli.study.executors`)."""
    progress = progress or (lambda _e: None)
    if observer is not None and (jobs > 1 or scheduler):
        raise TBError("a live view follows one session at a time in this process: use --jobs 1 "
                      "and no --scheduler")
    if scheduler:
        from teachingbot_cli.study.executors import run_dask

        return run_dask(jobs_list, scheduler, progress)
    one_blas_thread()  # in this process, and inherited by spawned workers
    if jobs <= 1 or len(jobs_list) <= 1:
        return [run_session(job, progress, observer) for job in jobs_list]
    import multiprocessing as mp
    import queue as queue_mod
    from concurrent.futures import ProcessPoolExecutor

    ctx = mp.get_context("spawn")
    q = ctx.Queue()  # handed to the workers when they start: no manager process to outlive us
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_init_worker,
                             initargs=(q,)) as pool:
        futures = [pool.submit(_worker, job) for job in jobs_list]
        pending = set(futures)
        while pending:
            try:
                progress(q.get(timeout=0.1))
            except queue_mod.Empty:
                pass
            pending = {f for f in pending if not f.done()}
        while True:
            try:
                progress(q.get(timeout=0.05))
            except queue_mod.Empty:
                break
        return [f.result() for f in futures]


def plan_jobs(protocol_path: str | Path, participant_paths: Sequence[str | Path], out: str | Path,
              *, resume: bool, robot: str, capture: str | None, factory: str,
              lab: str | None = None) -> list[SessionJob]:
    """Validate the files up front (one-line errors before anything runs) and make the jobs."""
    protocol: Protocol = load_protocol(protocol_path)
    participants = [load_participant(p) for p in participant_paths]
    ids = [p.id for p in participants]
    if len(set(ids)) != len(ids):
        dup = next(i for i in ids if ids.count(i) > 1)
        raise TBError(f"participant {dup} is given twice")
    if not participants:
        raise TBError("no participants given: use --participant FILE or --participants DIR")
    from teachingbot_cli.characters.reference import stroke_counts
    from teachingbot_cli.study.assignment import stroke_groups

    counts = stroke_counts(protocol.characters.set)
    stroke_groups(protocol.characters.set, counts, len(protocol.study.methods))
    from teachingbot_cli.record.manifest import MANIFEST_NAME
    from teachingbot_cli.study.session import session_folder

    for p in participants:
        folder = session_folder(Path(out), protocol, p)
        if not resume and (folder / MANIFEST_NAME).exists():
            raise TBError(f"{folder} already holds a session of {p.id}: use --resume to "
                          "continue it, or choose another --out")
    check_slots(participants)
    return [SessionJob(str(Path(protocol_path)), str(p.path), str(out), p.slot, resume,
                       robot, capture, factory, lab) for p in participants]


def elapsed(t0: float) -> float:
    return round(time.monotonic() - t0, 3)
