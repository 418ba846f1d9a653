"""World configuration: a typed schema whose values live in the Hydra group ``conf/world/{preset}.yaml``.

The YAML files are the single source of the presets (the training config selects the same group for its
embedded world); this module only gives them a schema, so a typo in an override is an error that lists the
valid keys instead of a silently ignored setting.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from samenav import CONF_DIR
from samenav.tasks import SPLITS, WORLD_TASKS

# val_seen reuses the train houses; "scalevln" (optional) holds extra training-only houses that carry nothing but the
# ScaleVLN-style augmentation, as ScaleVLN's HM3D houses do
HOUSE_SPLITS: tuple[str, ...] = ("train", "val_unseen", "test", "scalevln")
REQUIRED_HOUSE_SPLITS: tuple[str, ...] = ("train", "val_unseen", "test")
# WORLD_TASKS: the tasks whose spec names a world generator (samenav.tasks); episodes.<task> counts their episodes


@dataclass
class HouseConfig:
    """Floor plans and the viewpoint grid."""

    floor_weights: list[float] = field(default_factory=lambda: [0.6, 0.3, 0.1])  # P(1, 2, 3 floors)
    width: list[float] = field(default_factory=lambda: [14.0, 20.0])  # floor extent along the hallway (m)
    depth: list[float] = field(default_factory=lambda: [9.0, 12.0])  # floor extent across it (m)
    hallway_width: float = 2.0
    room_width: list[float] = field(default_factory=lambda: [3.0, 6.0])
    spacing: float = 2.1  # viewpoint grid step (MP3D: ~2.25 m between neighbours)
    jitter: float = 0.25
    diagonal_prob: float = 0.3  # chance a diagonal grid pair is also an edge (branching)
    extra_door_prob: float = 0.35  # chance two neighbouring rooms also share a door (loops)
    floor_height: float = 3.0
    camera_height: list[float] = field(default_factory=lambda: [1.45, 1.6])


@dataclass
class ObjectConfig:
    density: float = 0.3  # objects per square metre of room floor
    min_per_room: int = 2
    max_per_room: int = 9


@dataclass
class CameraConfig:
    """The fixed seeded "image encoder"."""

    feature_dim: int = 512
    vocab_seed: int = 20240611  # the visual vocabulary is the same for every world seed, like a frozen CLIP
    house_style: float = 0.25
    room_style: float = 0.12
    noise: float = 0.06
    sigma_deg: float = 20.0
    max_view_dist: float = 10.0
    reverie_max_objects: int = 20
    soon_max_objects: int = 100
    compression: str | None = None  # None or "gzip" for the view-feature HDF5


@dataclass
class WorldConfig:
    """One preset: house counts per split, house and camera settings, episodes per task and split."""

    name: str = "tiny"
    houses: dict[str, int] = field(default_factory=lambda: {"train": 4, "val_unseen": 1, "test": 1})
    house: HouseConfig = field(default_factory=HouseConfig)
    objects: ObjectConfig = field(default_factory=ObjectConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    # paths per task and split (R2R / REVERIE / SOON paths carry several instructions each)
    episodes: dict[str, dict[str, int]] = field(default_factory=dict)
    instructions_per_path: dict[str, int] = field(
        default_factory=lambda: {"r2r": 3, "reverie": 3, "soon": 3, "rxr_en": 1, "scalevln": 1}
    )
    rxr_hindi_fraction: float = 0.1  # hi-IN guide records the RxR-EN reader must filter out
    max_tokens: int = 512

    def __post_init__(self) -> None:
        for split in self.houses:
            if split not in HOUSE_SPLITS:
                raise ValueError(f"houses.{split}: unknown house split; valid: {', '.join(HOUSE_SPLITS)}")
        for split in REQUIRED_HOUSE_SPLITS:
            if self.houses.get(split, 0) < 1:
                raise ValueError(f"houses.{split} must be at least 1 (every split needs its own houses)")
        if self.houses.get("scalevln", 0) < 0:
            raise ValueError("houses.scalevln must be 0 or more")
        for task, per_split in self.episodes.items():
            if task not in WORLD_TASKS:
                raise ValueError(f"episodes.{task}: unknown task; valid: {', '.join(WORLD_TASKS)}")
            for split in per_split:
                if split not in SPLITS:
                    raise ValueError(f"episodes.{task}.{split}: unknown split; valid: {', '.join(SPLITS)}")

    @property
    def num_houses(self) -> int:
        return sum(self.houses.values())

    def count(self, task: str, split: str) -> int:
        return int(self.episodes.get(task, {}).get(split, 0))


def conf_dir() -> Path:
    """The package's Hydra config folder, checked to hold the world presets (a broken install says so)."""
    if not (CONF_DIR / "world").is_dir():
        raise FileNotFoundError(f"world presets not found: expected the Hydra config folder {CONF_DIR}/world/ "
                                "inside the installed package (reinstall samenav)")
    return CONF_DIR


