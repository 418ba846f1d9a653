"""The run folder's lock: one run at a time per folder.

Two trainings in one folder would interleave their checkpoints, logs and ``metrics.json`` (and both crash). The
lock is an ``flock`` on ``<run folder>/.lock``, so the kernel releases it when its process ends however it ends
(SIGKILL included: no stale lock to clear by hand); the file holds the holder's pid for the message a second run
gets. The file itself stays (removing it would race with a run taking it).
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path
from types import TracebackType

from samenav.train.errors import RunFolderError

LOCK_FILE = ".lock"


class RunLock:
    """``acquire()`` or a ``RunFolderError`` naming the pid that holds the folder; ``release()`` (idempotent)."""

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        self.path = self.folder / LOCK_FILE
        self._fd: int | None = None

    def acquire(self) -> RunLock:
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as err:
            raise RunFolderError(f"run folder {self.folder}: cannot create {LOCK_FILE} ({err.strerror or err}); "
                                 "choose another with hydra.run.dir=...") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise RunFolderError(f"run folder {self.folder} is in use by another run (pid {holder}); wait for it "
                                 "to end, or choose another folder with hydra.run.dir=...") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            os.ftruncate(self._fd, 0)
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, kind: type[BaseException] | None, err: BaseException | None, tb: TracebackType | None) -> None:
        self.release()


__all__ = ["LOCK_FILE", "RunLock"]
