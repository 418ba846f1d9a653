"""Feature stores for views and objects, keyed ``f"{scan}_{viewpoint}"`` (docs/formats.md).

One reader per kind, the format chosen from the path: a file is HDF5 (DUET's form), a folder holding ``data.mdb``
an LMDB database (the SAME release's form, ``samenav.sim.lmdb_store``). The file is opened on first read and once
per process: a handle inherited through ``fork`` (dataloader workers) is never reused, the child reopens its own.
Reads go through a bounded LRU cache of read-only arrays, so a long run neither reopens the file per read nor grows
without limit (two bugs of the SAME release).
"""

from __future__ import annotations

import os
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from samenav.sim.geometry import IMAGE_HEIGHT, IMAGE_WIDTH, NUM_VIEWS, angle_feature, relative_angles

__all__ = ["FeatureStore", "ObjectFeatures", "ObjectStore", "feature_format"]

LMDB_SOON_IMAGE = 224  # the SAME release's SOON boxes are in the 224x224 views its features were cut from


def feature_format(path: Path) -> str:
    """``"hdf5"`` for a file, ``"lmdb"`` for a folder holding ``data.mdb``; anything else is an error naming it."""
    from samenav.sim.lmdb_store import LMDB_DATA, is_lmdb

    if path.is_file():
        return "hdf5"
    if is_lmdb(path):
        return "lmdb"
    if path.is_dir():
        raise FileNotFoundError(f"{path}: a folder without {LMDB_DATA}, so not an LMDB feature database")
    raise FileNotFoundError(f"{path}: feature file not found")


class _FileCache:
    """Lazy, fork-aware handle on a feature file (HDF5 or LMDB) plus a bounded LRU cache of decoded entries."""

    def __init__(self, path: str | Path, cache_size: int) -> None:
        self.path = Path(path)
        self.format = feature_format(self.path)
        if cache_size < 0:
            raise ValueError(f"cache_size must be >= 0, got {cache_size}")
        self.cache_size = cache_size
        self._file: Any = None
        self._pid = -1
        self._cache: OrderedDict[str, Any] = OrderedDict()

    @property
    def file(self) -> Any:
        """The open ``h5py.File``, or for LMDB an ``LMDBFile`` (a mapping key -> decoded value)."""
        if self._file is None or self._pid != os.getpid():
            # after fork the parent's handle is not ours to use (nor to close): open a fresh one
            # (cached arrays stay valid: they are plain read-only copies)
            if self.format == "lmdb":
                from samenav.sim.lmdb_store import LMDBFile

                self._file = LMDBFile(self.path)
            else:
                self._file = h5py.File(self.path, "r")
            self._pid = os.getpid()
        return self._file

    def _cached(self, key: str, load: Any) -> Any:
        hit = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            return hit
        value = load(key)
        if self.cache_size:
            self._cache[key] = value
            if len(self._cache) > self.cache_size:
                self._cache.popitem(last=False)
        return value

    def close(self) -> None:
        if self._file is not None and self._pid == os.getpid():
            self._file.close()
        self._file, self._pid = None, -1
        self._cache.clear()

    def __getstate__(self) -> dict[str, Any]:
        # picklable for spawned workers: they reopen the file themselves
        return {**self.__dict__, "_file": None, "_pid": -1, "_cache": OrderedDict()}

    def __contains__(self, key: object) -> bool:
        if isinstance(key, tuple):
            key = f"{key[0]}_{key[1]}"
        return isinstance(key, str) and key in self.file

    def __enter__(self) -> _FileCache:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class FeatureStore(_FileCache):
    """View features: ``store[scan, vp]`` -> read-only (36, D) float32, the first ``dim`` columns of the dataset.

    Files that append classifier logits to the feature (768 + 1000) are sliced to ``dim``; ``dim=None`` keeps all.
    """

    def __init__(self, path: str | Path, dim: int | None = None, cache_size: int = 4096) -> None:
        super().__init__(path, cache_size)
        self.dim = dim

    def __getitem__(self, key: tuple[str, str]) -> np.ndarray:
        scan, vp = key
        return self._cached(f"{scan}_{vp}", self._load)

    def _load(self, key: str) -> np.ndarray:
        if key not in self.file:
            raise KeyError(f"{self.path}: no view features for key '{key}'")
        data = self.file[key]
        if not hasattr(data, "ndim"):  # an LMDB value that is not an array
            raise ValueError(f"{self.path}: key '{key}' holds a {type(data).__name__}, expected a msgpack-numpy "
                             f"array ({NUM_VIEWS}, D)")
        if data.ndim != 2 or data.shape[0] != NUM_VIEWS:
            raise ValueError(f"{self.path}: key '{key}' has shape {data.shape}, expected ({NUM_VIEWS}, D)")
        if self.dim is not None and data.shape[1] < self.dim:
            raise ValueError(f"{self.path}: key '{key}' has {data.shape[1]} columns, fewer than dim={self.dim}")
        # a copy (not a view of a decoded LMDB value, whose unused columns would stay in the cache)
        feats = np.ascontiguousarray(data[:, : self.dim] if self.dim is not None else data[()], dtype=np.float32)
        feats.setflags(write=False)
        return feats

    @property
    def feature_dim(self) -> int:
        """D of the features returned (``dim`` or the width of the file's first dataset)."""
        if self.dim is not None:
            return self.dim
        first = next(iter(self.file.values()), None)
        if first is None:
            raise ValueError(f"{self.path}: empty feature file")
        return int(first.shape[1])


