"""``generate``: houses -> connectivity, features and every task's annotation files under one data root.

Houses are built one at a time (memory stays bounded by one house plus the annotation records) in a fixed order:
training houses (which also hold val_seen), the held-out val_unseen and test houses, then the optional ScaleVLN
houses (training-only houses with nothing but the augmentation's instructions, like ScaleVLN's HM3D scans; without
them the augmentation is spread over the training houses). Every random stream is
seeded from ``(seed, house index, ...)``, and the writers are byte-deterministic, so a seed fixes every byte.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import shutil
import tempfile
import time
from collections import defaultdict
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from samenav.data.layout import DataLayout, resolve_layout
from samenav.tasks import WORLD_TASKS, TaskSpec, get_task, resolve
from samenav.world.camera import Camera, VisualVocabulary
from samenav.world.config import HOUSE_SPLITS, WorldConfig, load_preset, to_config
from samenav.world.episodes import cvdn, objnav, r2r, reverie, rxr, soon
from samenav.world.episodes.common import Encoder, HouseContext, quota
from samenav.world.graph import HouseGraph
from samenav.world.house import House, build_house
from samenav.world.objects import place_objects
from samenav.world.writers.annotations import vlnce_vocab, write_json, write_task_file
from samenav.world.writers.connectivity import write_connectivity, write_scans
from samenav.world.writers.features import ObjectFeatureWriter, ViewFeatureWriter

log = logging.getLogger(__name__)

# Episode splits held by each house split: val_seen uses new paths in the training houses.
EPISODE_SPLITS: Mapping[str, tuple[str, ...]] = {"train": ("train", "val_seen"), "val_unseen": ("val_unseen",),
                                                 "test": ("test",), "scalevln": ("train",)}  # fmt: skip
MANIFEST = "world.json"


def make_house(cfg: WorldConfig, seed: int, index: int, split: str) -> House:
    rng = np.random.default_rng([seed, index, 0])
    weights = np.asarray(cfg.house.floor_weights, dtype=float)
    floors = 1 + int(rng.choice(len(weights), p=weights / weights.sum()))
    house = build_house(rng, cfg.house, index=index, split=split, floors=floors)
    place_objects(rng, house, cfg.objects)
    return house


@dataclass
class EpisodeRequest:
    """What a task's world generator (``TaskSpec.world``) gets for one house and split; it returns the records (for
    ``file_format="scenes"``: the house's scene file, [] for none)."""

    ctx: HouseContext
    cfg: WorldConfig
    split: str
    count: int  # this house's share of the preset's episodes.<task>.<split>
    next_id: int  # the task's next global record id
    house: Mapping[str, list[Any]]  # records of this house and split generated so far, by task
    state: dict[str, Any]  # the task's own counters across houses (CVDN: games)


def r2r_generator(req: EpisodeRequest) -> list[Any]:
    per = req.cfg.instructions_per_path.get("r2r", 3)
    return r2r.r2r_records(req.ctx, req.count, req.split, req.next_id, per)


def r2r_ce_generator(req: EpisodeRequest) -> list[Any]:
    """R2R paths of the same house and split, re-used in VLN-CE's continuous format."""
    return r2r.r2r_ce_episodes(req.ctx, list(req.house.get("r2r", []))[: req.count], req.next_id)


def reverie_generator(req: EpisodeRequest) -> list[Any]:
    per = req.cfg.instructions_per_path.get("reverie", 3)
    return reverie.reverie_records(req.ctx, req.count, req.split, req.next_id, per)


def soon_generator(req: EpisodeRequest) -> list[Any]:
    per = req.cfg.instructions_per_path.get("soon", 3)
    return soon.soon_records(req.ctx, req.count, req.split, req.next_id, per, req.cfg.camera.soon_max_objects)


def rxr_generator(req: EpisodeRequest) -> list[Any]:
    return rxr.rxr_records(req.ctx, req.count, req.split, req.next_id, req.cfg.rxr_hindi_fraction)


def cvdn_generator(req: EpisodeRequest) -> list[Any]:
    games = req.state.setdefault("games", 0)
    recs = cvdn.cvdn_records(req.ctx, req.count, req.split, req.next_id, games)
    req.state["games"] = games + len({r["game_idx"] for r in recs})
    return recs


def objnav_generator(req: EpisodeRequest) -> list[Any]:
    return objnav.objnav_scene(req.ctx, req.count, req.split, 0)


def scalevln_generator(req: EpisodeRequest) -> list[Any]:
    return r2r.scalevln_records(req.ctx, req.count, req.next_id)


class _Annotations:
    """Records per (task, split) with global id counters, written at the end."""

    def __init__(self) -> None:
        self.records: dict[tuple[str, str], list[Any]] = defaultdict(list)
        self.scenes: dict[str, dict[str, dict[str, list[Any]]]] = defaultdict(lambda: defaultdict(dict))
        self.next_id: dict[str, int] = defaultdict(int)
        self.state: dict[str, dict[str, Any]] = defaultdict(dict)

    def add(self, task: str, split: str, recs: list[Any]) -> list[Any]:
        self.records[(task, split)].extend(recs)
        self.next_id[task] += len(recs)
        return recs


