"""Expert (teacher) actions over the graph-map tokens: 0 = stop, ``1 + slot`` = a map node, ``IGNORE_INDEX`` = no label.

Distances are shortest paths on the full scan graph (``NavGraph.dist``), as DUET's teacher reads the
simulator's all-pairs table; the choice is restricted to the map's frontier, the nodes the agent can target.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from typing import TYPE_CHECKING

import numpy as np

from samenav.agent.graph_memory import GraphMemory
from samenav.tasks import GOAL_SET_TASKS

if TYPE_CHECKING:
    from samenav.data.episode import Episode
    from samenav.sim.graph import NavGraph

IGNORE_INDEX = -100  # torch's cross-entropy default: steps of finished episodes carry no label

# GOAL_SET_TASKS (``TaskSpec.goal == "goal_set"``): tasks whose success is defined by a set of goal viewpoints; the
# expert heads to (and stops at) the nearest one. Elsewhere the goal is the reference path's end, as in DUET (whose
# REVERIE/SOON teacher also uses the path end; we follow SAME's recipe and treat every goal viewpoint as the goal
# for the set-valued tasks).


def goal_viewpoints(episode: Episode, goal_set_tasks: Collection[str] = GOAL_SET_TASKS) -> tuple[str, ...]:
    """The viewpoints the expert treats as the goal of ``episode`` (empty without annotations: no labels)."""
    if episode.task in goal_set_tasks and episode.goal_vps:
        return tuple(episode.goal_vps)
    if episode.path:
        return (episode.path[-1],)
    return tuple(episode.goal_vps)


class Expert:
    """The "spl" teacher and the reference-path teacher for one batch of episodes.

    Built once per rollout: each element's distance-to-nearest-goal over its scan is precomputed, so a step's
    labels are a few fancy-indexing ops on ``(B, nodes)`` arrays.
    """

    def __init__(self, graphs: Sequence[NavGraph], goals: Sequence[Sequence[str]]) -> None:
        self.graphs = list(graphs)
        self.goals = [frozenset(g) for g in goals]
        size = max(len(g.viewpoints) for g in self.graphs)
        self.goal_dist = np.full((len(self.graphs), size), np.inf)
        for b, (graph, goal) in enumerate(zip(self.graphs, goals)):
            if goal:
                idx = [graph.index[v] for v in goal]
                self.goal_dist[b, : len(graph.viewpoints)] = graph.dist[:, idx].min(1)

    def at_goal(self, viewpoints: Sequence[str]) -> np.ndarray:
        """(B,) True where the agent stands on one of its goal viewpoints."""
        return np.fromiter((vp in g for vp, g in zip(viewpoints, self.goals)), dtype=bool, count=len(self.goals))

    def spl(self, memory: GraphMemory, active: np.ndarray | None = None) -> np.ndarray:
        """0 at a goal; else the frontier node v minimising d(current, v) + d(v, goal); IGNORE_INDEX if none."""
        b_size = len(self.graphs)
        m = int(memory.num_nodes.max())
        rows = np.arange(b_size)
        scan_idx = memory.scan_index[:, :m]
        here = memory.scan_index[rows, memory.cur]
        from_here = np.empty((b_size, m))
        for b, graph in enumerate(self.graphs):
            from_here[b] = graph.dist[here[b], scan_idx[b]]
        score = from_here + np.take_along_axis(self.goal_dist, scan_idx, 1)
        score[~memory.frontier()] = np.inf
        best = score.argmin(1)
        actions = np.where(np.isfinite(score[rows, best]), best + 1, IGNORE_INDEX)
        actions[self.at_goal(memory.current_vps)] = 0
        if active is not None:
            actions[~np.asarray(active, dtype=bool)] = IGNORE_INDEX
        return actions.astype(np.int64)

    def follow_path(
        self, memory: GraphMemory, paths: Sequence[Sequence[str]], active: np.ndarray | None = None
    ) -> np.ndarray:
        """Teacher forcing along the reference path: the first path viewpoint not visited yet.

        On a path that is followed this is the next viewpoint after the current one (a path that loops back is
        skipped forward to where it leaves the visited part, a multi-hop move); 0 once the whole path is visited
        and the agent stands at its end. Off the path (or without one) it falls back to :meth:`spl`.
        """
        actions = self.spl(memory, active)
        current = memory.current_vps
        for b in range(len(self.graphs)) if active is None else np.flatnonzero(active).tolist():
            path = paths[b]
            if not path:
                continue
            slots, visited = memory.node_slot[b], memory.visited[b]
            for vp in path:
                s = slots.get(vp)
                if s is None:  # left the path: the next path viewpoint is not even observed
                    break
                if not visited[s]:
                    actions[b] = s + 1
                    break
            else:
                if current[b] == path[-1]:
                    actions[b] = 0
        return actions


def expert_targets(
    memory: GraphMemory, graphs: Sequence[NavGraph], goals: Sequence[Sequence[str]], active: np.ndarray | None = None
) -> np.ndarray:
    """One-shot "spl" teacher action per element (see :class:`Expert`, which a rollout builds once)."""
    return Expert(graphs, goals).spl(memory, active)


__all__ = ["GOAL_SET_TASKS", "IGNORE_INDEX", "Expert", "expert_targets", "goal_viewpoints"]