@dataclass(frozen=True)
class ObjectFeatures:
    """The objects seen from one viewpoint, at most ``max_objects`` of them, in file order."""

    feats: np.ndarray  # (K, D) float32
    directions: np.ndarray  # (K, 2) absolute heading, elevation (radians)
    boxes: np.ndarray  # (K, 3) box feature [h/H, w/W, h*w/(H*W)]
    ids: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.ids)

    def angles(self, heading: float, elevation: float = 0.0, size: int = 4) -> np.ndarray:
        """(K, size) angle features of the objects relative to the agent."""
        if not len(self):
            return np.zeros((0, size), dtype=np.float32)
        h, e = relative_angles(self.directions[:, 0], self.directions[:, 1], heading, elevation)
        return angle_feature(h, e, size)


class ObjectStore(_FileCache):
    """REVERIE / SOON object features: ``store[scan, vp]`` -> ObjectFeatures (empty where the key is absent).

    HDF5 (DUET): each dataset is (N, D) with attributes ``directions`` (N, 2), ``obj_ids`` and either ``sizes``
    (N, 2: w, h, REVERIE, 640x480 images) or ``bboxes`` (N, 4: x1, y1, x2, y2, SOON, 600x600). LMDB (the SAME
    release): a record ``fts``, ``obj_ids`` and ``centers`` + ``bboxes`` (x, y, w, h, 640x480) or ``2d_centers`` +
    ``xyxy_bboxes`` (224x224), as ``samenav.sim.lmdb_store`` describes. Either way the box feature is [h/H, w/W,
    area]. ``max_objects`` defaults to the papers' caps: 20 for REVERIE-style files, 100 for SOON-style ones.
    """

    REVERIE_MAX, SOON_MAX = 20, 100

    def __init__(
        self, path: str | Path, dim: int | None = None, max_objects: int | None = None, cache_size: int = 4096
    ) -> None:
        super().__init__(path, cache_size)
        self.dim = dim
        self.max_objects = max_objects

    def __getitem__(self, key: tuple[str, str]) -> ObjectFeatures:
        scan, vp = key
        return self._cached(f"{scan}_{vp}", self._load)

    @property
    def feature_dim(self) -> int:
        if self.dim is None:
            first = next(iter(self.file.values()), None)
            if isinstance(first, Mapping):  # an LMDB record (a malformed one is named when it is read)
                first = first.get("fts")
            self.dim = int(np.shape(first)[1]) if first is not None and np.ndim(first) == 2 else 0
        return self.dim

    def _load(self, key: str) -> ObjectFeatures:
        if key not in self.file:
            return self._freeze(np.zeros((0, self.feature_dim), np.float32), np.zeros((0, 2)), np.zeros((0, 3)), ())
        where = f"{self.path}: key '{key}'"
        if self.format == "lmdb":
            data, directions, ids, box_h, box_w, cap = self._lmdb_record(self.file[key], where)
        else:
            data, directions, ids, box_h, box_w, cap = self._hdf5_record(self.file[key], where)
        k = min(len(data), cap if self.max_objects is None else self.max_objects)
        dim = self.dim if self.dim is not None else data.shape[1]
        if data.shape[1] < dim:
            raise ValueError(f"{where}: has {data.shape[1]} columns, fewer than dim={dim}")
        feats = np.ascontiguousarray(data[:k, :dim], dtype=np.float32)
        directions = np.asarray(directions, dtype=np.float64).reshape(-1, 2)[:k]
        boxes = np.stack([box_h, box_w, box_h * box_w], axis=-1)[:k]
        ids = tuple(x.decode() if isinstance(x, bytes) else str(x) for x in np.asarray(ids).ravel()[:k])
        if not (len(directions) == len(boxes) == len(ids) == k):
            raise ValueError(f"{where}: attributes list fewer objects than the {len(data)} feature rows")
        return self._freeze(feats, directions, boxes, ids)

    def _hdf5_record(self, data: Any, where: str) -> tuple[Any, Any, Any, np.ndarray, np.ndarray, int]:
        """(features, directions, ids, box h, box w, cap) of a DUET dataset and its attributes."""
        attrs = data.attrs
        for name in ("directions", "obj_ids"):
            if name not in attrs:
                raise KeyError(f"{where}: missing attribute '{name}'")
        if "sizes" in attrs:  # REVERIE: (w, h) in a 640x480 image
            w, h = np.asarray(attrs["sizes"], dtype=np.float64).reshape(-1, 2).T
            return data, attrs["directions"], attrs["obj_ids"], h / IMAGE_HEIGHT, w / IMAGE_WIDTH, self.REVERIE_MAX
        if "bboxes" in attrs:  # SOON: (x1, y1, x2, y2) in a 600x600 image
            x1, y1, x2, y2 = np.asarray(attrs["bboxes"], dtype=np.float64).reshape(-1, 4).T
            return data, attrs["directions"], attrs["obj_ids"], (y2 - y1) / 600, (x2 - x1) / 600, self.SOON_MAX
        raise KeyError(f"{where}: needs attribute 'sizes' (REVERIE) or 'bboxes' (SOON)")

    def _lmdb_record(self, record: Any, where: str) -> tuple[Any, Any, Any, np.ndarray, np.ndarray, int]:
        """The same from a SAME release record (a msgpack map), REVERIE- or SOON-style by its fields."""
        if not isinstance(record, Mapping):
            raise ValueError(f"{where}: holds a {type(record).__name__}, expected a map with 'fts', 'obj_ids' and "
                             "'centers' + 'bboxes' (REVERIE) or '2d_centers' + 'xyxy_bboxes' (SOON)")
        for name in ("fts", "obj_ids"):
            if name not in record:
                raise KeyError(f"{where}: missing field '{name}'")
        data = record["fts"]
        if not isinstance(data, np.ndarray) or data.ndim != 2:
            raise ValueError(f"{where}: field 'fts' must be a msgpack-numpy array (N, D), got {type(data).__name__}")
        if "centers" in record and "bboxes" in record:  # REVERIE: (x, y, w, h) in a 640x480 image
            _, _, w, h = np.asarray(record["bboxes"], dtype=np.float64).reshape(-1, 4).T
            return data, record["centers"], record["obj_ids"], h / IMAGE_HEIGHT, w / IMAGE_WIDTH, self.REVERIE_MAX
        if "2d_centers" in record and "xyxy_bboxes" in record:  # SOON: (x1, y1, x2, y2) in a 224x224 image
            x1, y1, x2, y2 = np.asarray(record["xyxy_bboxes"], dtype=np.float64).reshape(-1, 4).T
            size = LMDB_SOON_IMAGE
            return data, record["2d_centers"], record["obj_ids"], (y2 - y1) / size, (x2 - x1) / size, self.SOON_MAX
        raise KeyError(f"{where}: needs fields 'centers' + 'bboxes' (REVERIE) or '2d_centers' + 'xyxy_bboxes' "
                       f"(SOON); it has {', '.join(map(str, record))}")

    @staticmethod
    def _freeze(feats: np.ndarray, directions: np.ndarray, boxes: np.ndarray, ids: tuple[str, ...]) -> ObjectFeatures:
        boxes = boxes.astype(np.float32)
        for arr in (feats, directions, boxes):
            arr.setflags(write=False)
        return ObjectFeatures(feats, directions, boxes, ids)
