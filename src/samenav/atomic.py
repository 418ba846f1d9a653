"""Files that are whole or absent: write into a temporary file beside the target, flush it to disk, rename it over
the target (one atomic step on POSIX filesystems). Checkpoints, records and logs all go through here, so a kill
at any moment leaves either the old file or the new one under the final name, never part of one."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

TMP_SUFFIX = ".tmp"  # what a write killed half-way leaves beside its target (``.{name}.XXXX.tmp``)


def _fsync_dir(folder: Path) -> None:
    """Make a rename in ``folder`` durable (a crash right after ``os.replace`` could otherwise undo it)."""
    with contextlib.suppress(OSError):  # some filesystems cannot open or fsync a directory; the rename still holds
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def write_atomically(path: str | Path, write: Callable[[IO[bytes]], object]) -> Path:
    """``write(f)`` into a temporary file beside ``path``, fsync, rename over ``path``: readers and a later resume
    see the old file or the new one, never part of one. Raises ``OSError`` (the target is left as it was)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=TMP_SUFFIX, dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)
    return path


def json_default(value: Any) -> Any:
    """JSON for the values records hold besides plain ones: numpy / torch scalars, paths."""
    if hasattr(value, "item"):  # numpy / torch scalars
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def atomic_write_json(path: str | Path, data: Any) -> Path:
    """Write ``data`` as JSON to ``path`` so readers see either the old file or the new one, never a partial one."""
    text = json.dumps(data, indent=1, sort_keys=True, allow_nan=False, default=json_default) + "\n"
    return write_atomically(path, lambda f: f.write(text.encode()))


__all__ = ["TMP_SUFFIX", "atomic_write_json", "json_default", "write_atomically"]
