"""The procedural world as a data source for the layers below it: generated on first use, houses rebuilt on demand.

The datamodule (``samenav.data``) and the continuous environment (``samenav.sim.continuous``) sit below the world,
so they cannot import it; what they need from it is handed to them. ``ProceduralWorld`` is that hand-over: the
commands (training, evaluation, pretraining, the waypoint trainer) pass one to ``NavDataModule(world=...)``, which
then generates a missing embedded world (``ensure``) and scores the continuous tasks in the world's rebuilt houses
(``continuous``). ``samenav.score`` and the tests use :func:`continuous_world` directly.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from samenav.data.layout import DataLayout, resolve_layout

if TYPE_CHECKING:
    from samenav.sim.continuous.world import ContinuousWorld

log = logging.getLogger(__name__)

__all__ = ["ProceduralWorld", "continuous_available", "continuous_world", "ensure_world"]


def ensure_world(root: Path, preset: str, seed: int, layout: DataLayout | None = None) -> Path:
    """Generate the procedural world into ``root`` unless it is already there.

    Generation goes to a sibling temporary folder that is renamed into place, so concurrent launches (several
    ranks, a sweep) never see or produce a half-written world; the loser of a race discards its copy. A world
    generated from an older version of the preset is an error, never silently reused (nor silently replaced: runs
    may point at it). ``layout`` names the files the world is written as (default: samenav's own); a world written
    in another layout is an error too.
    """
    layout = resolve_layout(root, layout)
    from samenav.world.build import MANIFEST

    if (root / MANIFEST).is_file() or (root / layout.connectivity_dir).is_dir():
        from samenav.errors import DataNotFoundError
        from samenav.world.build import read_manifest, stale_keys

        if not (root / MANIFEST).is_file():
            return root  # a data folder the user put there: the data check names what it lacks
        if keys := stale_keys(root, preset, seed):
            raise DataNotFoundError(
                f"{root / MANIFEST}: this world was generated from a different '{preset}' preset or seed (differs "
                f"in {', '.join(keys[:8])}); move it away to regenerate it, or set data.world_dir=<new folder>"
            )
        written = read_manifest(root).get("layout") or DataLayout(root).config()  # worlds from before layouts
        wanted = json.loads(json.dumps(layout.config()))
        if (diff := sorted(k for k in set(written) | set(wanted) if written.get(k) != wanted.get(k))):
            raise DataNotFoundError(
                f"{root / MANIFEST}: this world was written in layout '{written.get('name')}' (differs from "
                f"data.layout '{layout.name}' in {', '.join(diff)}); set data.world_dir=<new folder> to generate "
                "one in this layout"
            )
        return root
    from samenav.world import generate

    root.parent.mkdir(parents=True, exist_ok=True)
    log.info("generating the %s world (seed %d) into %s", preset, seed, root)
    tmp = Path(tempfile.mkdtemp(prefix=f".{root.name}.", dir=root.parent))
    try:
        out = Path(generate(preset, tmp, seed=seed, layout=layout.config()))
        if out.resolve() != tmp.resolve():
            raise RuntimeError(f"samenav.world.generate wrote to {out}, expected {tmp}")
        try:
            os.rename(tmp, root)
        except OSError:
            if not (root / layout.connectivity_dir).is_dir():
                raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return root


def continuous_available(root: str | Path, files: Iterable[str | Path] | None = None) -> bool:
    """Whether ``root`` is a generated world (its house geometry can be rebuilt), i.e. a continuous task can be
    evaluated; with ``files`` (a task's annotation files), also whether the world holds any of them: a world
    generated before ObjectNav-CE existed has none of its files (regenerate it to get them)."""
    from samenav.world.build import MANIFEST

    if not (Path(root) / MANIFEST).is_file():
        return False
    return files is None or any(Path(f).exists() for f in files)


class _Houses:
    """``scan -> House`` of one generated world (picklable, unlike a closure: datamodules go to spawned ranks)."""

    def __init__(self, root: Path) -> None:
        self.root = root

    def __call__(self, scan: str) -> Any:
        from samenav.world.build import rebuild_house

        return rebuild_house(self.root, scan)


def continuous_world(root: str | Path, graphs: Mapping[str, Any] | None = None, **kwargs: Any) -> ContinuousWorld:
    """The ``ContinuousWorld`` of a generated world: its houses rebuilt from ``world.json`` (``kwargs``: the
    agent radius and grid cell of ``ContinuousWorld``)."""
    from samenav.sim.continuous.world import ContinuousWorld
    from samenav.world.build import MANIFEST

    root = Path(root)
    if not continuous_available(root):
        raise FileNotFoundError(
            f"{root / MANIFEST}: not found; the continuous environment needs a generated world (its house "
            "geometry is rebuilt from the manifest), real MP3D scans would need Habitat"
        )
    return ContinuousWorld(root, graphs, houses=_Houses(root), **kwargs)


class ProceduralWorld:
    """The world as ``NavDataModule``'s data source (``samenav.data.datamodule.WorldSource``)."""

    def ensure(self, root: Path, preset: str, seed: int, layout: DataLayout) -> Path:
        return ensure_world(root, preset, seed, layout)

    def continuous_available(self, root: Path, files: Iterable[Path]) -> bool:
        return continuous_available(root, files)

    def continuous(self, root: Path, graphs: Mapping[str, Any]) -> ContinuousWorld:
        return continuous_world(root, graphs)

    def __repr__(self) -> str:
        return "ProceduralWorld()"
