"""Continuous environment for the procedural world (R2R-CE, ObjectNav-CE; evaluation only; docs/continuous.md).

- ``space``: walls, sliding motion (STOP / FORWARD 0.25 m / TURN 15 deg), stair pads.
- ``waypoints``: the default, non-learned candidate waypoint predictor (120 x 12 heat map from free-space depth,
  NMS); ``waypoint_model``: the learned one (trained by ``python -m samenav.train.waypoints``).
- ``controller``: turn toward a waypoint, walk until there, blocked or out of steps.
- ``env``: ``ContinuousNavEnv``, batched, with ``sim.env.NavBatchEnv``'s observations, so ``agent.rollout`` runs.
- ``geodesic``: free-space geodesic distances (the metrics of low-level paths, ``samenav.metrics.continuous``,
  are measured with them).
- ``world``: house geometry per scan, from a ``houses(scan)`` callable (``samenav.world.source.continuous_world``
  rebuilds a generated world's houses from its ``world.json``).
- ``oracle``: privileged and random drivers (tests, the waypoint-predictor comparison).
- ``habitat``: real scenes through habitat-sim (an optional import; not imported here).

Habitat <-> MatterSim coordinates are ``samenav.sim.coords``'s (re-exported here).
"""

from samenav.sim.continuous.controller import GoResult, go_to
from samenav.sim.continuous.env import MAX_LOW_LEVEL_STEPS, ContinuousNavEnv, WaypointIndex, add_positions
from samenav.sim.continuous.geodesic import GeodesicGrid
from samenav.sim.continuous.space import (
    FORWARD,
    FORWARD_STEP,
    STOP,
    TURN_ANGLE,
    TURN_LEFT,
    TURN_RIGHT,
    AgentState,
    Flight,
    HouseSpace,
)
from samenav.sim.continuous.waypoints import Waypoint, WaypointConfig, heatmap, predict_waypoints
from samenav.sim.continuous.world import ContinuousWorld
from samenav.sim.coords import from_habitat, to_habitat
from samenav.tasks import CONTINUOUS_TASKS

__all__ = [
    "CONTINUOUS_TASKS",
    "FORWARD",
    "FORWARD_STEP",
    "MAX_LOW_LEVEL_STEPS",
    "STOP",
    "TURN_ANGLE",
    "TURN_LEFT",
    "TURN_RIGHT",
    "AgentState",
    "ContinuousNavEnv",
    "ContinuousWorld",
    "Flight",
    "GeodesicGrid",
    "GoResult",
    "HouseSpace",
    "Waypoint",
    "WaypointConfig",
    "WaypointIndex",
    "add_positions",
    "from_habitat",
    "go_to",
    "heatmap",
    "predict_waypoints",
    "to_habitat",
]
