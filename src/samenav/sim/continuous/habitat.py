"""Real scenes through Habitat: the continuous env's agent, controller and predictor on a habitat-sim navmesh.

habitat-sim is optional (not installable with pip; it is not installed here): :func:`require_habitat_sim` imports it
or raises :class:`HabitatNotInstalled` naming the package, and nothing else in samenav imports this module. What a
user with habitat-sim and MP3D scenes gets:

- :class:`HabitatSpace` implements the part of ``HouseSpace`` the env, the controller and the predictors use, on
  the scene's navmesh (``sim.pathfinder``): FORWARD is Habitat's own ``try_step`` (sliding along the navmesh edge,
  VLN-CE's ``allow_sliding``), turns are 15 deg; depth per heading is how far a straight step gets
  (``try_step_no_sliding``) plus the agent radius (the navmesh is eroded by it); clearance is
  ``distance_to_closest_obstacle`` plus the radius. Floors are the distinct floor heights met so far (stairs are
  navmesh slopes, so the floor index follows the height).
- :class:`HabitatWorld` opens one simulator per scene (``make_sim(scan)``, the user's habitat-sim configuration:
  scene file, sensors) and gives episodes their start pose exactly as for the procedural world.
- :class:`HabitatNavEnv` is ``ContinuousNavEnv`` with the panorama rendered: 12 RGB views at 30 deg steps around
  the agent, encoded by the user's image encoder (``encode(rgb (12, H, W, 3)) -> (12, D)``: the encoder the
  agent's features were made with). The observation contract (``sim.env.Observation``) is unchanged, so
  ``agent.rollout`` runs as on R2R-CE. Use the learned predictor (``waypoint_model.LearnedPredictor``) or the
  ray-cast one, which reads the navmesh clearance.

Coordinates: Habitat is y up with -z forward, MatterSim / samenav z up (``sim.coords.from_habitat`` /
``to_habitat``); a Habitat yaw quaternion is a MatterSim heading by ``sim.coords.habitat_heading`` and back by
``sim.coords.habitat_rotation``. Episode files (R2R-CE, ObjectNav ``json.gz``) are read by the task
readers (``read_episodes("r2r_ce" | "objnav_ce", ..., annotations=path)``). Scoring on real scenes needs Habitat's
geodesic distances (habitat-lab's ``Success`` / ``SPL`` on the written ``positions``); ``HabitatWorld.grid``
says so instead of scoring on a grid it does not have.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from samenav.sim.continuous.env import ContinuousNavEnv
from samenav.sim.continuous.space import (
    ACTIONS,
    FORWARD,
    FORWARD_STEP,
    STOP,
    TURN_ANGLE,
    TURN_LEFT,
    TURN_RIGHT,
    AgentState,
)
from samenav.sim.continuous.world import ContinuousWorld
from samenav.sim.coords import from_habitat, habitat_heading, habitat_rotation, to_habitat

__all__ = [
    "HabitatNavEnv",
    "HabitatNotInstalled",
    "HabitatSpace",
    "HabitatWorld",
    "agent_pose",
    "habitat_pose",
    "require_habitat_sim",
]

CAMERA_HEIGHT = 1.25  # VLN-CE's RGB-D sensor height above the floor (metres)
LEVEL_TOLERANCE = 0.5  # floor heights closer than this are one floor


class HabitatNotInstalled(ImportError):
    """habitat-sim is needed for real scenes and is missing."""


def require_habitat_sim() -> Any:
    """The ``habitat_sim`` module, or a clear error naming the missing package."""
    try:
        import habitat_sim
    except ImportError as err:
        raise HabitatNotInstalled(
            "the Habitat adapter (samenav.sim.continuous.habitat) needs the package 'habitat-sim', which is not "
            "installed; install habitat-sim (built with its conda recipe, see its documentation) and MP3D scenes to "
            "run real scenes; the procedural world's continuous env needs neither"
        ) from err
    return habitat_sim


def habitat_pose(position: Any, rotation: Any) -> tuple[float, float, float, float]:
    """Habitat position (x, y_up, z) and rotation quaternion (x, y, z, w) -> MatterSim (x, y, z_up, heading)."""
    x, y, z = from_habitat(position)
    return float(x), float(y), float(z), habitat_heading(list(rotation))


def agent_pose(x: float, y: float, z: float, heading: float) -> tuple[list[float], list[float]]:
    """MatterSim (x, y, z_up, heading) -> Habitat position and (x, y, z, w) rotation: the inverse of
    :func:`habitat_pose`."""
    return to_habitat((x, y, z)), habitat_rotation(heading)


class HabitatSpace:
    """A scene's navmesh behind the ``HouseSpace`` interface (see the module docstring)."""

    def __init__(self, sim: Any, scan: str, agent_radius: float = 0.1, camera_height: float = CAMERA_HEIGHT) -> None:
        self.sim = sim
        self.pathfinder = sim.pathfinder
        self.scan = scan
        self.agent_radius = float(agent_radius)
        self.camera_height = float(camera_height)
        self.floor_z: list[float] = []
        self.flights: list[Any] = []  # stairs are navmesh slopes: the floor index follows the height
        self.floor_height = 3.0

    @property
    def num_floors(self) -> int:
        return len(self.floor_z)

    def floor_of_z(self, z: float) -> int:
        """Index of the floor at height ``z`` (a new one when no known floor is within ``LEVEL_TOLERANCE``)."""
        for f, fz in enumerate(self.floor_z):
            if abs(fz - z) < LEVEL_TOLERANCE:
                return f
        self.floor_z.append(float(z))
        return len(self.floor_z) - 1

    def _hab(self, floor: int, xy: Any) -> np.ndarray:
        x, y = float(xy[0]), float(xy[1])
        return np.array([x, self.floor_z[floor], -y], dtype=np.float32)

    def position(self, state: AgentState, camera: bool = True) -> np.ndarray:
        z = self.floor_z[state.floor] + (self.camera_height if camera else 0.0)
        return np.array([state.x, state.y, z])

    def step(self, state: AgentState, action: int) -> tuple[AgentState, bool]:
        """One low-level action through the navmesh (Habitat's sliding ``try_step``); (new state, obstructed)."""
        if action == STOP:
            return state, False
        if action in (TURN_LEFT, TURN_RIGHT):
            turn = -TURN_ANGLE if action == TURN_LEFT else TURN_ANGLE
            return AgentState(state.x, state.y, state.floor, (state.heading + turn) % (2 * math.pi)), False
        if action != FORWARD:
            valid = ", ".join(f"{i}={n}" for i, n in enumerate(ACTIONS))
            raise ValueError(f"unknown action {action!r}; valid: {valid}")
        start = self._hab(state.floor, state.xy)
        end = start + FORWARD_STEP * np.array([math.sin(state.heading), 0.0, -math.cos(state.heading)], np.float32)
        got = np.asarray(self.pathfinder.try_step(start, end), dtype=np.float64)
        x, y, z = from_habitat(got)
        collided = float(np.linalg.norm(got - end)) > 1e-3
        return AgentState(float(x), float(y), self.floor_of_z(float(z)), state.heading), collided

    def depth(self, floor: int, origin: np.ndarray, headings: np.ndarray, max_dist: float) -> np.ndarray:
        """Free-space depth per heading: how far a straight, non-sliding navmesh step gets, plus the agent radius."""
        start = self._hab(floor, origin)
        out = np.empty(len(headings))
        for i, h in enumerate(np.asarray(headings, dtype=np.float64)):
            end = start + float(max_dist) * np.array([math.sin(h), 0.0, -math.cos(h)], np.float32)
            got = np.asarray(self.pathfinder.try_step_no_sliding(start, end), dtype=np.float64)
            reach = float(np.hypot(got[0] - start[0], got[2] - start[2]))
            out[i] = min(float(max_dist), reach + self.agent_radius if reach < max_dist - 1e-3 else float(max_dist))
        return out

    def clearance_fast(self, floor: int, points: np.ndarray) -> np.ndarray:
        """(K,) distance to the nearest obstacle (navmesh distance plus the agent radius; 0 off the navmesh)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        out = np.zeros(len(pts))
        for i, p in enumerate(pts):
            q = self._hab(floor, p)
            if self.pathfinder.is_navigable(q):
                out[i] = float(self.pathfinder.distance_to_closest_obstacle(q, 2.0)) + self.agent_radius
        return out

    clearance = clearance_fast

    def line_of_sight(self, floor: int, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """(K,) whether a straight, non-sliding navmesh walk from p[k] reaches q[k]."""
        p = np.asarray(p, dtype=np.float64).reshape(-1, 2)
        q = np.asarray(q, dtype=np.float64).reshape(-1, 2)
        out = np.zeros(len(p), dtype=bool)
        for i in range(len(p)):
            a, b = self._hab(floor, p[i]), self._hab(floor, q[i])
            got = np.asarray(self.pathfinder.try_step_no_sliding(a, b), dtype=np.float64)
            out[i] = float(np.hypot(got[0] - b[0], got[2] - b[2])) < 1e-2
        return out

    def is_free(self, floor: int, x: float, y: float) -> bool:
        return bool(self.pathfinder.is_navigable(self._hab(floor, (x, y))))


class HabitatWorld(ContinuousWorld):
    """Scan -> :class:`HabitatSpace` of a habitat-sim ``Simulator`` made by ``make_sim(scan)``; one scene is open
    at a time (a simulator holds the scene's meshes and renderer)."""

    def __init__(self, make_sim: Callable[[str], Any], *, agent_radius: float = 0.1,
                 camera_height: float = CAMERA_HEIGHT) -> None:  # fmt: skip
        require_habitat_sim()
        self.root, self.houses, self.graphs, self.grid_cell = None, None, None, 0.1
        self.agent_radius = agent_radius
        self.camera_height = camera_height
        self.make_sim = make_sim
        self._open: HabitatSpace | None = None
        self._spaces = {}  # type: ignore[assignment]
        self._grids = {}  # type: ignore[assignment]

    def space(self, scan: str) -> HabitatSpace:  # type: ignore[override]
        if self._open is None or self._open.scan != scan:
            if self._open is not None and hasattr(self._open.sim, "close"):
                self._open.sim.close()
            self._open = HabitatSpace(self.make_sim(scan), scan, self.agent_radius, self.camera_height)
        return self._open

    def grid(self, scan: str) -> Any:
        raise NotImplementedError(
            f"scan {scan}: samenav scores continuous episodes on the procedural world's free-space grid; on Habitat "
            "scenes score the written 'positions' with habitat-lab's geodesic measures (Success, SPL, SoftSPL)"
        )

    def viewpoint_point(self, scan: str, vp: str) -> tuple[float, float, int]:
        raise KeyError(f"scan {scan}: a Habitat scene has no viewpoints; episodes need a 'start_position' ({vp!r})")


class HabitatNavEnv(ContinuousNavEnv):
    """``ContinuousNavEnv`` on Habitat scenes, the panorama rendered and encoded (see the module docstring).

    Args:
        world: a :class:`HabitatWorld`.
        encode: rgb (12, H, W, 3) uint8 -> (12, D) view features (the encoder behind the agent's training features).
        rgb_sensor: the uuid of the simulator's RGB sensor.
        **kwargs: ``ContinuousNavEnv``'s (``predictor``, ``max_low_level_steps``, ``angle_feat_size``, ...).
    """

    def __init__(self, world: HabitatWorld, encode: Callable[[np.ndarray], np.ndarray], *, rgb_sensor: str = "rgb",
                 **kwargs: Any) -> None:  # fmt: skip
        if kwargs.get("num_views", 12) != 12:
            raise ValueError("HabitatNavEnv renders the 12 horizon views (num_views=12)")
        super().__init__(world, None, **kwargs)  # type: ignore[arg-type]  # no stored features: they are rendered
        self.encode, self.rgb_sensor = encode, rgb_sensor

    def _panorama(self, el: Any) -> np.ndarray:
        return render_panorama(el.space, el.state, self.encode, self.rgb_sensor)


def render_panorama(space: HabitatSpace, state: AgentState, encode: Callable[[np.ndarray], np.ndarray],
                    rgb_sensor: str = "rgb") -> np.ndarray:  # fmt: skip
    """(12, D) features of 12 RGB views at headings 0, 30, ... 330 deg (absolute, as the stored panoramas) from the
    agent's camera position; the simulator's agent is put back where it was."""
    habitat_sim = require_habitat_sim()
    agent = space.sim.get_agent(0)
    saved = agent.get_state()
    images = []
    for k in range(12):
        pos, rot = agent_pose(state.x, state.y, space.floor_z[state.floor], k * math.pi / 6)
        new = habitat_sim.AgentState()
        new.position = np.asarray(pos, dtype=np.float32)
        new.rotation = habitat_sim.utils.common.quat_from_coeffs(rot)  # (x, y, z, w), as Habitat's files
        agent.set_state(new)
        images.append(np.asarray(space.sim.get_sensor_observations()[rgb_sensor])[..., :3])
    agent.set_state(saved)
    feats = np.asarray(encode(np.stack(images)), dtype=np.float32)
    if feats.ndim != 2 or feats.shape[0] != 12:
        raise ValueError(f"encode must map 12 RGB views to (12, D) features, got shape {feats.shape}")
    return feats
