"""Top-down picture of a house with an episode's path: rooms, walls, doors, viewpoints, edges, objects.

    python -m samenav.world.plot DIR scan=SCAN [instr_id=ID] [task=r2r] [split=...] [out=house.png]

For a generated world the house geometry is rebuilt from ``world.json`` (rooms and objects are not in the data
files); for real data only the navigation graph is drawn. One panel per floor; the path is drawn in red from the
start (circle) to its end (star), goal viewpoints are ringed in green.
"""

from __future__ import annotations

import itertools
import sys
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Rectangle

from samenav.data.episode import SPLITS, TASKS, Episode
from samenav.data.layout import DataLayout
from samenav.data.readers import read_episodes
from samenav.sim.graph import Connectivity, NavGraph
from samenav.world import catalog
from samenav.world.build import MANIFEST, rebuild_house
from samenav.world.house import House

OPTIONS = ("scan", "instr_id", "task", "split", "out")
USAGE = "usage: python -m samenav.world.plot DIR scan=SCAN [instr_id=ID] [task=T] [split=S] [out=PNG]"


def find_episode(layout: DataLayout, graphs: Connectivity, instr_id: str, task: str | None = None,
                 split: str | None = None) -> Episode:  # fmt: skip
    if task is not None and task not in TASKS:
        raise ValueError(f"unknown task {task!r}; valid tasks: {', '.join(TASKS)}")
    tasks = [task] if task else list(TASKS)
    splits = [split] if split else list(SPLITS)
    for t in tasks:
        for s in splits:
            if not layout.annotations(t, s).exists():
                continue
            for e in read_episodes(t, s, layout, graphs=graphs):
                if e.instr_id == instr_id:
                    return e
    raise KeyError(f"no episode with instr_id {instr_id!r} in tasks {', '.join(tasks)} / splits {', '.join(splits)}")


def _floors(graph: NavGraph, house: House | None) -> np.ndarray:
    if house is not None:
        return np.asarray(house.vp_floor)
    z = graph.positions[:, 2] - graph.heights
    return np.round(z / 3.0).astype(int)  # MP3D storeys are ~3 m apart


def draw(graph: NavGraph, house: House | None, episode: Episode | None, out: Path) -> Path:
    floors = _floors(graph, house)
    levels = sorted(set(floors.tolist()))
    fig, axes = plt.subplots(1, len(levels), figsize=(7 * len(levels), 6), squeeze=False)
    pos = graph.positions
    cmap = plt.get_cmap("tab20")
    for ax, level in zip(axes[0], levels):
        if house is not None:
            for room in house.rooms:
                if room.floor != level:
                    continue
                colour = cmap(catalog.ROOM_TYPES.index(room.rtype) % 20)
                ax.add_patch(Rectangle((room.x0, room.y0), room.x1 - room.x0, room.y1 - room.y0, alpha=0.25,
                                       facecolor=colour, edgecolor="none"))  # fmt: skip
                ax.text(*room.center, room.name, ha="center", va="center", fontsize=8, alpha=0.8)
            for x0, y0, x1, y1 in house.walls[level]:
                ax.plot([x0, x1], [y0, y1], color="k", lw=1.5)
            for o in house.objects:
                if o.floor == level:
                    ax.scatter(o.position[0], o.position[1], marker="s", s=14, color="tab:brown")
                    ax.text(o.position[0], o.position[1] + 0.15, f"{o.colour} {o.name}", fontsize=5, ha="center")
        on = np.flatnonzero(floors == level)
        for i in on:
            for j in graph.neighbors(int(i)):
                if j > i:
                    ax.plot(pos[[i, j], 0], pos[[i, j], 1], color="tab:blue", lw=0.6, alpha=0.6)
        ax.scatter(pos[on, 0], pos[on, 1], s=10, color="tab:blue", zorder=3)
        if episode is not None:
            idx = [graph.index[v] for v in (episode.path or (episode.start_vp,))]
            for a, b in itertools.pairwise(idx):
                if level in (floors[a], floors[b]):
                    ax.plot(pos[[a, b], 0], pos[[a, b], 1], color="red", lw=2.2, zorder=4)
            s = idx[0]
            if floors[s] == level:
                ax.scatter(*pos[s, :2], s=90, color="red", zorder=5)
                h = episode.heading
                ax.arrow(pos[s, 0], pos[s, 1], 0.8 * np.sin(h), 0.8 * np.cos(h), color="red", width=0.05, zorder=5)
            if floors[idx[-1]] == level:
                ax.scatter(*pos[idx[-1], :2], s=160, marker="*", color="red", zorder=5)
            goals = [graph.index[v] for v in episode.goal_vps if v in graph.index and floors[graph.index[v]] == level]
            ax.scatter(pos[goals, 0], pos[goals, 1], s=80, facecolors="none", edgecolors="green", lw=1.5, zorder=5)
        ax.set_aspect("equal")
        ax.set_title(f"{graph.scan} floor {level}")
    if episode is not None:
        text = episode.instruction if len(episode.instruction) < 400 else episode.instruction[:397] + "..."
        fig.suptitle(f"{episode.task} {episode.instr_id}: {text}", fontsize=8, wrap=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130, bbox_inches="tight")
    plt.close(fig)
    return out


def parse(argv: Sequence[str]) -> tuple[Path, dict[str, str]]:
    if not argv or "=" in argv[0]:
        raise ValueError(USAGE)
    opts = {}
    for arg in argv[1:]:
        key, sep, value = arg.partition("=")
        if not sep or key not in OPTIONS:
            raise ValueError(f"unknown option {arg!r}; valid options: {', '.join(OPTIONS)} (as key=value)")
        opts[key] = value
    return Path(argv[0]), opts


def plot(root: Path, scan: str | None = None, instr_id: str | None = None, task: str | None = None,
         split: str | None = None, out: Path = Path("house.png")) -> Path:  # fmt: skip
    layout = DataLayout(root)
    graphs = Connectivity.load(layout.connectivity)
    episode = find_episode(layout, graphs, instr_id, task, split) if instr_id else None
    scan = scan or (episode.scan if episode else None)
    if scan is None:
        raise ValueError("give scan=... or instr_id=...")
    if scan not in graphs:
        raise KeyError(f"scan {scan!r} has no connectivity in {layout.connectivity}")
    if episode is not None and episode.scan != scan:
        raise ValueError(f"episode {instr_id} is in scan {episode.scan}, not {scan}")
    house = rebuild_house(root, scan) if (Path(root) / MANIFEST).is_file() else None
    return draw(graphs[scan], house, episode, Path(out))


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in args):
        print(f"{USAGE}\n\n{__doc__.strip()}")
        return 0
    try:
        root, opts = parse(args)
        out = plot(root, opts.get("scan"), opts.get("instr_id"), opts.get("task"), opts.get("split"),
                   Path(opts.get("out", "house.png")))  # fmt: skip
    except (ValueError, KeyError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
