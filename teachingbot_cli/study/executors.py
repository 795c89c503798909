"""Where sessions run: worker processes on this machine, or a Dask cluster.

Both executors take the runner's :class:`~teachingbot_cli.study.runner.SessionJob` list and
yield ``(index, SessionResult)`` as sessions finish, forwarding the sessions' progress events.

- **local** (default, nothing to start): spawned worker processes on this machine, one BLAS
  thread each — the runner's own pool (:func:`~teachingbot_cli.study.runner.run_study`).
- **Dask** (``--scheduler tcp://HOST:8786`` for a running cluster, ``local`` / ``local:N`` for a
  cluster of N worker processes started here and stopped afterwards). A worker needs only the
  package and the character data (``tb data fetch`` or ``TB_CHARACTER_DATA``): each task carries
  the *contents* of its protocol, participant and population files and of whatever the session
  folder already holds (a ``--resume``), runs the session in a temporary folder on the worker
  and sends the session's files back; the client holds the session's lock
  (:mod:`~teachingbot_cli.study.lock`) while the task runs (the holder of a stale lock it took
  over goes with the task, so the worker's session logs the takeover as a local run does) and
  writes the files into the output folder in one step (a folder is either absent, its earlier
  state, or the finished session). A worker that
  dies loses only the session it was running: the scheduler runs that task again on another
  worker from the same inputs, and since a simulated session is a pure function of its files
  and seeds (simulated clock, derived random streams), the re-run gives the same files.
  Progress events travel as Dask worker events (topic ``teachingbot-progress-<run>``).

Simulated participants only on Dask: a person's session needs the lab's robot and operator.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from teachingbot_cli.errors import TBError
from teachingbot_cli.study.lock import LOCK_NAME

Progress = Callable[[dict[str, Any]], None]

CONNECT_TIMEOUT = "30s"  #: how long connecting to a --scheduler may take (Dask retries meanwhile)

LOCAL = "local"
DASK_RETRIES = 2
"""Extra tries of a session whose task raised on a worker (a worker that died is handled by the
scheduler's own re-run, up to its ``allowed-failures``)."""


WORKER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}
"""Dask settings of the local cluster's processes (and recommended for a lab's workers,
docs/sweeps.md). A session is one long CPU-bound task; by default each worker samples the
task's stack every 10 ms (the statistical profiler), checks its event loop every 20 ms and
polls the system every 500 ms, and the nanny polls the worker's memory every 100 ms: on two
cores that background work took ~4–5 % of a core per worker (thread CPU measured beside the
task's), a few per cent of a sweep's throughput against ``--jobs 2``. A session needs none of
it; the memory limit still holds (checked every second)."""


def check_scheduler(scheduler: str | None) -> str | None:
    """``None``/``""`` (local processes), ``local``, ``local:N`` or a scheduler address."""
    if not scheduler:
        return None
    s = scheduler.strip()
    if s == LOCAL or s.startswith(LOCAL + ":"):
        _, _, n = s.partition(":")
        if n and (not n.isdigit() or int(n) < 1):
            raise TBError(f"--scheduler {scheduler}: local:N needs a worker count N >= 1")
        return s
    if "://" not in s and ":" not in s:
        raise TBError(f"--scheduler {scheduler}: give a Dask scheduler address "
                      "(tcp://HOST:8786) or local[:N]")
    return s


def _dask():
    try:
        import distributed
    except ImportError:
        raise TBError("--scheduler needs Dask: pip install 'teachingbot[cluster]'") from None
    return distributed


# ---------------------------------------------------------------------------------------------
# Local processes


def iter_local(jobs_list: Sequence[Any], jobs: int, progress: Progress
               ) -> Iterator[tuple[int, Any]]:
    """Sessions in ``jobs`` spawned worker processes (this process when ``jobs`` is 1), as they
    finish. The workers are the runner's (:func:`~teachingbot_cli.study.runner._init_worker`)."""
    import multiprocessing as mp
    import queue as queue_mod
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    from teachingbot_cli.study import runner

    runner.one_blas_thread()
    if jobs <= 1 or len(jobs_list) <= 1:
        for i, job in enumerate(jobs_list):
            yield i, runner.run_session(job, progress)
        return
    ctx = mp.get_context("spawn")
    q = ctx.Queue()

    def drain(timeout: float) -> None:
        while True:
            try:
                progress(q.get(timeout=timeout))
            except queue_mod.Empty:
                return

    with ProcessPoolExecutor(max_workers=min(jobs, len(jobs_list)), mp_context=ctx,
                             initializer=runner._init_worker, initargs=(q,)) as pool:
        index = {pool.submit(runner._worker, job): i for i, job in enumerate(jobs_list)}
        pending = set(index)
        while pending:
            done, pending = wait(pending, timeout=0.1, return_when=FIRST_COMPLETED)
            drain(0.0)
            for f in done:
                drain(0.05)
                yield index[f], f.result()
        drain(0.05)


# ---------------------------------------------------------------------------------------------
# Dask


