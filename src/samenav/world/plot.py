"""Top-down picture of a house with an episode's path: rooms, walls, doors, viewpoints, edges, objects.

    python -m samenav.world.plot DIR scan=SCAN [instr_id=ID] [task=r2r] [split=...] [preds=FILE] [out=house.png]

For a generated world the house geometry is rebuilt from ``world.json`` (rooms and objects are not in the data
files); for real data only the navigation graph is drawn. One panel per floor; the reference path is drawn in red
from the start (circle) to its end (star), goal viewpoints are ringed in green. ``preds=FILE`` (a submission,
``submit_{task}_{split}.json``) overlays the agent's predicted path for ``instr_id`` in orange, dashed, with a cross
where the agent stopped; a submission of another task, split or world is refused before anything is drawn.
"""

from __future__ import annotations

import itertools
import json
import re
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from samenav.cli import command_args, parse_key_values
from samenav.data.episode import SPLITS, TASKS, Episode
from samenav.data.layout import DataLayout
from samenav.data.readers import read_episodes
from samenav.sim.graph import Connectivity, NavGraph
from samenav.world import catalog
from samenav.world.build import MANIFEST, rebuild_house
from samenav.world.house import House

OPTIONS = ("scan", "instr_id", "task", "split", "preds", "out")
USAGE = "usage: python -m samenav.world.plot DIR scan=SCAN [instr_id=ID] [task=T] [split=S] [preds=FILE] [out=PNG]"
SUBMISSION_NAME = re.compile(r"submit_(?P<task>[a-z0-9_]+?)_(?P<split>train|val_seen|val_unseen|test)\.json$")
PRED_COLOUR = "tab:orange"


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


def load_predictions(path: Path) -> dict[str, dict]:
    """A submission file (a JSON list of ``{"instr_id", "trajectory": [[vp, heading, elevation], ...]}``) by id."""
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"preds {path}: no such file") from None
    except ValueError as e:
        raise ValueError(f"preds {path}: not JSON ({e})") from None
    if not isinstance(data, list):
        raise ValueError(f"preds {path}: expected a list of predictions, got {type(data).__name__}")
    out: dict[str, dict] = {}
    for i, entry in enumerate(data):
        if not isinstance(entry, Mapping) or "instr_id" not in entry or not isinstance(entry.get("trajectory"), list):
            raise ValueError(f"preds {path}: entry {i} needs 'instr_id' and a 'trajectory' list")
        out[str(entry["instr_id"])] = dict(entry)
    return out


def check_prediction(path: Path, preds: Mapping[str, Mapping], episode: Episode, graph: NavGraph,
                     split: str | None = None) -> list[str]:  # fmt: skip
    """The predicted viewpoints of ``episode`` in ``preds``, after checking that the submission belongs to it.

    Raises ``ValueError`` naming the file when it is a submission of another task or split (its file name says so),
    has no prediction for the episode, or does not start at the episode's start viewpoint in its house (another
    split or world): an overlay of someone else's path would look plausible and mislead.
    """
    m = SUBMISSION_NAME.search(Path(path).name)
    if m and m["task"] != episode.task:
        raise ValueError(f"preds {path} is a submission for task {m['task']}, the episode is {episode.task}")
    if m and split is not None and m["split"] != split:
        raise ValueError(f"preds {path} is a submission for split {m['split']}, the episode is in {split}")
    entry = preds.get(episode.instr_id)
    if entry is None:
        raise ValueError(f"preds {path} has no prediction for instr_id {episode.instr_id!r} "
                         f"({len(preds)} predictions; a submission of another task, split or world?)")  # fmt: skip
    vps = [str(step[0]) for step in entry["trajectory"] if isinstance(step, Sequence) and step]
    if not vps:
        raise ValueError(f"preds {path}: instr_id {episode.instr_id!r} has an empty trajectory")
    unknown = [v for v in vps if v not in graph.index]
    if unknown:
        raise ValueError(f"preds {path}: instr_id {episode.instr_id!r} visits viewpoint {unknown[0]!r}, not in scan "
                         f"{graph.scan} (a submission for another world or split?)")  # fmt: skip
    if vps[0] != episode.start_vp:
        raise ValueError(f"preds {path}: instr_id {episode.instr_id!r} starts at {vps[0]!r}, the episode at "
                         f"{episode.start_vp!r} (a submission for another world or split?)")  # fmt: skip
    return vps


START_TOLERANCE = 0.5  # metres between a continuous submission's first position and the episode's start


