"""Navigation and grounding metrics (defined in docs/data.md) as pure functions of viewpoint lists and a NavGraph.

Conventions follow the reference evaluations (VLN-DUET, VLN-HAMT NDH, RxR/r4r, the SOON and SAME releases) so that
the numbers agree with them on the same inputs: distances are shortest-path distances on the full scan graph, path
lengths sum the distances of consecutive nodes (revisits and backtracking included), thresholds are strict
``< 3.0`` m, SPL divides by ``max(TL, L, 0.01)``, nDTW normalises by ``3.0 * |R|``.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping, Sequence
from typing import Any

import numpy as np

from samenav.sim.graph import NavGraph

__all__ = [
    "ERROR_MARGIN",
    "cls",
    "detection_success",
    "distance_to_goal",
    "dtw",
    "goal_progress",
    "goal_reached",
    "goal_visited",
    "navigation_error",
    "ndtw",
    "oracle_error",
    "oracle_success",
    "path_length",
    "point_in_polygon",
    "sdtw",
    "soon_direction",
    "spl",
    "success",
    "trajectory_length",
]

ERROR_MARGIN = 3.0

Goal = str | Collection[str]


def _idx(graph: NavGraph, vps: Sequence[str]) -> np.ndarray:
    return np.fromiter((graph.idx(v) for v in vps), dtype=np.int64, count=len(vps))


def _goals(graph: NavGraph, goal: Goal) -> np.ndarray:
    goals = [goal] if isinstance(goal, str) else list(goal)
    if not goals:
        raise ValueError("empty goal set")
    return _idx(graph, goals)


def path_length(graph: NavGraph, path: Sequence[str]) -> float:
    """Sum of the distances between consecutive viewpoints (0 for a single one)."""
    idx = _idx(graph, path)
    return float(np.sum(graph.dist[idx[:-1], idx[1:]])) if len(idx) > 1 else 0.0


trajectory_length = path_length  # TL: every traversed node, backtracking included


def distance_to_goal(graph: NavGraph, vp: str, goal: Goal) -> float:
    """Distance from ``vp`` to the goal viewpoint, or to the nearest one of a goal set."""
    return float(graph.dist[graph.idx(vp), _goals(graph, goal)].min())


def navigation_error(graph: NavGraph, path: Sequence[str], goal: Goal) -> float:
    """NE: distance from the final viewpoint to the (nearest) goal."""
    return distance_to_goal(graph, path[-1], goal)


def oracle_error(graph: NavGraph, path: Sequence[str], goal: Goal) -> float:
    """Smallest distance to the (nearest) goal over all visited viewpoints."""
    return float(graph.dist[np.ix_(_idx(graph, path), _goals(graph, goal))].min())


def success(graph: NavGraph, path: Sequence[str], goal: Goal, threshold: float = ERROR_MARGIN) -> bool:
    """SR: NE < threshold (strict)."""
    return navigation_error(graph, path, goal) < threshold


def oracle_success(graph: NavGraph, path: Sequence[str], goal: Goal, threshold: float = ERROR_MARGIN) -> bool:
    """OSR: some visited viewpoint is within the threshold of the goal."""
    return oracle_error(graph, path, goal) < threshold


def goal_reached(path: Sequence[str], goal_vps: Collection[str]) -> bool:
    """REVERIE / CVDN success: the agent stops at one of the goal viewpoints."""
    return path[-1] in goal_vps


def goal_visited(path: Sequence[str], goal_vps: Collection[str]) -> bool:
    """REVERIE / CVDN oracle success: some visited viewpoint is a goal viewpoint."""
    return any(vp in goal_vps for vp in path)


def spl(succeeded: float, trajectory_length: float, reference_length: float) -> float:
    """Success weighted by path length: S * L / max(TL, L, 0.01)."""
    return succeeded * reference_length / max(trajectory_length, reference_length, 0.01)


def dtw(graph: NavGraph, prediction: Sequence[str], reference: Sequence[str]) -> float:
    """Dynamic time warping cost between two viewpoint sequences, cost = shortest-path distance."""
    cost = graph.dist[np.ix_(_idx(graph, prediction), _idx(graph, reference))].tolist()
    m = len(reference)
    prev = [0.0] + [math.inf] * m
    for row in cost:
        cur = [math.inf] * (m + 1)
        for j in range(1, m + 1):
            cur[j] = row[j - 1] + min(prev[j], cur[j - 1], prev[j - 1])
        prev = cur
    return prev[m]


def ndtw(
    graph: NavGraph, prediction: Sequence[str], reference: Sequence[str], threshold: float = ERROR_MARGIN
) -> float:
    """Normalised DTW: exp(-DTW / (threshold * |R|))."""
    return float(np.exp(-dtw(graph, prediction, reference) / (threshold * len(reference))))


def sdtw(
    graph: NavGraph,
    prediction: Sequence[str],
    reference: Sequence[str],
    threshold: float = ERROR_MARGIN,
    succeeded: bool | None = None,
) -> float:
    """Success-weighted nDTW; success defaults to NE to the reference end < threshold."""
    if succeeded is None:
        succeeded = success(graph, prediction, reference[-1], threshold)
    return float(succeeded) * ndtw(graph, prediction, reference, threshold)


def cls(graph: NavGraph, prediction: Sequence[str], reference: Sequence[str], threshold: float = ERROR_MARGIN) -> float:
    """Coverage weighted by length score; path lengths in metres (shortest-path distances of consecutive nodes).

    When both paths have zero length (single-node reference) the length term is taken as 1: the reference's
    0/0 would be NaN.
    """
    d = graph.dist[np.ix_(_idx(graph, reference), _idx(graph, prediction))]
    coverage = float(np.mean(np.exp(-d.min(axis=1) / threshold)))
    expected = coverage * path_length(graph, reference)
    denom = expected + abs(expected - path_length(graph, prediction))
    return coverage * (expected / denom if denom > 0 else 1.0)


def goal_progress(graph: NavGraph, path: Sequence[str], goal: Goal) -> float:
    """GP (CVDN): metres of progress toward the (nearest) goal, d(start, goal) - d(final, goal)."""
    return distance_to_goal(graph, path[0], goal) - distance_to_goal(graph, path[-1], goal)


# --- SOON object detection --------------------------------------------------------------------------------------


def soon_direction(heading: float, elevation: float) -> tuple[float, float]:
    """Radians -> the SOON submission's normalised direction: heading/2pi in [0, 1), (elevation + pi)/2pi."""
    two_pi = 2 * math.pi
    e = elevation % two_pi
    if e > math.pi:
        e -= two_pi
    return heading % two_pi / two_pi, (e + math.pi) / two_pi


