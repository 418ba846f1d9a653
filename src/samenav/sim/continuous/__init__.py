"""Continuous environment for the procedural world (R2R-CE, ObjectNav-CE; evaluation only; docs/continuous.md).

- ``space``: walls, sliding motion (STOP / FORWARD 0.25 m / TURN 15 deg), stair pads.
- ``waypoints``: the default, non-learned candidate waypoint predictor (120 x 12 heat map from free-space depth,
  NMS); ``waypoint_model`` / ``train_waypoints``: the learned one and its training command.
- ``controller``: turn toward a waypoint, walk until there, blocked or out of steps.
- ``env``: ``ContinuousNavEnv``, batched, with ``sim.env.NavBatchEnv``'s observations, so ``agent.rollout`` runs.
- ``geodesic`` and ``metrics``: free-space geodesics and NE / SR / OSR / SPL / nDTW / SDTW of low-level paths
  (ObjectNav-CE: Habitat's view-point success, SPL, SoftSPL).
- ``world``: house geometry per scan, rebuilt from a generated world's ``world.json``.
- ``habitat``: real scenes through habitat-sim (an optional import; not imported here).
"""

from samenav.sim.continuous.controller import GoResult, go_to
from samenav.sim.continuous.env import MAX_LOW_LEVEL_STEPS, ContinuousNavEnv, WaypointIndex, add_positions
from samenav.sim.continuous.geodesic import GeodesicGrid
from samenav.sim.continuous.metrics import CONTINUOUS_METRIC_KEYS, evaluate_continuous, score_path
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
from samenav.sim.continuous.world import ContinuousWorld, continuous_available, from_habitat, to_habitat
from samenav.tasks import CONTINUOUS_TASKS

__all__ = [
    "CONTINUOUS_METRIC_KEYS",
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
    "continuous_available",
    "evaluate_continuous",
    "from_habitat",
    "go_to",
    "heatmap",
    "predict_waypoints",
    "score_path",
    "to_habitat",
]
