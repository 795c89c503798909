"""One runner per session: an exclusive operating-system lock on the session folder.

A session is recorded into one folder; two runners on it would write the same files (or one
would rename the other's live ``.partial``). While it records, a runner holds ``flock`` on
``<folder>/session.lock`` and writes its pid, host and start time into that file. A second
runner cannot take the lock and is refused with one line naming the holder. The lock belongs
to the open file, so the operating system releases it when the runner exits in any way — a
crash, a kill, a power cut — and the next runner takes it over: the holder the file still
names is then recognised as gone and logged in the manifest. The file itself is never removed
(removing it would let two runners lock two different files of the same name).

``flock`` works on local file systems and on NFS (Linux maps it to NFS byte-range locks); on a
file system without locks the runner stops with a one-line error rather than run unguarded.
"""

from __future__ import annotations

import errno
import json
import os
import socket
import sys
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from teachingbot_cli.errors import StorageError, TBError

LOCK_NAME = "session.lock"


class SessionBusy(TBError):
    """Another runner holds the session's lock."""

    exit_code = 6


@dataclass(frozen=True)
class Holder:
    """Who holds (or held) a session's lock."""

    pid: int
    host: str
    since: str
    command: str = ""

    @classmethod
    def read(cls, fd: int) -> Holder | None:
        try:
            raw = os.pread(fd, 4096, 0)
            doc = json.loads(raw.decode("utf-8")) if raw.strip() else None
            return None if not isinstance(doc, dict) else cls(
                int(doc["pid"]), str(doc["host"]), str(doc.get("since", "")),
                str(doc.get("command", "")))
        except (OSError, ValueError, KeyError, TypeError):
            return None

    @property
    def here(self) -> bool:
        return self.host == socket.gethostname()

    def alive(self) -> bool | None:
        """Whether the holder's process still runs (None: on another host, cannot tell)."""
        if not self.here:
            return None
        try:
            os.kill(self.pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        return True

    def describe(self) -> str:
        since = f", since {self.since}" if self.since else ""
        return f"pid {self.pid} on host {self.host}{since}"

    def to_json(self) -> dict[str, Any]:
        return {"pid": self.pid, "host": self.host, "since": self.since,
                "command": self.command}


class SessionLock:
    """``with SessionLock(folder) as lock:`` — held for the block; ``lock.previous`` is the
    holder the file named when the lock was taken over (a runner that is gone), else None."""

    def __init__(self, folder: str | os.PathLike[str]):
        self.folder = Path(folder)
        self.path = self.folder / LOCK_NAME
        self.previous: Holder | None = None
        self._fd: int | None = None

    def acquire(self) -> SessionLock:
        import fcntl

        self.folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            holder = Holder.read(fd)
            os.close(fd)
            if e.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
                who = holder.describe() if holder else "a process that has not said who it is"
                raise SessionBusy(f"{self.folder}: another runner is recording this session "
                                  f"({who}); wait for it to finish or stop it — two runners "
                                  "would write into the same files") from None
            raise StorageError(f"{self.path}: cannot be locked ({e.strerror}): keep the runs "
                               "on a file system that supports locks (a local disk or NFS)"
                               ) from None
        previous = Holder.read(fd)
        me = Holder(os.getpid(), socket.gethostname(),
                    datetime.now(UTC).isoformat(timespec="seconds"),
                    " ".join([Path(sys.argv[0]).name, *sys.argv[1:]])[:300])
        if previous is not None and (previous.pid, previous.host) != (me.pid, me.host):
            self.previous = previous
        data = (json.dumps(me.to_json(), ensure_ascii=False) + "\n").encode()
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, data, 0)
            os.fsync(fd)
        except OSError as e:
            os.close(fd)
            if e.filename is None:
                e.filename = str(self.path)
            raise
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is None:
            return
        import fcntl

        try:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
        finally:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> SessionLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()
