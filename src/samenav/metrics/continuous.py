"""Continuous-task metrics of low-level paths (R2R-CE, ObjectNav-CE) with free-space geodesic distances.

R2R-CE: TL, NE, SR, OSR, SPL, nDTW, SDTW.

Conventions (docs/data.md, VLN-CE): the agent's path is its sequence of distinct low-level positions; TL sums the
straight steps between them (a stair flight counts one floor height); NE = geodesic(final, goal); SR = NE < 3.0 m;
OSR = some position within 3.0 m; SPL = SR * L / max(TL, L, 0.01) with L = geodesic(start, goal) (VLN-CE's
definition; the annotation's ``geodesic_distance`` is the graph path length, kept only for reference);
nDTW = exp(-DTW / (3.0 * |R|)) against the reference path *densified* to a point every 0.25 m (VLN-CE scores
against the dense locations of its ground-truth follower, so |R| counts low-level positions on both sides) with
geodesic costs (VLN-CE uses straight-line costs; R2R-CE distances here are geodesics): exact straight lines where a
path point sees a reference point, else the shorter way through either end of the reference segment (an upper
bound, exact when the geodesic passes an end). The DTW / nDTW / SPL arithmetic is ``samenav.metrics.navigation``'s,
fed with a cost matrix instead of a graph.

ObjectNav-CE (a continuous task whose goal is a set: its episodes' ``extra`` holds ``view_points``, the goal
instances' Habitat view points; ``samenav.metrics.evaluate.continuous_rule`` decides) is scored by Habitat's
ObjectNav rule instead: NE = geodesic distance to the nearest view point, SR = stopped with NE below the
success distance (0.1 m, habitat-lab's ``Success`` with ``distance_to: VIEW_POINTS``), OSR = some position that
close, SPL = SR * L / max(TL, L) with L = geodesic(start, nearest view point), SoftSPL = max(0, 1 - NE / L) *
L / max(TL, L) (habitat-lab's ``SoftSPL``); no nDTW (there is no reference path).

Predictions are submission entries with ``instr_id`` and ``positions`` ([x, y, z] Habitat floor points, start
first). A missing prediction scores as failure (stayed at the start), as in ``samenav.metrics.evaluate``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from samenav.episode import Episode
from samenav.metrics import navigation as nav
from samenav.metrics.evaluate import (
    CONTINUOUS_METRIC_KEYS,
    OBJECTNAV_METRIC_KEYS,
    SubmissionError,
    continuous_rule,
)
from samenav.sim.continuous.world import ContinuousWorld
from samenav.sim.coords import to_habitat
from samenav.tasks import get_task

__all__ = ["CONTINUOUS_METRIC_KEYS", "OBJECTNAV_METRIC_KEYS", "OBJECTNAV_SUCCESS_DISTANCE", "REFERENCE_STEP",
           "dtw_costs", "evaluate_continuous", "score_objectnav", "score_path"]

REFERENCE_STEP = 0.25  # metres between densified reference points (one forward step)
OBJECTNAV_SUCCESS_DISTANCE = 0.1  # metres to a view point (habitat-lab's ObjectNav Success measure)
_RATES = frozenset({"sr", "osr", "spl", "ndtw", "sdtw", "soft_spl"})


class _Costs:
    """Just enough of a NavGraph for ``nav.dtw`` / ``nav.ndtw``: node i = row/column i of a cost matrix."""

    def __init__(self, dist: np.ndarray) -> None:
        self.dist = dist

    def idx(self, i: int) -> int:
        return int(i)


def _points(world: ContinuousWorld, scan: str, habitat: Sequence[Sequence[float]]) -> tuple[np.ndarray, np.ndarray]:
    pts = [world.floor_point(scan, p) for p in habitat]
    return np.array([p[:2] for p in pts], dtype=np.float64).reshape(-1, 2), np.array([p[2] for p in pts], dtype=int)


def _densify(xy: np.ndarray, floors: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Points every ``step`` metres along the reference polyline: (xy, floors, segment index, fraction t)."""
    pts, fls, segs, ts = [xy[0]], [int(floors[0])], [0], [0.0]
    for i in range(len(xy) - 1):
        n = max(1, int(np.ceil(float(np.hypot(*(xy[i + 1] - xy[i]))) / step)))
        for k in range(1, n + 1):
            t = k / n
            pts.append(xy[i] + t * (xy[i + 1] - xy[i]))
            fls.append(int(floors[i] if t < 0.5 else floors[i + 1]))
            segs.append(i)
            ts.append(t)
    return np.array(pts).reshape(-1, 2), np.array(fls), np.array(segs), np.array(ts)