def point_in_polygon(x: float, y: float, polygon: Sequence[tuple[float, float]]) -> bool:
    """Strictly inside a simple polygon (points on the boundary are outside, as shapely's ``contains``)."""
    inside = False
    n = len(polygon)
    for k in range(n):
        (x1, y1), (x2, y2) = polygon[k], polygon[(k + 1) % n]
        if (
            (x2 - x1) * (y - y1) == (y2 - y1) * (x - x1)
            and min(x1, x2) <= x <= max(x1, x2)
            and min(y1, y2) <= y <= max(y1, y2)
        ):
            return False
        if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
            inside = not inside
    return inside


_CORNERS = ("left_top", "right_top", "right_bottom", "left_bottom")


def detection_success(
    heading: float, elevation: float, target: Mapping[str, Any], *, wrap_heading: bool = True
) -> bool:
    """SOON detection: the predicted direction lies inside the target's polygon.

    ``heading, elevation`` are in the submission's normalised units (``soon_direction``); ``target`` is a bbox's
    ``target`` field (corners and centre in radians). The reference tests the raw normalised polygon, which fails for
    boxes straddling heading 0 (or given in [-pi, pi)); ``wrap_heading`` (default) measures headings relative to the
    box centre on the circle instead, identical wherever the reference is right.
    """
    two_pi = 2 * math.pi
    corners = [(target[c]["heading"] / two_pi, (target[c]["elevation"] + math.pi) / two_pi) for c in _CORNERS]
    if wrap_heading:
        centre = target["center"]["heading"] / two_pi

        def rel(h: float) -> float:
            return (h - centre + 0.5) % 1.0 - 0.5

        corners = [(rel(h), e) for h, e in corners]
        heading = rel(heading)
    return point_in_polygon(heading, elevation, corners)
