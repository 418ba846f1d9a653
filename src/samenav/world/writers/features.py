"""HDF5 view features (``{scan}_{vp}`` -> (36, D) float32) and REVERIE / SOON object features with attributes.

Datasets are written without modification times (``track_times=False``) so files are byte-identical per seed.
"""

from __future__ import annotations

from pathlib import Path
from types import TracebackType

import h5py
import numpy as np

from samenav.world.camera import Camera, SeenObject, soon_box


class _Writer:
    def __init__(self, path: Path, compression: str | None = None) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.compression = compression
        self.file = h5py.File(path, "w", libver="earliest", track_order=False)

    def _put(self, key: str, data: np.ndarray) -> h5py.Dataset:
        kw = {"compression": self.compression, "shuffle": True} if self.compression else {}
        return self.file.create_dataset(key, data=data, track_times=False, **kw)

    def close(self) -> None:
        self.file.close()

    def __enter__(self) -> _Writer:
        return self

    def __exit__(self, t: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None) -> None:
        self.close()


class ViewFeatureWriter(_Writer):
    def write_house(self, camera: Camera) -> None:
        house = camera.house
        for v, vp in enumerate(house.vp_ids):
            self._put(f"{house.scan}_{vp}", camera.view_features(v))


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
        for v, vp in enumerate(house.vp_ids):
            feats, seen = camera.object_features(v, self.max_objects)
            if not seen:
                continue  # readers treat an absent key as "no objects here"
            ds = self._put(f"{house.scan}_{vp}", feats)
            ds.attrs["directions"] = _directions(seen)
            ds.attrs["obj_ids"] = np.array([s.obj.oid for s in seen], dtype=np.int64)
            if self.kind == "reverie":
                ds.attrs["sizes"] = np.array([[s.width_px, s.height_px] for s in seen], dtype=np.float32)
            else:
                ds.attrs["bboxes"] = np.array([soon_box(s) for s in seen], dtype=np.float32)
