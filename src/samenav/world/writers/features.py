"""View features (``{scan}_{vp}`` -> (36, D) float32) and REVERIE / SOON object features, as HDF5 or LMDB.

The path picks the format, as readers pick it (``samenav.sim.features``): a ``.hdf5`` / ``.h5`` name is DUET's HDF5
(object attributes ``directions``, ``obj_ids``, ``sizes`` or ``bboxes``), any other name an LMDB folder in the SAME
release's form (``samenav.sim.lmdb_store``: records ``fts``, ``obj_ids``, ``centers`` + ``bboxes`` or ``2d_centers``
+ ``xyxy_bboxes``). Both describe the same objects: a reader gets the same features, directions and box features
from either. HDF5 datasets are written without modification times (``track_times=False``) and LMDB folders without
a lock file, so files are byte-identical per seed.
"""

from __future__ import annotations

from pathlib import Path
from types import TracebackType

import h5py
import numpy as np

from samenav.sim.features import LMDB_SOON_IMAGE
from samenav.sim.geometry import IMAGE_HEIGHT, IMAGE_WIDTH
from samenav.sim.lmdb_store import LMDBWriter
from samenav.world.camera import SOON_IMAGE, Camera, SeenObject, soon_box

HDF5_SUFFIXES = (".hdf5", ".h5")


class _Writer:
    def __init__(self, path: Path, compression: str | None = None) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.compression = compression
        self.lmdb = LMDBWriter(path) if path.suffix not in HDF5_SUFFIXES else None
        self.file = None if self.lmdb else h5py.File(path, "w", libver="earliest", track_order=False)

    def _put(self, key: str, data: np.ndarray) -> h5py.Dataset:
        kw = {"compression": self.compression, "shuffle": True} if self.compression else {}
        return self.file.create_dataset(key, data=data, track_times=False, **kw)

    def close(self) -> None:
        if self.lmdb is not None:
            self.lmdb.close()
        else:
            self.file.close()

    def __enter__(self) -> _Writer:
        return self

    def __exit__(self, t: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None) -> None:
        self.close()


class ViewFeatureWriter(_Writer):
    def write_house(self, camera: Camera) -> None:
        house = camera.house
        views = {f"{house.scan}_{vp}": camera.view_features(v) for v, vp in enumerate(house.vp_ids)}
        if self.lmdb is not None:
            self.lmdb.put_many(views)
            return
        for key, feats in views.items():
            self._put(key, feats)


def _directions(seen: list[SeenObject]) -> np.ndarray:
    return np.array([[s.heading, s.elevation] for s in seen], dtype=np.float32).reshape(-1, 2)


class ObjectFeatureWriter(_Writer):
    """``kind`` ``reverie``: attrs ``sizes`` (w, h pixels of a 640x480 view); ``soon``: ``bboxes`` (600x600)."""

    def __init__(self, path: Path, kind: str, max_objects: int) -> None:
        super().__init__(path)
        if kind not in ("reverie", "soon"):
            raise ValueError(f"object feature kind must be 'reverie' or 'soon', got {kind!r}")
        self.kind = kind
        self.max_objects = max_objects

    def write_house(self, camera: Camera) -> None:
        house = camera.house
        records = {}
        for v, vp in enumerate(house.vp_ids):
            feats, seen = camera.object_features(v, self.max_objects)
            if not seen:
                continue  # readers treat an absent key as "no objects here"
            if self.lmdb is not None:
                records[f"{house.scan}_{vp}"] = self._record(feats, seen)
                continue
            ds = self._put(f"{house.scan}_{vp}", feats)
            ds.attrs["directions"] = _directions(seen)
            ds.attrs["obj_ids"] = np.array([s.obj.oid for s in seen], dtype=np.int64)
            if self.kind == "reverie":
                ds.attrs["sizes"] = np.array([[s.width_px, s.height_px] for s in seen], dtype=np.float32)
            else:
                ds.attrs["bboxes"] = np.array([soon_box(s) for s in seen], dtype=np.float32)
        if self.lmdb is not None:
            self.lmdb.put_many(records)

    def _record(self, feats: np.ndarray, seen: list[SeenObject]) -> dict[str, object]:
        """The SAME release's record of one viewpoint: the HDF5 attributes under its names and image sizes (boxes go
        through float32, as the HDF5 attributes do, so both forms give the same box features)."""
        directions = [[float(x) for x in d] for d in _directions(seen)]
        ids = [str(s.obj.oid) for s in seen]
        if self.kind == "reverie":  # x, y, w, h in a 640x480 view; the box centred in it
            wh = np.array([[s.width_px, s.height_px] for s in seen], dtype=np.float32).astype(np.float64)
            boxes = [[(IMAGE_WIDTH - w) / 2, (IMAGE_HEIGHT - h) / 2, w, h] for w, h in wh.tolist()]
            return {"fts": feats, "obj_ids": ids, "centers": directions, "bboxes": boxes}
        xyxy = np.array([soon_box(s) for s in seen], dtype=np.float32).astype(np.float64)
        scaled = (xyxy * (LMDB_SOON_IMAGE / SOON_IMAGE)).tolist()  # 600x600 -> the release's 224x224 views
        return {"fts": feats, "obj_ids": ids, "2d_centers": directions, "xyxy_bboxes": scaled}
