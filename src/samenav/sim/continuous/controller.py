"""The heuristic low-level controller: turn toward a waypoint in 15 deg steps, walk forward until there.

Each action is chosen from the current pose: turn (the shorter way) while the heading is off by more than half a
turn, otherwise step forward; the walk ends when the waypoint is within ``arrive`` metres, when a forward step
is blocked (collision without progress) or when no progress is made for a few steps, or when the step budget is
spent. Every executed action goes through ``HouseSpace.step``, so sliding and stairs apply as for any agent.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from samenav.sim.continuous.space import (
    FORWARD,
    FORWARD_STEP,
    TURN_ANGLE,
    TURN_LEFT,
    TURN_RIGHT,
    AgentState,
    HouseSpace,
)

__all__ = ["ARRIVE", "GoResult", "go_to", "turn_action"]

ARRIVE = 0.15  # metres: closer than a forward step can resolve
MIN_PROGRESS = 0.02  # metres per forward step


@dataclass(frozen=True)
class GoResult:
    state: AgentState
    steps: int  # low-level actions executed
    status: str  # "arrived" | "blocked" | "stuck" | "budget"


def turn_action(heading: float, desired: float) -> int | None:
    """TURN_LEFT / TURN_RIGHT toward ``desired`` (MatterSim headings: right = clockwise), None once within half a
    turn (a further turn could not get closer)."""
    err = (desired - heading + math.pi) % (2 * math.pi) - math.pi
    if abs(err) <= TURN_ANGLE / 2 + 1e-9:
        return None
    return TURN_RIGHT if err > 0 else TURN_LEFT


def go_to(
    space: HouseSpace,
    state: AgentState,
    x: float,
    y: float,
    budget: int,
    on_step: Callable[[AgentState, int], None] | None = None,
    arrive: float = ARRIVE,
) -> GoResult:
    """Drive from ``state`` to floor point (x, y) with at most ``budget`` low-level actions."""
    steps = 0
    stalled = 0
    # a straight walk needs at most 12 turns plus one step per 0.25 m; beyond a generous multiple it is orbiting
    limit = 3 * math.ceil(math.hypot(x - state.x, y - state.y) / FORWARD_STEP) + 24
    while True:
        dx, dy = x - state.x, y - state.y
        dist = math.hypot(dx, dy)
        if dist < arrive:
            return GoResult(state, steps, "arrived")
        if steps >= budget:
            return GoResult(state, steps, "budget")
        if steps >= limit:
            return GoResult(state, steps, "stuck")
        action = turn_action(state.heading, math.atan2(dx, dy) % (2 * math.pi)) or FORWARD
        new, collided = space.step(state, action)
        steps += 1
        if on_step is not None:
            on_step(new, action)
        if action == FORWARD:
            moved = math.hypot(new.x - state.x, new.y - state.y)
            if collided and moved < MIN_PROGRESS:
                return GoResult(new, steps, "blocked")
            closer = dist - math.hypot(x - new.x, y - new.y)
            stalled = stalled + 1 if closer < MIN_PROGRESS and new.floor == state.floor else 0
            if stalled >= 3:
                return GoResult(new, steps, "stuck")
        state = new
