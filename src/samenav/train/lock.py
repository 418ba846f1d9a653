"""The run folder's lock (one run at a time per folder) and its log file (written once the run may use the folder).

Two trainings in one folder would interleave their checkpoints, logs and ``metrics.json`` (and both crash). The
lock is an ``flock`` on ``<run folder>/.lock``, so the kernel releases it when its process ends however it ends
(SIGKILL included: no stale lock to clear by hand); the file holds the holder's pid for the message a second run
gets, written only once the run has passed its folder checks, so a refused run leaves the file as it found it.
The file itself stays (removing it would race with a run taking it).

The log: Hydra opens ``<run folder>/<task>.log`` before samenav starts, so a relaunch refused by a finished or
locked folder used to append its error to that run's log. :class:`RunLogHandler` (``conf/hydra/default.yaml``) holds
the records in memory until the run claims the folder (:func:`claim_run_logs`, after the lock and the checks), and
drops them when the run stops on a user error first (:func:`drop_run_logs`: the message is on stderr); a command
that never claims writes them when the handler closes, as a plain log file would have.
"""

from __future__ import annotations

import fcntl
import logging
import os
import weakref
from pathlib import Path
from types import TracebackType

from samenav.errors import RunFolderError

LOCK_FILE = ".lock"


class RunLock:
    """``acquire()`` or a ``RunFolderError`` naming the pid that holds the folder; ``record_pid()`` once the run
    may use the folder; ``release()`` (idempotent)."""

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        self.path = self.folder / LOCK_FILE
        self._fd: int | None = None
        self._recorded = False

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
        self._fd = fd
        return self

    def record_pid(self) -> None:
        """Write this process's pid into the lock file, for the message a second run gets."""
        if self._fd is not None:
            os.ftruncate(self._fd, 0)
            os.pwrite(self._fd, f"{os.getpid()}\n".encode(), 0)
            self._recorded = True

    def release(self) -> None:
        if self._fd is not None:
            if self._recorded:
                os.ftruncate(self._fd, 0)
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd, self._recorded = None, False

    def __enter__(self) -> RunLock:
        self.acquire().record_pid()
        return self

    def __exit__(self, kind: type[BaseException] | None, err: BaseException | None, tb: TracebackType | None) -> None:
        self.release()


# -- the run's log file ------------------------------------------------------------------------------------------
_HANDLERS: weakref.WeakSet[RunLogHandler] = weakref.WeakSet()


class RunLogHandler(logging.FileHandler):
    """A log file in the run folder that holds its records until the run claims the folder (see the module
    docstring): claimed, it appends them and every later one; dropped, it writes nothing; neither, it writes them
    when it closes."""

    def __init__(self, filename: str | os.PathLike[str], mode: str = "a", encoding: str | None = None) -> None:
        super().__init__(filename, mode=mode, encoding=encoding, delay=True)
        self.state = "held"
        self.held: list[logging.LogRecord] = []
        _HANDLERS.add(self)

    def emit(self, record: logging.LogRecord) -> None:
        if self.state == "claimed":
            super().emit(record)
        elif self.state == "held":
            self.held.append(record)

    def claim(self) -> None:
        if self.state == "held":
            self.state = "claimed"
            held, self.held = self.held, []
            for record in held:
                super().emit(record)

    def drop(self) -> None:
        if self.state == "held":
            self.state, self.held = "dropped", []

    def close(self) -> None:
        self.claim()
        super().close()


def claim_run_logs() -> None:
    """The run may write its folder: the held log records go to the file, and every later one."""
    for handler in list(_HANDLERS):
        handler.claim()


def drop_run_logs() -> None:
    """The run stopped before it claimed its folder: what it logged stays off the folder's log file."""
    for handler in list(_HANDLERS):
        handler.drop()


def log_to_run_files(logger: logging.Logger, msg: str) -> None:
    """An error the command prints itself (its ``error:`` line) goes to the run's log files only, so the console
    shows it once."""
    record = logger.makeRecord(logger.name, logging.ERROR, __file__, 0, "%s", (msg,), None)
    for handler in list(_HANDLERS):
        handler.handle(record)


__all__ = ["LOCK_FILE", "RunLock", "RunLogHandler", "claim_run_logs", "drop_run_logs", "log_to_run_files"]
