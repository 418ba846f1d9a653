"""HDF5 view / object stores: slicing, LRU bound, fork safety, clear errors."""

from __future__ import annotations

import math
import multiprocessing
import os
import pickle
import sys

import h5py
import numpy as np
import pytest

from samenav.sim import features as F
from samenav.sim.features import FeatureStore, ObjectStore


@pytest.fixture
def view_file(tmp_path):
    path = tmp_path / "views.hdf5"
    with h5py.File(path, "w") as f:
        for k, vp in enumerate(["A", "B", "C"]):
            f.create_dataset(f"house_{vp}", data=np.full((36, 10), k, np.float32), compression="gzip")
    return path


def test_first_dim_columns_read_only(view_file):
    store = FeatureStore(view_file, dim=8)
    feats = store["house", "B"]
    assert feats.shape == (36, 8) and feats.dtype == np.float32 and (feats == 1).all()
    assert not feats.flags.writeable
    assert FeatureStore(view_file).feature_dim == 10
    assert ("house", "A") in store and ("house", "Z") not in store


def test_missing_key_names_file_and_key(view_file):
    with pytest.raises(KeyError, match=r"views.hdf5: no view features for key 'house_Z'"):
        FeatureStore(view_file)["house", "Z"]
    with pytest.raises(FileNotFoundError, match=r"nope\.hdf5"):
        FeatureStore(view_file.parent / "nope.hdf5")


def test_lru_cache_is_bounded(view_file):
    store = FeatureStore(view_file, cache_size=2)
    for vp in ["A", "B", "C", "A"]:
        store["house", vp]
    assert list(store._cache) == ["house_C", "house_A"]


def test_opened_once_and_reopened_after_fork(view_file, monkeypatch):
    store = FeatureStore(view_file, cache_size=0)
    store["house", "A"]
    handle = store._file
    store["house", "B"]
    assert store._file is handle  # not reopened per read
    monkeypatch.setattr(F.os, "getpid", lambda: -12345)  # as in a forked dataloader worker
    store["house", "C"]
    assert store._file is not handle and store._pid == -12345
    clone = pickle.loads(pickle.dumps(store))  # spawned workers get a closed, picklable copy
    assert clone._file is None and (clone["house", "A"] == 0).all()


def test_object_store_reverie_and_soon(tmp_path):
    path = tmp_path / "obj.hdf5"
    with h5py.File(path, "w") as f:
        d = f.create_dataset("house_A", data=np.arange(30 * 6, dtype=np.float32).reshape(30, 6))
        d.attrs["directions"] = np.tile([[math.pi / 2, 0.1]], (30, 1))
        d.attrs["sizes"] = np.tile([[64.0, 48.0]], (30, 1))  # w, h in a 640x480 image
        d.attrs["obj_ids"] = np.arange(30)
        s = f.create_dataset("house_B", data=np.ones((2, 6), np.float32))
        s.attrs["directions"] = [[0.0, 0.0], [math.pi, 0.0]]
        s.attrs["bboxes"] = [[0, 0, 60, 300], [10, 10, 20, 20]]  # x1, y1, x2, y2 in 600x600
        s.attrs["obj_ids"] = [b"7", b"8"]
    store = ObjectStore(path, dim=4)
    rev = store["house", "A"]
    assert len(rev) == 20 and rev.feats.shape == (20, 4)  # REVERIE cap
    np.testing.assert_allclose(rev.boxes[0], [0.1, 0.1, 0.01])  # [h/480, w/640, area]
    assert rev.ids[:2] == ("0", "1")
    np.testing.assert_allclose(rev.angles(math.pi / 2)[0], [0, 1, math.sin(0.1), math.cos(0.1)], atol=1e-6)
    soon = store["house", "B"]
    np.testing.assert_allclose(soon.boxes[0], [0.5, 0.1, 0.05])  # [h/600, w/600, product]
    assert soon.ids == ("7", "8")
    empty = store["house", "C"]  # no objects at this viewpoint: empty, not an error
    assert len(empty) == 0 and empty.feats.shape == (0, 4) and empty.angles(0.0).shape == (0, 4)
    assert len(ObjectStore(path, max_objects=5)["house", "A"]) == 5


def test_object_store_needs_box_attributes(tmp_path):
    path = tmp_path / "obj.hdf5"
    with h5py.File(path, "w") as f:
        d = f.create_dataset("house_A", data=np.ones((1, 4), np.float32))
        d.attrs["directions"] = [[0.0, 0.0]]
        d.attrs["obj_ids"] = [1]
    with pytest.raises(KeyError, match=r"house_A.*'sizes' \(REVERIE\) or 'bboxes'"):
        ObjectStore(path)["house", "A"]


def _read_in_child(store: FeatureStore, parent_handle_id: int, queue) -> None:
    feats = store["house", "C"]
    queue.put((float(feats[0, 0]), id(store._file) != parent_handle_id, store._pid == os.getpid()))


@pytest.mark.skipif(sys.platform == "win32", reason="fork start method")
def test_a_forked_worker_opens_its_own_handle(view_file):
    store = FeatureStore(view_file, cache_size=0)
    assert store["house", "A"][0, 0] == 0  # the parent's handle is open before the fork, as in a DataLoader
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_read_in_child, args=(store, id(store._file), queue))
    child.start()
    value, new_handle, own_pid = queue.get(timeout=60)
    child.join(timeout=60)
    assert child.exitcode == 0 and (value, new_handle, own_pid) == (2.0, True, True)
    assert store["house", "B"][0, 0] == 1  # the parent's handle still works after the child closed its own