@dataclass(frozen=True)
class PortableJob:
    """A session as file contents, runnable on any worker with the package and character data."""

    protocol_toml: str
    participant_toml: str
    participant_name: str
    population_toml: str | None
    folder: dict[str, bytes]  #: what the session folder holds already (name → bytes)
    rel_folder: str  #: the session folder relative to the job's output folder
    job: Any  #: the SessionJob (paths are rewritten on the worker)
    topic: str
    #: the runner the session's lock file named when the client took the lock over (a runner
    #: that is gone), so that the worker's session logs it as a local run would; else None
    lock_previous: dict[str, Any] | None = None


def portable(job, topic: str) -> PortableJob:
    """Read a job's files into a :class:`PortableJob` (the protocol with its ``extends``
    resolved)."""
    import tomli_w

    from teachingbot_cli.config import read_toml
    from teachingbot_cli.study.participants import load_participant, population_for
    from teachingbot_cli.study.protocol import load_protocol, protocol_path
    from teachingbot_cli.study.session import session_folder

    if job.robot not in (None, "sim"):
        raise TBError(f"--robot {job.robot}: --scheduler runs simulated sessions only (a real "
                      "arm is driven from the machine beside it: run without --scheduler)")
    protocol = load_protocol(job.protocol_path)
    ppath = Path(job.participant_path)
    participant = load_participant(ppath, warn=False)
    if participant.kind != "simulated":
        raise TBError(f"{ppath}: participant {participant.id} is a person; --scheduler runs "
                      "simulated participants only (a person's session needs the lab's robot "
                      "and operator: run it without --scheduler)")
    resolved = read_toml(protocol_path(job.protocol_path))
    pop = population_for(ppath.parent)
    pop = pop if pop.is_file() else None
    folder = session_folder(Path(job.out), protocol, participant)
    existing: dict[str, bytes] = {}
    if job.resume and folder.is_dir():
        existing = {f.relative_to(folder).as_posix(): f.read_bytes()
                    for f in sorted(folder.rglob("*")) if f.is_file() and f.name != LOCK_NAME}
    rel = folder.relative_to(Path(job.out)).as_posix()
    return PortableJob(tomli_w.dumps(resolved), ppath.read_text(encoding="utf-8"), ppath.name,
                       pop.read_text(encoding="utf-8") if pop else None, existing, rel, job, topic)


def run_portable(pj: PortableJob) -> dict[str, Any]:
    """On a worker: materialise the files, run (or resume) the session, return its files."""
    from teachingbot_cli.study import runner

    runner.one_blas_thread()
    try:
        from distributed import get_worker

        worker = get_worker()
    except (ImportError, ValueError):
        worker = None
    pid = os.getpid()

    def progress(event: dict[str, Any]) -> None:
        if worker is not None:
            worker.log_event(pj.topic, {**event, "worker_pid": pid})

    with tempfile.TemporaryDirectory(prefix="tb-session-") as tmp:
        root = Path(tmp)
        (root / "participants").mkdir()
        proto = root / "protocol.toml"
        proto.write_text(pj.protocol_toml, encoding="utf-8")
        ppath = root / "participants" / pj.participant_name
        ppath.write_text(pj.participant_toml, encoding="utf-8")
        if pj.population_toml is not None:
            (root / "participants" / "population.toml").write_text(pj.population_toml,
                                                                    encoding="utf-8")
        out = root / "out"
        folder = out / pj.rel_folder
        for name, data in pj.folder.items():
            f = folder / name
            f.parent.mkdir(parents=True, exist_ok=True)
            f.write_bytes(data)
        if pj.lock_previous is not None:  # the session takes it over here and says so
            folder.mkdir(parents=True, exist_ok=True)
            (folder / LOCK_NAME).write_text(json.dumps(pj.lock_previous) + "\n",
                                            encoding="utf-8")
        job = replace(pj.job, protocol_path=str(proto), participant_path=str(ppath),
                      out=str(out))
        try:
            result = runner.run_session(job, progress)
        except TBError as e:
            progress({"kind": "error", "participant": ppath.stem, "message": str(e)})
            raise
        files = {f.relative_to(folder).as_posix(): f.read_bytes()
                 for f in sorted(folder.rglob("*")) if f.is_file() and f.name != LOCK_NAME}
        return {"result": result, "files": files, "worker_pid": pid}


