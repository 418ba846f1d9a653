"""Policy-free drivers of the continuous env. The privileged reference follower picks, among the offered waypoints,
the one nearest (geodesically) to the next reference-path point, so what limits it is only the waypoint predictor,
the controller and the stairs; the random control picks uniformly. Used by the tests (the follower must mostly
succeed, the random choice must not), the benchmark and the predictor comparison of ``samenav.train.waypoints``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from samenav.episode import Episode
from samenav.sim.continuous.env import ContinuousNavEnv, add_positions

__all__ = ["follow_goal", "follow_reference", "random_waypoints"]



def _predictions(env: ContinuousNavEnv, episodes: Sequence[Episode]) -> list[dict[str, Any]]:
    """The drivers' submission entries: each episode's high-level trajectory plus its low-level positions."""
    entries = [{"instr_id": ep.instr_id, "trajectory": [list(t) for t in traj]}
               for ep, traj in zip(episodes, env.trajectories)]  # fmt: skip
    return add_positions(env, entries)

def follow_reference(
    env: ContinuousNavEnv,
    episodes: Sequence[Episode],
    *,
    max_steps: int = 20,
    reach: float = 1.0,
    stop_radius: float = 1.0,
) -> list[dict[str, Any]]:
    """Run one batch; returns submission entries (``trajectory`` + ``positions``).

    A reference point counts as reached within ``reach`` metres, or passed once the agent is nearer to the following
    point than it is; the agent stops within ``stop_radius`` of the
    last one, or when no waypoint brings it closer to the last one.
    """
    world = env.world
    obs = env.reset(episodes)
    refs = [world.reference_points(ep) for ep in episodes]
    nxt = [min(1, len(r) - 1) for r in refs]
    done = [False] * len(episodes)
    for _ in range(max_steps):
        targets: list[str | None] = []
        for b, (ep, o) in enumerate(zip(episodes, obs)):
            if done[b]:
                targets.append(None)
                continue
            grid, space = world.grid(ep.scan), world.space(ep.scan)
            st = env.states[b]
            here = (st.x, st.y, st.floor)
            ref = refs[b]
            while nxt[b] < len(ref) - 1 and (
                grid.distance(here, ref[nxt[b]]) < reach  # reached it
                or grid.distance(here, ref[nxt[b] + 1]) < grid.distance(ref[nxt[b]], ref[nxt[b] + 1])  # passed it
            ):
                nxt[b] += 1
            goal = ref[-1]
            if grid.distance(here, goal) < stop_radius or not o.candidates:
                done[b] = True
                targets.append(None)
                continue

            point = ref[nxt[b]]

            def cost(c: Any, point: tuple[float, float, int] = point, grid: Any = grid, space: Any = space) -> float:
                floor = space.floor_of_z(float(c.position[2]) - space.camera_height)
                return grid.distance((float(c.position[0]), float(c.position[1]), floor), point)

            best = min(o.candidates, key=cost)
            if nxt[b] == len(ref) - 1 and cost(best) >= grid.distance(here, goal) - 0.1:
                done[b] = True  # nothing gets closer to the goal: stop here
                targets.append(None)
                continue
            targets.append(best.viewpoint)
        if all(done):
            break
        obs = env.step(targets)
    return _predictions(env, episodes)


def random_waypoints(
    env: ContinuousNavEnv, episodes: Sequence[Episode], rng: np.random.Generator, *, max_steps: int = 20
) -> list[dict[str, Any]]:
    """The random control: each high-level step a uniform choice among the offered waypoints and STOP."""
    obs = env.reset(episodes)
    done = np.zeros(len(episodes), dtype=bool)
    for _ in range(max_steps):
        targets: list[str | None] = []
        for b, o in enumerate(obs):
            choice = int(rng.integers(len(o.candidates) + 1)) if not done[b] else 0
            done[b] |= choice == 0
            targets.append(None if done[b] else o.candidates[choice - 1].viewpoint)
        if done.all():
            break
        obs = env.step(targets)
    return _predictions(env, episodes)


def follow_goal(
    env: ContinuousNavEnv, episodes: Sequence[Episode], *, max_steps: int = 30, success_distance: float = 0.1
) -> list[dict[str, Any]]:
    """The privileged ObjectNav-CE driver: each step the unvisited map node (a waypoint offered now or earlier)
    nearest (geodesically) to a goal view point; it stops once within ``success_distance`` of one, or when no such
    node is nearer than where it stands."""
    world = env.world
    env.reset(episodes)
    goals = [world.view_points(ep) for ep in episodes]
    done = [False] * len(episodes)
    for _ in range(max_steps):
        targets: list[str | None] = []
        for b, ep in enumerate(episodes):
            grid = world.grid(ep.scan)
            st = env.states[b]
            here = float(grid.distances_to_set(st.xy[None], np.array([st.floor]), *goals[b])[0])
            nodes = env.frontier(b)
            if done[b] or here < success_distance or not nodes:
                done[b] = True
                targets.append(None)
                continue
            ids = list(nodes)
            cost = grid.distances_to_set(np.array([nodes[k][0] for k in ids]), np.array([nodes[k][1] for k in ids]),
                                         *goals[b])  # fmt: skip
            best = int(np.argmin(cost))
            if cost[best] >= here - 0.05:
                done[b] = True  # nothing gets closer: stop here
                targets.append(None)
                continue
            targets.append(ids[best])
        if all(done):
            break
        env.step(targets)
    return _predictions(env, episodes)
