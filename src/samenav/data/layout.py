"""Where each file lives under a data root laid out like DUET's ``datasets/`` folder.

The procedural world writes this layout and the readers read it, so a user who already has DUET / ScaleVLN /
SAME data points ``data.root`` at their folder and nothing else changes. Every path can be overridden.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class DataLayout:
    """Paths of the standard files under ``root``; ``{split}`` / ``{scan}`` are filled in by the accessors."""

    root: Path
    connectivity_dir: str = "R2R/connectivity"
    view_features: str = "R2R/features/clip_vit-b16_views.hdf5"
    r2r: str = "R2R/annotations/R2R_{split}_enc.json"
    scalevln: str = "ScaleVLN/annotations/scalevln_{split}_enc.jsonl"
    rxr_en: str = "RxR/annotations/rxr_{split}_guide.jsonl"
    reverie: str = "REVERIE/annotations/REVERIE_{split}_enc.json"
    reverie_bboxes: str = "REVERIE/annotations/BBoxes.json"
    reverie_obj_features: str = "REVERIE/features/obj.avg.top3.min80_clip_vit-b16.hdf5"
    soon: str = "SOON/annotations/bert_enc/{split}_enc_pseudo_obj_label.jsonl"
    soon_obj_features: str = "SOON/features/filtered_butd_bboxes.hdf5"
    cvdn: str = "CVDN/annotations/{split}.json"
    objnav_dir: str = "ObjectNav/annotations/{split}"  # one {scan}.json per scene
    r2r_ce: str = "R2R_CE/{split}/{split}.json.gz"

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", Path(self.root))

    @property
    def connectivity(self) -> Path:
        return self.root / self.connectivity_dir

    def annotations(self, task: str, split: str) -> Path:
        """The annotation file (or folder, for ObjectNav) of ``task`` and ``split``."""
        key = "objnav_dir" if task == "objnav" else task
        if not hasattr(self, key) or key in ("root",):
            raise ValueError(f"no annotation layout for task {task!r}")
        return self.root / getattr(self, key).format(split=split)

    def object_features(self, task: str) -> Path | None:
        """Object feature HDF5 for REVERIE / SOON, None for tasks without objects."""
        name = {"reverie": self.reverie_obj_features, "soon": self.soon_obj_features}.get(task)
        return None if name is None else self.root / name

    def path(self, name: str) -> Path:
        return self.root / getattr(self, name)
