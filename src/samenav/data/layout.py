"""Where each file lives under a data root: the DUET, ScaleVLN and SAME release layouts, and samenav's own.

A user who already has DUET / ScaleVLN / SAME data points ``data.root`` at their folder and picks the layout
their files follow (``data/layout=duet|scalevln|same``); nothing else changes. The presets live in
``conf/data/layout/{name}.yaml`` (one home for Hydra and for Python: ``DataLayout.preset``) and any single path can
be overridden (``data.layout.KEY=...``). The procedural world writes any layout, so every preset is tested.

Splits: samenav names splits ``train``, ``val_seen``, ``val_unseen``, ``test`` in metrics keys. ``splits`` maps
them, per task, to the name in the release's file (SOON ``val_unseen`` -> ``val_unseen_house`` in SAME); a task
listed there has exactly the splits it maps. A split name that is not mapped is used as it is, so a release's own
split (``val_unseen_instrs``, ``val_train_seen``) can be asked for by name.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from samenav.tasks import SPLITS, TASKS, TaskTable, get_task

# The annotation field of each task (``TaskSpec.annotations``; ObjectNav: a folder of one JSON per scene).
ANNOTATION_KEYS: Mapping[str, str] = TaskTable(lambda spec: spec.annotations)


def layout_dir() -> Path:
    """``conf/data/layout``: the presets (the same files Hydra composes as ``data/layout=NAME``)."""
    from samenav import CONF_DIR

    return CONF_DIR / "data" / "layout"


def available_layouts() -> list[str]:
    return sorted(p.stem for p in layout_dir().glob("*.yaml"))


@dataclass(frozen=True)
class DataLayout:
    """Paths of the standard files under ``root`` (samenav's own layout by default; see ``preset``)."""

    root: Path
    name: str = "samenav"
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
    # task -> {samenav split: split name in the file}; a listed task has exactly these splits
    splits: Mapping[str, Mapping[str, str]] = field(default_factory=lambda: {"scalevln": {"train": "train"}})
    # task -> {samenav split: path under root} for files whose name does not follow the task's pattern
    files: Mapping[str, Mapping[str, str]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", Path(self.root))
        for key in PATH_KEYS:
            value = getattr(self, key)
            if not isinstance(value, str) or not value:
                raise ValueError(f"data layout {self.name!r}: '{key}' must be a non-empty path, got {value!r}")
        for key in ("splits", "files"):
            object.__setattr__(self, key, self._per_task(key, getattr(self, key)))

    def _per_task(self, key: str, value: Any) -> dict[str, dict[str, str]]:
        out: dict[str, dict[str, str]] = {}
        for task, names in dict(value or {}).items():
            if task not in TASKS:
                raise ValueError(f"data layout {self.name!r}: '{key}' names unknown task {task!r}; "
                                 f"valid tasks: {', '.join(TASKS)}")  # fmt: skip
            if not isinstance(names, Mapping) or not names:
                raise ValueError(f"data layout {self.name!r}: '{key}.{task}' must map split names to names")
            out[str(task)] = {str(k): str(v) for k, v in names.items()}
        return out

    @classmethod
    def preset(cls, name: str, root: str | Path, **overrides: Any) -> DataLayout:
        """The layout ``conf/data/layout/{name}.yaml`` under ``root``, with ``overrides`` (field -> value)."""
        import yaml

        path = layout_dir() / f"{name}.yaml"
        if not path.is_file():
            raise ValueError(f"unknown data layout {name!r}; valid layouts: {', '.join(available_layouts())}")
        values = yaml.safe_load(path.read_text()) or {}
        return cls.from_mapping(root, {**values, **overrides}, source=str(path))

    @classmethod
    def from_mapping(cls, root: str | Path, values: Mapping[str, Any], source: str = "data.layout") -> DataLayout:
        """A layout from config keys (``data.layout``); an unknown key is an error naming the valid ones."""
        valid = [f.name for f in fields(cls) if f.name != "root"]
        unknown = [k for k in values if k not in valid]
        if unknown:
            raise ValueError(f"{source}: unknown layout key {unknown[0]!r}; valid keys: {', '.join(valid)}")
        return cls(Path(root), **{str(k): v for k, v in values.items()})

    def config(self) -> dict[str, Any]:
        """The layout as config keys (what ``from_mapping`` reads back), for manifests and messages."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "root"}

    @property
    def connectivity(self) -> Path:
        return self.root / self.connectivity_dir

    def task_splits(self, task: str) -> dict[str, str]:
        """samenav split -> split name in the file, for every split ``task`` has in this layout."""
        get_task(task)
        names = dict(self.splits.get(task) or {s: s for s in SPLITS})
        return {**names, **{s: self.file_split(task, s) for s in self.files.get(task, {})}}

    def split_names(self) -> set[str]:
        """Every split name this layout knows (samenav's four and the release's own)."""
        names = set(SPLITS)
        for mapping in self.splits.values():
            names.update(mapping)
            names.update(mapping.values())
        return names

    def file_split(self, task: str, split: str) -> str:
        """The split name in ``task``'s file name (a name not mapped is used as it is)."""
        return (self.splits.get(task) or {}).get(split, split)

    def annotation_pattern(self, task: str) -> str:
        """The annotation path pattern of ``task`` under ``root``: the layout's key (``TaskSpec.annotations``), or
        the spec's own ``path`` for a task no layout names."""
        spec = get_task(task)
        if spec.annotations in PATH_KEYS:
            return str(getattr(self, spec.annotations))
        if spec.path is None:
            raise ValueError(f"task {task!r}: layout {self.name!r} has no key {spec.annotations!r} and its spec no "
                             "'path' pattern; give the spec path='<folder>/{split}.json'")  # fmt: skip
        return spec.path

    def annotations(self, task: str, split: str) -> Path:
        """The annotation file (or folder, for ObjectNav) of ``task`` and ``split``."""
        named = self.files.get(task, {}).get(split)
        if named is not None:
            return self.root / named
        return self.root / self.annotation_pattern(task).format(split=self.file_split(task, split))

    def object_features(self, task: str) -> Path | None:
        """Object feature HDF5 of a grounding task (``TaskSpec.object_features``), None for tasks without objects."""
        key = get_task(task).object_features
        return None if key is None else self.path(key)

    def path(self, name: str) -> Path:
        if name not in PATH_KEYS:
            raise ValueError(f"no layout path {name!r}; valid: {', '.join(PATH_KEYS)}")
        return self.root / getattr(self, name)


# Fields that name one file or folder each (relative to ``root``); ``{split}`` is filled in by ``annotations``.
PATH_KEYS: tuple[str, ...] = tuple(f.name for f in fields(DataLayout) if f.type == "str" and f.name != "name")


def resolve_layout(root: str | Path, layout: DataLayout | str | Mapping[str, Any] | None = None) -> DataLayout:
    """A ``DataLayout`` for ``root`` from a preset name, a config mapping (``data.layout``) or a layout."""
    if isinstance(layout, DataLayout):
        return DataLayout.from_mapping(root, layout.config()) if Path(root) != layout.root else layout
    if layout is None:
        return DataLayout(Path(root))
    if isinstance(layout, str):
        return DataLayout.preset(layout, root)
    return DataLayout.from_mapping(root, dict(layout))