def write_folder(target: Path, files: dict[str, bytes]) -> None:
    """Put a session's files at ``target`` in one step: written beside it, then swapped in. The
    session lock the client holds on ``target`` moves with it (same file, same lock)."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = target.with_name(f".{target.name}.incoming-{uuid.uuid4().hex[:8]}")
    staging.mkdir()  # the umask's permissions, as the session itself would have made it
    try:
        for name, data in files.items():
            f = staging / name
            f.parent.mkdir(parents=True, exist_ok=True)
            f.write_bytes(data)
        lock = target / LOCK_NAME
        if lock.exists():
            lock.rename(staging / LOCK_NAME)
        old = None
        if target.exists():
            old = target.with_name(f".{target.name}.old-{uuid.uuid4().hex[:8]}")
            target.rename(old)
        staging.rename(target)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


class DaskCluster:
    """A client on a running scheduler, or on a local cluster started (and stopped) here."""

    def __init__(self, scheduler: str):
        self.scheduler = check_scheduler(scheduler)
        self.client = None
        self.cluster = None

    def __enter__(self) -> DaskCluster:
        distributed = _dask()
        s = self.scheduler
        if s == LOCAL or s.startswith(LOCAL + ":"):
            n = int(s.partition(":")[2] or 0) or max(1, min(2, os.cpu_count() or 1))
            from teachingbot_cli.threads import THREAD_ENV

            env = {k: "1" for k in THREAD_ENV}
            if os.environ.get("TB_CHARACTER_DATA"):
                env["TB_CHARACTER_DATA"] = os.environ["TB_CHARACTER_DATA"]
            import dask

            with dask.config.set(WORKER_CONFIG):  # the nannies hand it to their workers
                self.cluster = distributed.LocalCluster(
                    n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                    worker_dashboard_address=None, env=env, silence_logs=40)
                self.client = distributed.Client(self.cluster)
        else:
            try:
                self.client = distributed.Client(s, timeout=CONNECT_TIMEOUT)
            except (OSError, TimeoutError) as e:
                raise TBError(f"--scheduler {s}: cannot reach the Dask scheduler ({e})") from None
        return self

    def __exit__(self, *exc) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def iter_dask(jobs_list: Sequence[Any], scheduler: str, progress: Progress,
              cluster: DaskCluster | None = None) -> Iterator[tuple[int, Any]]:
    """Sessions as Dask tasks (see the module docstring), as they finish."""
    import queue as queue_mod

    if not jobs_list:
        return
    topic = f"teachingbot-progress-{uuid.uuid4().hex[:12]}"
    portables = [portable(j, topic) for j in jobs_list]  # file problems before anything runs
    from teachingbot_cli.study.lock import SessionLock

    locks: dict[int, SessionLock] = {}
    try:  # this process is the sessions' runner of record: it holds their locks meanwhile
        for i, (j, pj) in enumerate(zip(jobs_list, portables, strict=True)):
            locks[i] = SessionLock(Path(j.out) / pj.rel_folder).acquire()
            if locks[i].previous is not None:
                portables[i] = replace(pj, lock_previous=locks[i].previous.to_json())
    except BaseException:
        for lock in locks.values():
            lock.release()
        raise
    owned = cluster is None
    cluster = cluster or DaskCluster(scheduler)
    if owned:
        try:
            cluster.__enter__()
        except BaseException:
            for lock in locks.values():
                lock.release()
            raise
    events: queue_mod.Queue = queue_mod.Queue()
    try:
        distributed = _dask()
        client = cluster.client
        client.subscribe_topic(topic, lambda ev: events.put(ev[1]))
        futures = {}
        for i, pj in enumerate(portables):
            key = f"tb-session-{Path(pj.rel_folder).name}-{uuid.uuid4().hex[:8]}"
            futures[client.submit(run_portable, pj, key=key, retries=DASK_RETRIES,
                                  pure=False)] = i

        def drain() -> None:
            while True:
                try:
                    ev = events.get_nowait()
                except queue_mod.Empty:
                    return
                progress(ev)  # with the worker's ``worker_pid``

        pending = set(futures)
        while pending:
            batch = [f for f in pending if f.done()]
            if not batch:
                drain()
                time.sleep(0.1)
                continue
            for f in batch:
                pending.discard(f)
                i = futures.pop(f)
                try:
                    out = f.result()
                except TBError:
                    raise
                except distributed.client.FutureCancelledError as e:
                    raise TBError(f"session task {f.key} was cancelled ({e})") from None
                job = jobs_list[i]
                target = Path(job.out) / portables[i].rel_folder
                write_folder(target, out["files"])
                locks.pop(i).release()
                result = replace(out["result"], folder=target)
                f.release()  # the cluster may forget the session's files now
                del out
                drain()
                yield i, result
        drain()
    finally:
        for lock in locks.values():
            lock.release()
        try:
            cluster.client.unsubscribe_topic(topic)
        except Exception:
            pass
        if owned:
            cluster.__exit__(None, None, None)


def run_dask(jobs_list: Sequence[Any], scheduler: str, progress: Progress) -> list[Any]:
    """:func:`~teachingbot_cli.study.runner.run_study` on Dask: the results in job order."""
    results: list[Any] = [None] * len(jobs_list)
    for i, r in iter_dask(jobs_list, scheduler, progress):
        results[i] = r
    return results


def iter_sessions(jobs_list: Sequence[Any], *, jobs: int = 1, scheduler: str | None = None,
                  progress: Progress | None = None, cluster: DaskCluster | None = None
                  ) -> Iterator[tuple[int, Any]]:
    """The executor seam: local processes, or Dask when ``scheduler`` (or ``cluster``) is given."""
    progress = progress or (lambda _e: None)
    if cluster is not None or check_scheduler(scheduler):
        yield from iter_dask(jobs_list, scheduler or "", progress, cluster)
    else:
        yield from iter_local(jobs_list, jobs, progress)