def check_trace(path: Path, preds: Mapping[str, Mapping], episode: Episode) -> np.ndarray:
    """The low-level path of a continuous episode (R2R-CE: ``positions``, Habitat coordinates) as MatterSim
    (x, y, z) points, after the same checks as :func:`check_prediction`: the file's task and the episode's start."""
    from samenav.sim.coords import from_habitat

    m = SUBMISSION_NAME.search(Path(path).name)
    if m and m["task"] != episode.task:
        raise ValueError(f"preds {path} is a submission for task {m['task']}, the episode is {episode.task}")
    entry = preds.get(episode.instr_id)
    if entry is None:
        raise ValueError(f"preds {path} has no prediction for instr_id {episode.instr_id!r}")
    raw = entry.get("positions")
    try:
        trace = np.array([from_habitat(p) for p in raw], dtype=np.float64).reshape(-1, 3)
    except (TypeError, ValueError):
        raise ValueError(f"preds {path}: instr_id {episode.instr_id!r} needs 'positions', a list of [x, y, z] "
                         "numbers (Habitat coordinates)") from None  # fmt: skip
    if not len(trace) or not np.isfinite(trace).all():
        raise ValueError(f"preds {path}: instr_id {episode.instr_id!r} has no finite positions")
    start = (episode.extra or {}).get("start_position")
    off = float(np.linalg.norm(trace[0] - from_habitat(start))) if start is not None else 0.0
    if off > START_TOLERANCE:
        raise ValueError(f"preds {path}: instr_id {episode.instr_id!r} starts {off:.1f} m from the episode's start "
                         "(a submission for another world or split?)")  # fmt: skip
    return trace


def _floors(graph: NavGraph, house: House | None) -> np.ndarray:
    if house is not None:
        return np.asarray(house.vp_floor)
    z = graph.positions[:, 2] - graph.heights
    return np.round(z / 3.0).astype(int)  # MP3D storeys are ~3 m apart


def _polyline(pos: np.ndarray, floors: np.ndarray, idx: Sequence[int], level: int) -> np.ndarray:
    """(x, y) of the path's segments that touch ``level``, NaN rows between runs (one line per panel)."""
    xy: list[np.ndarray] = []
    for a, b in itertools.pairwise(idx):
        if a == b or level not in (floors[a], floors[b]):
            continue
        if xy and not np.array_equal(xy[-1], pos[a, :2]):
            xy.append(np.full(2, np.nan))
        if not xy or np.isnan(xy[-1]).any():
            xy.append(pos[a, :2])
        xy.append(pos[b, :2])
    return np.asarray(xy, dtype=np.float64).reshape(-1, 2)