def _generated_here(spec: TaskSpec, house_split: str, split: str, cfg: WorldConfig) -> bool:
    """Augmentation tasks (no validation splits) live in the augmentation houses, or without them in the training
    houses' train split; every other task in every ordinary house."""
    if house_split == "scalevln":
        return not spec.val_splits
    if spec.val_splits:
        return True
    return split == "train" and not cfg.houses.get("scalevln", 0)


def _house_episodes(ctx: HouseContext, cfg: WorldConfig, ann: _Annotations, share: dict[str, tuple[int, int]]) -> None:
    """All tasks' records of one house. ``share[split] = (house position in its split, houses in the split)``.

    Generators run in the order of their random streams (``TaskSpec.world_code``): R2R-family tasks share the
    house's used (start, goal) pairs, so the order is part of what fixes the world's bytes."""
    specs = sorted((get_task(t) for t in WORLD_TASKS), key=lambda spec: spec.world_code or 0)
    for split in EPISODE_SPLITS[ctx.house.split]:
        i, n = share[split]
        house: dict[str, list[Any]] = {}
        for spec in specs:
            if not _generated_here(spec, ctx.house.split, split, cfg):
                continue
            assert spec.world is not None
            req = EpisodeRequest(ctx, cfg, split, quota(cfg.count(spec.name, split), n, i), ann.next_id[spec.name],
                                 house, ann.state[spec.name])  # fmt: skip
            recs = house[spec.name] = list(resolve(spec.world)(req))
            if spec.file_format in ("scenes", "objectnav"):  # a file per scene
                if recs:
                    ann.scenes[spec.name][split][ctx.house.scan] = recs
            else:
                ann.add(spec.name, split, recs)


def _write_annotations(layout: DataLayout, ann: _Annotations, encoder: Encoder) -> dict[str, dict[str, int]]:
    counts: dict[str, dict[str, int]] = defaultdict(dict)
    ce_vocab = vlnce_vocab(ep["instruction"]["instruction_text"] for (t, _), eps in sorted(ann.records.items())
                           if get_task(t).file_format == "vlnce" for ep in eps)  # fmt: skip
    for (task, split), recs in sorted(ann.records.items()):
        if not recs or split not in layout.task_splits(task):
            continue  # a split the layout's release does not have (SAME ships no RxR test) is not written
        path = layout.annotations(task, split)
        counts[task][split] = write_task_file(path, get_task(task).file_format, recs,
                                              encode=lambda t: encoder.encode(t, 512), ce_vocab=ce_vocab)  # fmt: skip
    for task, per_split in sorted(ann.scenes.items()):
        for split, scenes in sorted(per_split.items()):
            if split not in layout.task_splits(task):
                continue
            folder = layout.annotations(task, split)
            if get_task(task).file_format == "objectnav":  # Habitat's split file and content/{scan}.json.gz
                from samenav.world.episodes.objnav_ce import write_objnav_ce

                counts[task][split] = write_objnav_ce(folder, {scan: scene[0] for scan, scene in scenes.items()})
                continue
            for scan, scene in scenes.items():
                write_json(folder / f"{scan}.json", scene)
            counts[task][split] = sum(len(s) - 1 for s in scenes.values())  # element 0: the scene's goal table
    return {t: dict(sorted(s.items())) for t, s in sorted(counts.items())}


