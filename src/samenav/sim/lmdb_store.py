"""LMDB feature databases in the form the SAME release (and HM3D-AutoVLN before it) ships them.

A database is a folder holding ``data.mdb``. Keys are ``f"{scan}_{viewpoint}"`` in ASCII; each value is one msgpack
message whose numpy arrays use msgpack-numpy's encoding (the release writes them with ``msgpack_numpy.patch()``):

* view features (``features/img_features/*.lmdb``): an array (36, D);
* REVERIE-style objects (``features/obj_features/reverie_obj_feat``): a map with ``fts`` (N, D), ``obj_ids``,
  ``centers`` (N, 2: absolute heading, elevation in radians) and ``bboxes`` (N, 4: x, y, w, h in a 640x480 view);
* SOON-style objects (``features/obj_features/soon_obj_feat``): ``fts``, ``obj_ids``, ``2d_centers`` (as
  ``centers``) and ``xyxy_bboxes`` (N, 4: x1, y1, x2, y2 in a 224x224 view).

Other fields of a record (``view_ids``, ``obj_names``, ``3d_centers``...) are kept by the release and ignored here.
``LMDBFile`` is a read-only mapping over such a database, the handle ``samenav.sim.features`` stores read through
instead of an ``h5py.File``; ``LMDBWriter`` writes one (the procedural world's ``same`` layout).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import lmdb
import msgpack
import msgpack_numpy
import numpy as np

__all__ = ["LMDB_DATA", "LMDBFile", "LMDBWriter", "is_lmdb", "pack", "unpack"]

LMDB_DATA = "data.mdb"  # the file that makes a folder an LMDB database
# Address space first reserved for a written database (doubled whenever a transaction does not fit); data.mdb
# grows as it fills, so this bounds the file rather than allocates it.
WRITE_MAP_SIZE = 1 << 30


@dataclass
class _Open:
    pid: int
    inode: tuple[int, int]  # (device, inode) of data.mdb when opened
    env: lmdb.Environment
    users: int = 0


# One environment per database and process: LMDB forbids opening a database twice in a process (py-lmdb refuses
# it), yet several stores may read one folder. An entry inherited through fork belongs to the parent: the child
# closes its copy (harmless without a lock file: no reader table is shared) and opens its own. An entry whose
# data.mdb has since been replaced (a regenerated world) is closed too, so no store reads a deleted database.
_OPEN: dict[str, _Open] = {}


def _acquire(path: Path) -> tuple[str, lmdb.Environment]:
    key = os.path.realpath(path)
    stat = os.stat(os.path.join(key, LMDB_DATA))
    inode = (stat.st_dev, stat.st_ino)
    entry = _OPEN.get(key)
    if entry is not None and (entry.pid != os.getpid() or entry.inode != inode):
        entry.env.close()
        entry = None
    if entry is None:
        env = lmdb.open(key, readonly=True, lock=False, readahead=False, subdir=True)
        entry = _OPEN[key] = _Open(os.getpid(), inode, env)
    entry.users += 1
    return key, entry.env


def _release(key: str, env: lmdb.Environment) -> None:
    entry = _OPEN.get(key)
    if entry is None or entry.pid != os.getpid() or entry.env is not env:
        return
    entry.users -= 1
    if entry.users <= 0:
        entry.env.close()
        del _OPEN[key]


def is_lmdb(path: Path) -> bool:
    """A folder holding ``data.mdb`` (what ``lmdb.open(path)`` reads)."""
    return path.is_dir() and (path / LMDB_DATA).is_file()


def pack(value: Any) -> bytes:
    """One value as the release stores it: msgpack with msgpack-numpy arrays."""
    return msgpack.packb(value, default=msgpack_numpy.encode, use_bin_type=True)


def _decode(obj: Any) -> Any:
    """msgpack-numpy's arrays, and the bare ``{data, type, shape}`` map the release's view reader also accepts
    (``np.frombuffer(v[b'data'], v[b'type']).reshape(v[b'shape'])``)."""
    obj = msgpack_numpy.decode(obj)
    if isinstance(obj, dict) and obj.keys() == {b"data", b"type", b"shape"}:
        return np.frombuffer(obj[b"data"], dtype=np.dtype(obj[b"type"])).reshape(obj[b"shape"])
    return obj


def unpack(raw: bytes, where: str) -> Any:
    try:
        return msgpack.unpackb(raw, object_hook=_decode, raw=False)
    except (ValueError, TypeError, msgpack.UnpackException) as err:
        raise ValueError(f"{where}: not a msgpack value ({err})") from None


class LMDBFile(Mapping[str, Any]):
    """Read-only mapping ``key -> decoded value`` over one LMDB database (opened without a lock file, as the
    release opens it, so a read-only data folder works; handles on one folder share its environment)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not is_lmdb(self.path):
            raise FileNotFoundError(f"{self.path}: not an LMDB database (a folder holding {LMDB_DATA})")
        self._key, self.env = _acquire(self.path)
        self._closed = False

    def _raw(self, key: str) -> bytes | None:
        with self.env.begin() as txn:
            return txn.get(key.encode("ascii"))

    def __getitem__(self, key: str) -> Any:
        raw = self._raw(key)
        if raw is None:
            raise KeyError(key)
        return unpack(raw, f"{self.path}: key '{key}'")

    def __contains__(self, key: object) -> bool:
        return isinstance(key, str) and key.isascii() and self._raw(key) is not None

    def __iter__(self) -> Iterator[str]:
        with self.env.begin() as txn:
            keys = [k.decode("ascii") for k in txn.cursor().iternext(keys=True, values=False)]
        return iter(keys)

    def __len__(self) -> int:
        return int(self.env.stat()["entries"])

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            _release(self._key, self.env)

    def __del__(self) -> None:  # a store dropped without close() gives its share of the environment back
        if getattr(self, "_closed", True) is False:
            with contextlib.suppress(Exception):  # at interpreter exit the module may be half torn down
                self.close()


class LMDBWriter:
    """Writes ``key -> value`` into a new database folder, one transaction per ``put_many`` (byte-deterministic:
    no lock file, no timestamps)."""

    def __init__(self, path: Path) -> None:
        if path.exists():
            raise FileExistsError(f"{path}: an LMDB database is written into a new folder")
        path.mkdir(parents=True)
        self.path = path
        self.env = lmdb.open(str(path), map_size=WRITE_MAP_SIZE, subdir=True, lock=False, sync=False)

    def put_many(self, items: Mapping[str, Any]) -> None:
        packed = [(key.encode("ascii"), pack(value)) for key, value in items.items()]
        while True:
            try:
                with self.env.begin(write=True) as txn:
                    for key, value in packed:
                        txn.put(key, value)
                return
            except lmdb.MapFullError:  # the aborted transaction left nothing behind: grow the map and retry
                self.env.set_mapsize(2 * self.env.info()["map_size"])

    def close(self) -> None:
        self.env.sync(True)
        self.env.close()