def dtw_costs(
    world: ContinuousWorld, scan: str, xy: np.ndarray, floors: np.ndarray, ref_xy: np.ndarray, ref_floors: np.ndarray
) -> np.ndarray:
    """(P, R_dense) costs between path points and the densified reference (see the module docstring)."""
    grid, space = world.grid(scan), world.space(scan)
    sparse = grid.pairwise(xy, floors, ref_xy, ref_floors)  # (P, R)
    if len(ref_xy) == 1:
        return sparse
    dxy, dfl, seg, t = _densify(ref_xy, ref_floors, REFERENCE_STEP)
    length = np.hypot(*(ref_xy[1:] - ref_xy[:-1]).T)[seg]  # (Rd,)
    nxt = np.minimum(seg + 1, len(ref_xy) - 1)
    cost = np.minimum(sparse[:, seg] + t * length, sparse[:, nxt] + (1 - t) * length)
    # exact straight lines between points that see each other on the same floor
    pi, rj = np.nonzero(floors[:, None] == dfl[None, :])
    for f in np.unique(dfl).tolist():
        sel = dfl[rj] == f
        a, b = xy[pi[sel]], dxy[rj[sel]]
        los = space.line_of_sight(f, a, b)
        cost[pi[sel][los], rj[sel][los]] = np.hypot(*(a[los] - b[los]).T)
    return cost


def score_path(
    world: ContinuousWorld, ep: Episode, positions: Sequence[Sequence[float]], threshold: float = nav.ERROR_MARGIN
) -> dict[str, float]:
    """Per-episode scores (rates 0/1) of a low-level path given in Habitat floor coordinates.

    Goals and reference come from R2R-CE's ``extra`` (``goals``, ``reference_path``), else from the episode's goal
    viewpoints and reference path (graph episodes run in continuous space; the nearest goal counts).
    """
    grid = world.grid(ep.scan)
    space = grid.space
    goals = world.goal_points(ep)
    ref = world.reference_points(ep)
    xy, floors = _points(world, ep.scan, positions)
    to_goal = np.min([grid.distances_to(xy, floors, np.array(g[:2]), g[2]) for g in goals], axis=0)
    z = np.asarray(space.floor_z)[floors]
    steps = np.sqrt((np.diff(xy, axis=0) ** 2).sum(1) + np.diff(z) ** 2)
    tl = float(steps.sum())
    ne = float(to_goal[-1])
    sr = ne < threshold
    start = world.start_state(ep)
    shortest = min(grid.distance((start.x, start.y, start.floor), g) for g in goals)
    rxy = np.array([p[:2] for p in ref], dtype=np.float64).reshape(-1, 2)
    rfl = np.array([p[2] for p in ref], dtype=np.int64)
    cost = dtw_costs(world, ep.scan, xy, floors, rxy, rfl)  # (P, R_dense)
    p, r = cost.shape
    full = np.zeros((p + r, p + r))
    full[:p, p:] = cost
    full[p:, :p] = cost.T
    costs = _Costs(full)
    pred, refs = list(range(p)), list(range(p, p + r))
    ndtw = nav.ndtw(costs, pred, refs, threshold)  # type: ignore[arg-type]
    return {
        "tl": tl,
        "ne": ne,
        "sr": float(sr),
        "osr": float(to_goal.min() < threshold),
        "spl": nav.spl(float(sr), tl, shortest),
        "ndtw": ndtw,
        "sdtw": float(sr) * ndtw,
    }