def figure(graph: NavGraph, house: House | None, episode: Episode | None, predicted: Sequence[str] | None = None,
           title: str | None = None, path_floors_only: bool = False,
           trace: np.ndarray | None = None) -> Figure:  # fmt: skip
    """The top-down figure: house, graph, the episode's reference path and, with ``predicted`` viewpoints, the
    agent's path (one orange line per floor panel, labelled ``predicted``; a cross where it stopped).

    ``path_floors_only`` draws only the floors the paths and goals touch (the report: half the panels of a
    two-storey house an episode never leaves the ground floor of). ``trace``: a continuous agent's (x, y, z) floor
    positions (:func:`check_trace`), drawn the same way, each point on the floor of the viewpoint nearest to it."""
    floors = _floors(graph, house)
    levels = sorted(set(floors.tolist()))
    trace_floor = None
    if trace is not None:
        ground = graph.positions - np.stack([np.zeros_like(graph.heights), np.zeros_like(graph.heights),
                                             graph.heights], axis=1)  # fmt: skip
        trace_floor = floors[np.argmin(np.linalg.norm(trace[:, None, :] - ground[None], axis=-1), axis=1)]
    if path_floors_only and episode is not None:
        vps = [*(episode.path or (episode.start_vp,)), *episode.goal_vps, *(predicted or ())]
        touched = {int(floors[graph.index[v]]) for v in vps if v in graph.index}
        touched |= set() if trace_floor is None else set(trace_floor.tolist())
        levels = sorted(touched) or levels
    pos = graph.positions
    span = np.ptp(pos[:, :2], axis=0) + 2.0  # the house's extent (+ a margin): panels as tall as the house is deep
    height = float(np.clip(7 * span[1] / max(span[0], 1e-6), 3.0, 9.0)) + 0.8
    fig, axes = plt.subplots(1, len(levels), figsize=(7 * len(levels), height), squeeze=False, layout="constrained")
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
        if predicted:
            pidx = [graph.index[v] for v in predicted]
            xy = _polyline(pos, floors, pidx, level)
            ax.plot(xy[:, 0], xy[:, 1], color=PRED_COLOUR, lw=1.8, ls="--", zorder=6, label="predicted")
            if floors[pidx[-1]] == level:
                ax.scatter(*pos[pidx[-1], :2], s=120, marker="X", color=PRED_COLOUR, edgecolors="k", lw=0.6,
                           zorder=7, label="stopped")  # fmt: skip
            ax.legend(handles=_legend(), fontsize=7, loc="best")
        if trace is not None and trace_floor is not None:
            xy = np.where((trace_floor == level)[:, None], trace[:, :2], np.nan)  # NaN breaks the line off-floor
            ax.plot(xy[:, 0], xy[:, 1], color=PRED_COLOUR, lw=1.8, ls="--", zorder=6, label="predicted")
            if trace_floor[-1] == level:
                ax.scatter(*trace[-1, :2], s=120, marker="X", color=PRED_COLOUR, edgecolors="k", lw=0.6, zorder=7,
                           label="stopped")  # fmt: skip
            ax.legend(handles=_legend(), fontsize=7, loc="best")
        ax.set_aspect("equal")
        ax.set_title(f"{graph.scan} floor {level}")
    if title is not None:
        fig.suptitle(title, fontsize=8, wrap=True)
    elif episode is not None:
        text = episode.instruction if len(episode.instruction) < 400 else episode.instruction[:397] + "..."
        fig.suptitle(f"{episode.task} {episode.instr_id}: {text}", fontsize=8, wrap=True)
    return fig


def _legend() -> list:
    from matplotlib.lines import Line2D

    return [Line2D([], [], color="red", lw=2.2, label="reference"),
            Line2D([], [], color=PRED_COLOUR, lw=1.8, ls="--", label="predicted"),
            Line2D([], [], color=PRED_COLOUR, marker="X", ls="none", mec="k", label="stopped"),
            Line2D([], [], color="green", marker="o", mfc="none", ls="none", label="goal")]  # fmt: skip


def save(fig: Figure, out: Path, dpi: int = 130) -> Path:
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return out


def draw(graph: NavGraph, house: House | None, episode: Episode | None, out: Path,
         predicted: Sequence[str] | None = None) -> Path:  # fmt: skip
    """:func:`figure`, saved as a PNG at ``out``."""
    return save(figure(graph, house, episode, predicted), out)


def parse(argv: Sequence[str]) -> tuple[Path, dict[str, str]]:
    """``ROOT key=value ...`` (:func:`samenav.cli.parse_key_values`): the data root and the options."""
    root, opts = parse_key_values(argv, USAGE, OPTIONS)
    return Path(root), opts


def plot(root: Path, scan: str | None = None, instr_id: str | None = None, task: str | None = None,
         split: str | None = None, out: Path = Path("house.png"), preds: Path | None = None) -> Path:  # fmt: skip
    if preds is not None:
        if not instr_id:
            raise ValueError("preds=FILE needs instr_id=... (the episode whose predicted path to draw)")
        m = SUBMISSION_NAME.search(Path(preds).name)
        task = task or (m["task"] if m else None)  # a submission's name says which task and split it is for
        split = split or (m["split"] if m else None)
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
    predicted = None
    if preds is not None and episode is not None:
        predicted = check_prediction(Path(preds), load_predictions(Path(preds)), episode, graphs[scan], split)
    house = rebuild_house(root, scan) if (Path(root) / MANIFEST).is_file() else None
    return draw(graphs[scan], house, episode, Path(out), predicted)


def main(argv: Sequence[str] | None = None) -> int:
    args = command_args(argv, USAGE, __doc__)
    if args is None:
        return 0
    try:
        root, opts = parse(args)
        preds = Path(opts["preds"]) if opts.get("preds") else None
        out = plot(root, opts.get("scan"), opts.get("instr_id"), opts.get("task"), opts.get("split"),
                   Path(opts.get("out", "house.png")), preds)  # fmt: skip
    except (ValueError, KeyError, FileNotFoundError) as e:
        print(f"error: {e.args[0] if isinstance(e, KeyError) and e.args else e}", file=sys.stderr)
        return 2
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