def available_presets() -> list[str]:
    return sorted(p.stem for p in (conf_dir() / "world").glob("*.yaml"))


def field_names(schema: type = WorldConfig, prefix: str = "") -> list[str]:
    """Dotted names of every settable field (``house.spacing``, ``camera.feature_dim``, ...)."""
    names = []
    for f in dataclasses.fields(schema):
        sub = f.type if isinstance(f.type, type) else _NESTED.get(f.name)
        if sub is not None and dataclasses.is_dataclass(sub):
            names.extend(field_names(sub, f"{prefix}{f.name}."))
        else:
            names.append(prefix + f.name)
    return names


_NESTED: dict[str, type] = {"house": HouseConfig, "objects": ObjectConfig, "camera": CameraConfig}


def validate_key(key: str) -> None:
    """Raise with the list of valid keys unless ``key`` (dotted, under ``world``) names a field."""
    valid = field_names()
    head = key.split(".")
    # dict-valued fields take free sub-keys (validated by WorldConfig itself)
    if (
        key in valid
        or head[0] in ("houses", "episodes", "instructions_per_path")
        or any(v.startswith(key + ".") for v in valid)
    ):
        return
    raise ValueError(f"unknown world option {key!r}; valid options: {', '.join(valid)}")


def to_config(cfg: Mapping[str, Any] | DictConfig | WorldConfig) -> WorldConfig:
    """A validated ``WorldConfig`` from a mapping (e.g. Hydra's ``cfg.world``)."""
    if isinstance(cfg, WorldConfig):
        return cfg
    plain = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    _check_keys(plain, WorldConfig, "")
    merged = OmegaConf.merge(OmegaConf.structured(WorldConfig), plain)
    return OmegaConf.to_object(merged)  # type: ignore[return-value]


def _check_keys(values: Mapping[str, Any], schema: type, prefix: str) -> None:
    fields = {f.name: f for f in dataclasses.fields(schema)}
    for key, value in values.items():
        if key not in fields:
            raise ValueError(f"unknown world option {prefix + key!r}; valid options at this level: {', '.join(fields)}")
        sub = _NESTED.get(key) if not prefix else None
        if sub is not None and isinstance(value, Mapping):
            _check_keys(value, sub, f"{key}.")


def load_preset(name: str, overrides: Mapping[str, Any] | None = None) -> WorldConfig:
    """The preset ``conf/world/{name}.yaml`` with dotted ``overrides`` applied (``{"house.spacing": 2.3}``)."""
    presets = available_presets()
    if name not in presets:
        raise ValueError(f"unknown world preset {name!r}; valid presets: {', '.join(presets)}")
    cfg = OmegaConf.load(conf_dir() / "world" / f"{name}.yaml")
    for key, value in (overrides or {}).items():
        validate_key(key)
        OmegaConf.update(cfg, key, value, merge=True)
    return to_config(cfg)