def write_world(cfg: WorldConfig, out: Path, seed: int = 0,
                layout: DataLayout | str | Mapping[str, Any] | None = None) -> Path:  # fmt: skip
    """Generate the world described by ``cfg`` into ``out``; returns the data root.

    ``out`` must be new, empty or a previously generated world (which is replaced as a whole, so no stale scene or
    connectivity file survives). The world is written to a sibling temporary folder and renamed into place only
    when complete: a failed or interrupted run leaves ``out`` as it was.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"{out} is a file, not a folder for the world")
    if out.is_dir() and any(out.iterdir()) and not (out / MANIFEST).is_file():
        raise FileExistsError(
            f"{out} is not empty and holds no generated world ({MANIFEST}); give a new or empty folder"
        )
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        _write(cfg, tmp, seed, layout)
        if out.is_dir():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old.", dir=out.parent))
            os.rename(out, old / "world")
            os.rename(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, out)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return out


def _write(cfg: WorldConfig, out: Path, seed: int, layout: DataLayout | str | Mapping[str, Any] | None) -> None:
    start = time.perf_counter()
    layout = resolve_layout(out, layout)
    vocab = VisualVocabulary(cfg.camera.feature_dim, cfg.camera.vocab_seed)
    encoder = Encoder()
    ann = _Annotations()
    bboxes: dict[str, dict] = {}
    scans: list[str] = []
    houses_by_split: dict[str, list[str]] = {}
    index = 0
    total = sum(cfg.houses.get(split, 0) for split in HOUSE_SPLITS)  # for the `house i/N` progress lines
    with (
        ViewFeatureWriter(layout.path("view_features"), cfg.camera.compression) as views,
        ObjectFeatureWriter(layout.object_features("reverie"), "reverie", cfg.camera.reverie_max_objects) as rv_objs,
        ObjectFeatureWriter(layout.object_features("soon"), "soon", cfg.camera.soon_max_objects) as soon_objs,
    ):
        for split in HOUSE_SPLITS:
            n = cfg.houses.get(split, 0)
            if not n:  # only the optional ScaleVLN split can be empty
                continue
            houses_by_split[split] = []
            for i in range(n):
                house = make_house(cfg, seed, index, split)
                index += 1
                camera = Camera(house, vocab, cfg.camera, np.random.default_rng([seed, house.index, 1]))
                ctx = HouseContext(house, HouseGraph(house), camera, encoder, seed, cfg.max_tokens)
                write_connectivity(layout.connectivity, house)
                views.write_house(camera)
                if split != "scalevln":  # no REVERIE / SOON episode is set in a ScaleVLN house
                    rv_objs.write_house(camera)
                    soon_objs.write_house(camera)
                    for v, vp in enumerate(house.vp_ids):
                        bboxes[f"{house.scan}_{vp}"] = camera.bbox_entries(v)
                _house_episodes(ctx, cfg, ann, {s: (i, n) for s in EPISODE_SPLITS[split]})
                scans.append(house.scan)
                houses_by_split[split].append(house.scan)
                log.info("house %d/%d (%s): %s, %d viewpoints, %d objects, %.0f s", index, total, split, house.scan,
                         house.num_viewpoints, len(house.objects), time.perf_counter() - start)  # fmt: skip
    write_scans(layout.connectivity, scans)
    write_json(layout.path("reverie_bboxes"), bboxes)
    counts = _write_annotations(layout, ann, encoder)
    manifest = {
        "preset": cfg.name,
        "seed": seed,
        "houses": houses_by_split,
        "episodes": counts,
        "config": dataclasses.asdict(cfg),
        "layout": layout.config(),
    }
    write_json(out / MANIFEST, manifest)
    log.info("world %s (seed %d) generated in %.1f s", cfg.name, seed, time.perf_counter() - start)


def generate(preset: str | WorldConfig | Mapping[str, Any], out: str | Path, seed: int = 0,
             overrides: Mapping[str, Any] | None = None,
             layout: DataLayout | str | Mapping[str, Any] | None = None) -> Path:  # fmt: skip
    """Write the procedural world ``preset`` (``conf/world/{preset}.yaml``) under ``out``; returns the data root.

    ``overrides`` are dotted preset keys (``{"houses.train": 8, "camera.feature_dim": 768}``); unknown presets or
    keys raise with the list of valid ones. Same preset, overrides and seed -> byte-identical files. ``layout``
    (a preset name of ``conf/data/layout``, a mapping of layout keys or a ``DataLayout``) names the files written;
    default: samenav's own layout.
    """
    if isinstance(preset, str):
        cfg = load_preset(preset, overrides)
    else:
        if overrides:
            raise ValueError("overrides apply to a preset name; pass them inside the config mapping instead")
        cfg = to_config(preset)
    return write_world(cfg, Path(out), int(seed), layout)


def read_manifest(root: Path) -> dict[str, Any]:
    path = Path(root) / MANIFEST
    if not path.is_file():
        raise FileNotFoundError(f"{path}: not a generated world (no {MANIFEST})")
    return json.loads(path.read_text())


def stale_keys(root: Path, preset: str, seed: int) -> list[str]:
    """Dotted config keys (and ``seed``) where the world at ``root`` differs from what ``preset`` / ``seed`` make now,
    e.g. after the preset file changed; [] when it is up to date."""
    manifest = read_manifest(root)
    now = json.loads(json.dumps(dataclasses.asdict(load_preset(preset))))
    out = ["seed"] if int(manifest.get("seed", -1)) != int(seed) else []

    def walk(a: Any, b: Any, prefix: str) -> None:
        if isinstance(a, dict) and isinstance(b, dict):
            for k in sorted(set(a) | set(b)):
                walk(a.get(k), b.get(k), f"{prefix}{k}.")
        elif a != b:
            out.append(prefix[:-1])

    walk(manifest.get("config", {}), now, "")
    return out


def rebuild_house(root: Path, scan: str) -> House:
    """The ``House`` behind ``scan`` of a generated world (its geometry is not in the data files), from the manifest."""
    manifest = read_manifest(root)
    order = [(split, s) for split in HOUSE_SPLITS for s in manifest["houses"].get(split, [])]
    for index, (split, s) in enumerate(order):
        if s == scan:
            return make_house(to_config(manifest["config"]), int(manifest["seed"]), index, split)
    raise KeyError(f"scan {scan!r} is not a house of the world at {root}; its scans: {', '.join(s for _, s in order)}")
