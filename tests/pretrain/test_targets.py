"""MRC targets: the generated world's per-view class distributions, their reader and its bad-input refusal."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from samenav.sim.view_classes import ViewClassStore
from samenav.world.build import read_manifest
from samenav.world.camera import VisualVocabulary
from samenav.world.writers.view_classes import class_names, class_vectors, view_class_probs


def test_every_view_target_is_a_distribution_keyed_like_the_features(tiny_world, view_classes_file):
    store = ViewClassStore(view_classes_file)
    assert store.classes == class_names()
    with h5py.File(view_classes_file) as f:
        keys = sorted(f)
    from samenav.data.layout import DataLayout

    with h5py.File(DataLayout(tiny_world).path("view_features")) as views:
        assert keys == sorted(views)
    for key in keys[:20]:
        scan, vp = key.rsplit("_", 1)
        probs = store[scan, vp]
        assert probs.shape == (36, len(class_names()))
        np.testing.assert_allclose(probs.sum(1), 1.0, atol=1e-5)
        assert (probs >= 0).all()


def test_a_view_of_one_class_is_classified_as_it(tiny_world):
    camera = read_manifest(tiny_world)["config"]["camera"]
    classes = class_vectors(VisualVocabulary(camera["feature_dim"], camera["vocab_seed"]))
    names = class_names()
    j = names.index("object:bed")
    feats = np.stack([classes[j], classes[names.index("room:kitchen")] + 0.3 * classes[j]])
    probs = view_class_probs(feats, classes, 0.1)
    assert probs[0].argmax() == j and probs[0, j] > 0.9
    first, second = np.argsort(probs[1])[::-1][:2]
    assert names[int(first)] == "room:kitchen" and second == j  # what else the camera put there comes next


def test_logits_are_refused_with_the_key(tmp_path):
    path = tmp_path / "logits.hdf5"
    with h5py.File(path, "w") as f:
        f.create_dataset("scanA_vp1", data=np.full((36, 5), 3.0, dtype=np.float32))
    with pytest.raises(ValueError, match=r"scanA_vp1.*not a class distribution"):
        ViewClassStore(path)["scanA", "vp1"]
