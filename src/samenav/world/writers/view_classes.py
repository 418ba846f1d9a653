"""MRC targets of a generated world: per view, a class distribution over the world's visual vocabulary.

DUET's masked region classification predicts, for a masked view, the class probabilities its image classifier gave
that view (ImageNet logits of the feature extractor). The procedural world's camera builds every view feature from
its visual vocabulary (room types, object categories, structure tokens), so the world's own classifier is exact:
score the view feature against each class's vocabulary vector and take the softmax. The file is keyed like the
view features (``{scan}_{vp}`` -> (36, C) float32, rows summing to 1) and lists its classes in the ``classes``
attribute, so real data (the extractor's probabilities in the same layout) reads the same way
(:class:`samenav.sim.view_classes.ViewClassStore`).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import h5py
import numpy as np

from samenav.world import catalog
from samenav.world.camera import VisualVocabulary

VIEW_CLASSES_FILE = "pretrain/view_classes.hdf5"  # under a generated world's root
DEFAULT_TEMPERATURE = 0.1  # cosine / T: the dominant region takes most of the mass, what else is in view the rest


def class_names() -> list[str]:
    """The classifier's classes: room types, object categories, then the structure tokens (door, stairs, ...)."""
    return ([f"room:{r}" for r in catalog.ROOM_TYPES] + [f"object:{c}" for c in catalog.CATEGORIES]
            + list(catalog.STRUCTURE_TOKENS))  # fmt: skip


def class_vectors(vocab: VisualVocabulary) -> np.ndarray:
    """(C, D) unit vectors of :func:`class_names` in ``vocab`` (objects by category, as the camera embeds them)."""
    rows = []
    for name in class_names():
        kind, _, value = name.partition(":")
        if kind == "room":
            rows.append(vocab.room(value))
        elif kind == "object":
            rows.append(vocab.category(value))
        else:
            rows.append(vocab.vec(name))
    return np.asarray(rows, dtype=np.float64)


def view_class_probs(feats: np.ndarray, classes: np.ndarray, temperature: float = DEFAULT_TEMPERATURE) -> np.ndarray:
    """(V, C) softmax over classes of the cosine between each view feature and each class vector."""
    if temperature <= 0:
        raise ValueError(f"temperature must be > 0, got {temperature}")
    f = feats / np.maximum(np.linalg.norm(feats, axis=1, keepdims=True), 1e-12)
    logits = (f @ classes.T) / temperature
    logits -= logits.max(axis=1, keepdims=True)
    p = np.exp(logits)
    return (p / p.sum(axis=1, keepdims=True)).astype(np.float32)


def write_view_classes(root: str | Path, out: str | Path | None = None,
                       temperature: float = DEFAULT_TEMPERATURE) -> Path:  # fmt: skip
    """Write the MRC targets of the generated world at ``root`` (default ``root/pretrain/view_classes.hdf5``).

    Written to a temporary file renamed into place, so a concurrent or interrupted writer never leaves half a file.
    """
    from samenav.data.layout import DataLayout
    from samenav.world.build import read_manifest

    root = Path(root)
    camera = read_manifest(root)["config"]["camera"]
    vocab = VisualVocabulary(int(camera["feature_dim"]), int(camera["vocab_seed"]))
    classes = class_vectors(vocab)
    target = Path(out) if out is not None else root / VIEW_CLASSES_FILE
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent)
    os.close(fd)
    try:
        with h5py.File(DataLayout(root).path("view_features"), "r") as views, h5py.File(tmp, "w") as f:
            f.attrs["classes"] = np.array(class_names(), dtype=h5py.string_dtype())
            f.attrs["temperature"] = float(temperature)
            for key in sorted(views):
                f.create_dataset(key, data=view_class_probs(np.asarray(views[key]), classes, temperature),
                                 track_times=False)  # fmt: skip
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return target


__all__ = ["DEFAULT_TEMPERATURE", "VIEW_CLASSES_FILE", "class_names", "class_vectors", "view_class_probs",
           "write_view_classes"]
