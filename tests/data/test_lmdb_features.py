"""The SAME release's LMDB feature folders read through the same stores as DUET's HDF5 files.

Records are packed here the way the release's own writer packs them (HM3D-AutoVLN's
``step06_extract_obj_features.py``: ``msgpack.packb`` of a dict of lists and one array under msgpack-numpy), with
the fields the release keeps and samenav ignores, so the test reads what a user's folder holds.
"""

from __future__ import annotations

import math
import pickle
import shutil
from pathlib import Path

import msgpack
import msgpack_numpy
import numpy as np
import pytest

from samenav.sim.features import FeatureStore, ObjectStore, feature_format
from samenav.sim.lmdb_store import LMDBFile, LMDBWriter


def _release_db(path: Path, records: dict[str, object]) -> Path:
    """A database as the release writes it (``msgpack_numpy.patch()`` then ``msgpack.packb``)."""
    import lmdb

    env = lmdb.open(str(path), map_size=1 << 24)
    with env.begin(write=True) as txn:
        for key, value in records.items():
            txn.put(key.encode("ascii"), msgpack.packb(value, default=msgpack_numpy.encode))
    env.close()
    return path


def test_view_features_from_lmdb(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    feats = {f"scanA_vp{k}": rng.standard_normal((36, 12)).astype(np.float32) for k in range(3)}
    path = _release_db(tmp_path / "MP3D_habitat_clip_b16.lmdb", feats)
    assert feature_format(path) == "lmdb"
    store = FeatureStore(path, dim=8)
    got = store["scanA", "vp1"]
    assert got.dtype == np.float32 and got.shape == (36, 8) and not got.flags.writeable
    np.testing.assert_array_equal(got, feats["scanA_vp1"][:, :8])
    assert got.base is None or got.base.nbytes == got.nbytes  # the unused columns are not kept in the cache
    assert FeatureStore(path).feature_dim == 12 and ("scanA", "vp2") in store and ("scanA", "nope") not in store
    with pytest.raises(KeyError, match=r"MP3D_habitat_clip_b16.lmdb: no view features for key 'scanA_nope'"):
        store["scanA", "nope"]
    bare = {b"data": feats["scanA_vp2"].tobytes(), b"type": "float32", b"shape": [36, 12]}  # no msgpack-numpy tag
    assert np.array_equal(FeatureStore(_release_db(tmp_path / "bare.lmdb", {"scanA_vp2": bare}))["scanA", "vp2"],
                          feats["scanA_vp2"])  # fmt: skip
    clone = pickle.loads(pickle.dumps(store))  # spawned dataloader workers reopen the database themselves
    np.testing.assert_array_equal(clone["scanA", "vp0"], feats["scanA_vp0"][:, :8])
    store.close()


def test_format_comes_from_the_path_and_bad_folders_are_named(tmp_path: Path) -> None:
    (tmp_path / "obj_feat").mkdir()
    with pytest.raises(FileNotFoundError, match=r"obj_feat: a folder without data.mdb, so not an LMDB feature"):
        ObjectStore(tmp_path / "obj_feat")
    with pytest.raises(FileNotFoundError, match=r"gone.hdf5: feature file not found"):
        FeatureStore(tmp_path / "gone.hdf5")
    path = _release_db(tmp_path / "views.lmdb", {"s_a": {"fts": np.zeros((2, 3))}, "s_b": np.zeros((5, 4))})
    assert feature_format(path) == "lmdb"
    with pytest.raises(ValueError, match=r"views.lmdb: key 's_a' holds a dict, expected a msgpack-numpy array"):
        FeatureStore(path)["s", "a"]
    with pytest.raises(ValueError, match=r"key 's_b' has shape \(5, 4\), expected \(36, D\)"):
        FeatureStore(path)["s", "b"]


def _reverie_record(n: int, dim: int, rng: np.random.Generator) -> dict[str, object]:
    """The release's REVERIE record: xywh boxes in a 640x480 view, centers = (heading, elevation) in radians."""
    return {
        "scanvp": "scanA_vp0",
        "obj_ids": [str(100 + i) for i in range(n)],
        "view_ids": [int(i) for i in rng.integers(0, 36, n)],
        "obj_names": ["chair"] * n,
        "bboxes": [[10.0 * i, 5.0, 64.0 + i, 48.0 + 2 * i] for i in range(n)],
        "centers": [[0.1 * i, -0.2] for i in range(n)],
        "fts": rng.standard_normal((n, dim)).astype(np.float32),
    }


def test_reverie_and_soon_records_as_the_release_reads_them(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    reverie = _reverie_record(25, 768 + 1000, rng)  # ViT features + ImageNet logits, as the release stores them
    soon = {"obj_ids": ["7", "8"], "2d_centers": [[1.0, 0.5], [2.0, -0.5]],
            "xyxy_bboxes": [[0.0, 0.0, 112.0, 56.0], [10.0, 20.0, 30.0, 244.0]],
            "fts": rng.standard_normal((2, 768)).astype(np.float32)}  # fmt: skip
    store = ObjectStore(_release_db(tmp_path / "reverie_obj_feat", {"scanA_vp0": reverie}), dim=768)
    objs = store["scanA", "vp0"]
    assert len(objs) == ObjectStore.REVERIE_MAX and objs.ids[:2] == ("100", "101")  # the paper's cap of 20
    np.testing.assert_array_equal(objs.feats, reverie["fts"][:20, :768])
    np.testing.assert_allclose(objs.directions[3], [0.3, -0.2])
    w, h = reverie["bboxes"][3][2:]  # the release: [h / 480, w / 640, area]
    np.testing.assert_allclose(objs.boxes[3], [h / 480, w / 640, h / 480 * w / 640], rtol=1e-6)
    assert len(store["scanA", "elsewhere"]) == 0 and store["scanA", "elsewhere"].feats.shape == (0, 768)
    np.testing.assert_allclose(objs.angles(0.3, -0.2)[3], [0, 1, 0, 1], atol=1e-6)  # facing the object
    soon_objs = ObjectStore(_release_db(tmp_path / "soon_obj_feat", {"scanB_vp9": soon}))["scanB", "vp9"]
    assert soon_objs.ids == ("7", "8") and soon_objs.feats.shape == (2, 768)
    np.testing.assert_allclose(soon_objs.boxes, [[0.25, 0.5, 0.125], [1.0, 20 / 224, 20 / 224]], rtol=1e-6)
    np.testing.assert_allclose(soon_objs.directions, [[1.0, 0.5], [2.0, -0.5]])


@pytest.mark.parametrize(("edit", "message"), [
    (lambda r: r.pop("fts"), r"key 'scanA_vp0': missing field 'fts'"),
    (lambda r: r.pop("centers"), r"needs fields 'centers' \+ 'bboxes' \(REVERIE\) or '2d_centers' \+ 'xyxy_bboxes'"),
    (lambda r: r.update(fts=[[1.0, 2.0]]), r"field 'fts' must be a msgpack-numpy array \(N, D\), got list"),
    (lambda r: r.update(obj_ids=["1"]), r"attributes list fewer objects than the 3 feature rows"),
])  # fmt: skip
def test_a_record_of_the_wrong_layout_is_named(tmp_path: Path, edit: object, message: str) -> None:
    record = _reverie_record(3, 8, np.random.default_rng(2))
    edit(record)  # type: ignore[operator]
    store = ObjectStore(_release_db(tmp_path / "reverie_obj_feat", {"scanA_vp0": record}))
    with pytest.raises((KeyError, ValueError), match=message):
        store["scanA", "vp0"]


def test_not_msgpack_is_named(tmp_path: Path) -> None:
    import lmdb

    env = lmdb.open(str(tmp_path / "db"))
    with env.begin(write=True) as txn:
        txn.put(b"s_v", b"\xc1 not msgpack")
    env.close()
    with pytest.raises(ValueError, match=r"db: key 's_v': not a msgpack value"):
        FeatureStore(tmp_path / "db")["s", "v"]


def test_writer_is_deterministic_and_grows_its_map(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from samenav.sim import lmdb_store

    monkeypatch.setattr(lmdb_store, "WRITE_MAP_SIZE", 1 << 16)  # far too small: the writer must grow it
    values = {f"s_{k:03d}": np.full((36, 64), k, np.float32) for k in range(40)}
    for name in ("a", "b"):
        writer = LMDBWriter(tmp_path / name)
        writer.put_many(dict(list(values.items())[:20]))
        writer.put_many(dict(list(values.items())[20:]))
        writer.close()
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["data.mdb"]  # no lock file
    assert (tmp_path / "a" / "data.mdb").read_bytes() == (tmp_path / "b" / "data.mdb").read_bytes()
    db = LMDBFile(tmp_path / "a")
    assert len(db) == 40 and list(db) == sorted(values) and math.isclose(float(db["s_007"][0, 0]), 7.0)
    with pytest.raises(FileExistsError, match="written into a new folder"):
        LMDBWriter(tmp_path / "a")


def _read_in_forked_child(store: FeatureStore, queue: object) -> None:
    queue.put(float(store["s", "v1"][0, 0]))  # type: ignore[attr-defined]


def test_one_environment_per_folder_and_a_forked_worker_opens_its_own(tmp_path: Path) -> None:
    """LMDB allows one open per database and process: two stores share it, a forked worker (dataloader) reopens."""
    import multiprocessing

    from samenav.sim import lmdb_store

    path = _release_db(tmp_path / "views.lmdb", {f"s_v{k}": np.full((36, 4), k, np.float32) for k in range(2)})
    a, b = FeatureStore(path, cache_size=0), FeatureStore(path, cache_size=0)
    assert a["s", "v0"][0, 0] == 0 and b["s", "v1"][0, 0] == 1 and a.file.env is b.file.env
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_read_in_forked_child, args=(a, queue))
    child.start()
    child.join(30)
    assert child.exitcode == 0 and queue.get(timeout=5) == 1.0
    a.close()
    assert b["s", "v0"][0, 0] == 0  # the other store still reads
    b.close()
    assert str(path.resolve()) not in lmdb_store._OPEN  # the last close released it
    # a folder replaced under a store that was never closed (a regenerated world) is read anew, not from the old one
    stale = FeatureStore(path, cache_size=0)
    stale["s", "v0"]
    shutil.rmtree(path)
    _release_db(path, {"s_v0": np.full((36, 4), 9, np.float32)})
    assert FeatureStore(path, cache_size=0)["s", "v0"][0, 0] == 9