def score_objectnav(world: ContinuousWorld, ep: Episode, positions: Sequence[Sequence[float]],
                    success_distance: float = OBJECTNAV_SUCCESS_DISTANCE) -> dict[str, float]:  # fmt: skip
    """Per-episode ObjectNav scores (rates 0/1) of a low-level path in Habitat floor coordinates (module doc)."""
    grid = world.grid(ep.scan)
    vxy, vfl = world.view_points(ep)
    xy, floors = _points(world, ep.scan, positions)
    to_goal = grid.distances_to_set(xy, floors, vxy, vfl)
    start = world.start_state(ep)
    shortest = float(grid.distances_to_set(start.xy[None], np.array([start.floor]), vxy, vfl)[0])
    z = np.asarray(grid.space.floor_z)[floors]
    tl = float(np.sqrt((np.diff(xy, axis=0) ** 2).sum(1) + np.diff(z) ** 2).sum())
    ne = float(to_goal[-1])
    sr = float(ne < success_distance)
    efficiency = shortest / max(shortest, tl, 1e-9)
    return {"tl": tl, "ne": ne, "sr": sr, "osr": float(to_goal.min() < success_distance),
            "spl": sr * efficiency, "soft_spl": max(0.0, 1.0 - ne / max(shortest, 1e-9)) * efficiency}


def _parse(predictions: Iterable[Any], episodes: Sequence[Episode]) -> dict[str, list]:
    known = {ep.instr_id for ep in episodes}
    out: dict[str, list] = {}
    for k, item in enumerate(predictions):
        if not isinstance(item, Mapping) or "instr_id" not in item:
            raise SubmissionError(f"prediction {k}: expected an object with 'instr_id' and 'positions'")
        instr_id = str(item["instr_id"])
        if instr_id in out:
            raise SubmissionError(f"prediction {k}: duplicated instr_id {instr_id!r}")
        if instr_id not in known:
            raise SubmissionError(
                f"prediction {k}: unknown instr_id {instr_id!r} (not one of the {len(known)} episodes scored)"
            )
        pos = item.get("positions")
        if not isinstance(pos, list) or not pos or not all(isinstance(p, list | tuple) and len(p) == 3 for p in pos):
            raise SubmissionError(f"prediction {k} ({instr_id}): field 'positions' must be a non-empty list of "
                                  "[x, y, z] Habitat floor positions (the low-level path, start first)")  # fmt: skip
        out[instr_id] = pos
    return out


def evaluate_continuous(
    episodes: Sequence[Episode], predictions: Iterable[Any], world: ContinuousWorld, threshold: float | None = None
) -> dict[str, float]:
    """Means over episodes (rates in percent) plus ``num_episodes`` and ``missing``; keys as the scoring command.

    The episodes' task decides the rule (``continuous_rule``, which ``metric_keys`` reads too): ObjectNav-CE by
    Habitat's ObjectNav rule (``score_objectnav``, keys ``OBJECTNAV_METRIC_KEYS``), R2R-CE and graph episodes run in
    continuous space as R2R-CE paths (``score_path``). ``threshold``: the success distance (default 3.0 m for
    R2R-CE, 0.1 m to a view point for ObjectNav-CE)."""
    tasks = sorted({ep.task for ep in episodes})
    if len(tasks) > 1:
        raise ValueError(f"evaluate_continuous: episodes of several tasks ({', '.join(tasks)}); score each task on "
                         "its own")  # fmt: skip
    objectnav = bool(tasks) and continuous_rule(get_task(tasks[0])) == "objectnav"
    if objectnav:
        keys, distance = OBJECTNAV_METRIC_KEYS, OBJECTNAV_SUCCESS_DISTANCE if threshold is None else threshold

        def score(ep: Episode, pos: Sequence[Sequence[float]]) -> dict[str, float]:
            return score_objectnav(world, ep, pos, distance)
    else:
        keys, distance = CONTINUOUS_METRIC_KEYS, nav.ERROR_MARGIN if threshold is None else threshold

        def score(ep: Episode, pos: Sequence[Sequence[float]]) -> dict[str, float]:
            return score_path(world, ep, pos, distance)

    preds = _parse(predictions, episodes)
    rows = []
    for ep in episodes:
        pos = preds.get(ep.instr_id)
        if pos is None:
            start = world.start_state(ep)
            scores = score(ep, [to_habitat(world.space(ep.scan).position(start, camera=False))])
            scores = {k: (0.0 if k in _RATES else v) for k, v in scores.items()}
        else:
            scores = score(ep, pos)
        rows.append(scores)
    out: dict[str, float] = {}
    for key in keys:
        vals = np.array([row[key] for row in rows], dtype=np.float64)
        mean = float(vals.mean()) if len(vals) else 0.0
        out[key] = 100.0 * mean if key in _RATES else mean
    out["num_episodes"] = len(rows)
    out["missing"] = sum(ep.instr_id not in preds for ep in episodes)
    return out
