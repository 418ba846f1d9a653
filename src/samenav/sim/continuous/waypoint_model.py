"""A learned candidate waypoint predictor, trained as in Hong et al. (CVPR 2022, discrete-to-continuous VLN).

Hong et al. predict, from the RGB-D panorama of 12 views, a heat map over 120 headings (3 deg) x 12 distances
(0.25 m .. 3 m) whose targets are Gaussian-smoothed peaks at the navigable viewpoints around the agent (its
neighbours on the MP3D graph), then keep up to 5 peaks by non-maximum suppression. Here the panorama is what the
continuous env observes: the ray-cast free-space depth per heading bin (``HouseSpace.depth``, what a depth camera
measures) and the stored horizon view features of the viewpoint the agent sees (``ContinuousNavEnv``'s
observation). The network is a small circular 1D CNN over the heading bins (rotation-equivariant by
construction: a turned agent sees a rolled panorama and predicts a rolled heat map); each bin reads its depth and
a projection of the view that contains it. Training positions are the viewpoints of the *training* houses and
jittered free points around them; the targets are the viewpoints of the same floor within reach (0.75 .. 3 m) to
which the straight way is clear.

Waypoint metrics (Hong et al.'s Table 1), per position, on the NMS peaks (stairs excluded): |Delta| (predicted
minus target count), %Open (peaks the agent can reach in a straight line: ``waypoints.free_cells``), d_C (Chamfer)
and d_H (Hausdorff) distances between predicted and target points.

A checkpoint (``LearnedPredictor.save``) carries its observation size (heading and distance bins, distance step,
feature dimension, views, depth cap); loading it for another is a named error, never a silent reshape.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from samenav.sim.continuous.space import HouseSpace
from samenav.sim.continuous.waypoints import FINE, Waypoint, WaypointConfig, free_cells, nms, waypoints_from_heat

__all__ = [
    "CHECKPOINT_FORMAT",
    "LearnedPredictor",
    "ModelConfig",
    "ObservationSize",
    "TargetConfig",
    "WaypointNet",
    "navigable_targets",
    "observe",
    "target_heatmap",
    "waypoint_metrics",
]

CHECKPOINT_FORMAT = "samenav.waypoints/1"
NUM_VIEWS = 12  # the horizon views of the stored panorama (the paper's 12-view RGB-D rig)


@dataclass(frozen=True)
class ObservationSize:
    """What the network reads and writes; a checkpoint is only valid for the size it was trained on."""

    num_angles: int = 120
    num_distances: int = 12
    distance_step: float = 0.25
    feature_dim: int = 512
    num_views: int = NUM_VIEWS
    max_depth: float = 10.0

    @classmethod
    def of(cls, cfg: WaypointConfig, feature_dim: int) -> ObservationSize:
        return cls(cfg.num_angles, cfg.num_distances, cfg.distance_step, int(feature_dim), NUM_VIEWS, cfg.max_depth)


@dataclass(frozen=True)
class ModelConfig:
    channels: int = 32
    layers: int = 5  # dilations 1, 2, 4, ...: with kernel 5, five layers see the whole circle of 120 bins
    kernel: int = 5
    view_channels: int = 16


@dataclass(frozen=True)
class TargetConfig:
    """Heat-map targets: a Gaussian (in bins) around each navigable viewpoint, the maximum where they overlap."""

    sigma_angle: float = 3.0  # bins (9 deg)
    sigma_distance: float = 1.0  # bins (0.25 m)
    min_distance: float = 0.75  # metres: nearer viewpoints are where the agent is (the env's merge radius)


class WaypointNet(nn.Module):
    """(depth (B, A), views (B, V, D)) -> heat-map logits (B, A, K)."""

    def __init__(self, size: ObservationSize, model: ModelConfig = ModelConfig()) -> None:
        super().__init__()
        self.size, self.model = size, model
        self.view_proj = nn.Sequential(nn.LayerNorm(size.feature_dim), nn.Linear(size.feature_dim, model.view_channels))
        self.inp = nn.Conv1d(2 + model.view_channels, model.channels, 1)
        self.blocks = nn.ModuleList(
            nn.Conv1d(model.channels, model.channels, model.kernel, padding=(model.kernel // 2) * 2**i,
                      dilation=2**i, padding_mode="circular")
            for i in range(model.layers)
        )
        self.norms = nn.ModuleList(nn.GroupNorm(1, model.channels) for _ in range(model.layers))
        self.head = nn.Conv1d(model.channels, size.num_distances, 1)
        bins = np.arange(size.num_angles)
        view_of_bin = np.floor(bins * size.num_views / size.num_angles + 0.5).astype(np.int64) % size.num_views
        self.register_buffer("view_of_bin", torch.as_tensor(view_of_bin), persistent=False)

    def forward(self, depth: torch.Tensor, views: torch.Tensor) -> torch.Tensor:
        d = depth.clamp(max=self.size.max_depth)
        near = 1.0 - d.clamp(max=3.0) / 3.0
        v = self.view_proj(views)[:, self.view_of_bin]  # (B, A, Cv): each bin reads the view containing it
        x = torch.cat([(d / self.size.max_depth)[..., None], near[..., None], v], -1).transpose(1, 2)
        x = self.inp(x)
        for conv, norm in zip(self.blocks, self.norms):
            x = x + conv(torch.nn.functional.gelu(norm(x)))
        return self.head(x).transpose(1, 2)  # (B, A, K)


# -- observations and targets ---------------------------------------------------------------------------------------


def observe(
    space: HouseSpace, views: Any, floor: int, xy: np.ndarray, cfg: WaypointConfig
) -> tuple[np.ndarray, np.ndarray]:
    """(depth (A,), horizon views (12, D)) at ``xy``: what the continuous env's agent observes there."""
    xy = np.asarray(xy, dtype=np.float64).reshape(2)
    angles = np.arange(cfg.num_angles) * (2 * math.pi / cfg.num_angles)
    depth = space.depth(floor, xy, angles, cfg.max_depth)
    vp = space.vp_ids[space.nearest_viewpoint(floor, xy)]
    return depth, horizon(views[space.scan, vp])


def horizon(panorama: np.ndarray) -> np.ndarray:
    """The 12 horizon views of a stored 36-view panorama (a 12-view one as it is)."""
    panorama = np.asarray(panorama, dtype=np.float32)
    return panorama[NUM_VIEWS : 2 * NUM_VIEWS] if len(panorama) == 3 * NUM_VIEWS else panorama


def navigable_targets(space: HouseSpace, floor: int, xy: np.ndarray, cfg: WaypointConfig,
                      target: TargetConfig = TargetConfig()) -> np.ndarray:  # fmt: skip
    """(T, 2) viewpoints of ``floor`` within ``min_distance`` .. the heat map's reach whose straight way keeps the
    predictor's ``path_clearance`` from walls (checked every 5 cm): where a waypoint should be proposed."""
    xy = np.asarray(xy, dtype=np.float64).reshape(2)
    reach = cfg.num_distances * cfg.distance_step
    idx = np.flatnonzero(space.vp_floor == floor)
    pts = space.vp_xy[idx]
    d = np.linalg.norm(pts - xy[None], axis=1)
    pts, d = pts[(d >= target.min_distance) & (d <= reach)], d[(d >= target.min_distance) & (d <= reach)]
    if not len(pts):
        return np.zeros((0, 2))
    pts = pts[space.line_of_sight(floor, np.repeat(xy[None], len(pts), 0), pts)]
    if not len(pts):
        return np.zeros((0, 2))
    need = min(cfg.path_clearance, float(space.clearance_fast(floor, xy[None])[0]) - 0.02)
    keep = []
    for p in pts:
        n = max(2, int(np.ceil(np.linalg.norm(p - xy) / FINE)) + 1)
        line = xy[None] + np.linspace(0.0, 1.0, n)[1:, None] * (p - xy)[None]
        keep.append(bool((space.clearance_fast(floor, line) >= need).all()))
    return pts[np.asarray(keep, dtype=bool)]


def _polar(xy: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    off = pts - xy[None]
    return np.arctan2(off[:, 0], off[:, 1]) % (2 * math.pi), np.linalg.norm(off, axis=1)


def target_heatmap(xy: np.ndarray, targets: np.ndarray, cfg: WaypointConfig,
                   target: TargetConfig = TargetConfig()) -> np.ndarray:  # fmt: skip
    """(A, K) Gaussian-smoothed target heat (peak 1 at each target's bin; zero without targets)."""
    heat = np.zeros((cfg.num_angles, cfg.num_distances))
    if not len(targets):
        return heat
    headings, dists = _polar(np.asarray(xy, dtype=np.float64).reshape(2), targets)
    a_t = headings / (2 * math.pi / cfg.num_angles)  # fractional angle bin
    k_t = dists / cfg.distance_step - 1.0  # fractional distance bin (bin k is at (k + 1) * step)
    a = np.arange(cfg.num_angles)[:, None, None]
    k = np.arange(cfg.num_distances)[None, :, None]
    da = (a - a_t[None, None, :] + cfg.num_angles / 2) % cfg.num_angles - cfg.num_angles / 2
    g = np.exp(-(da**2) / (2 * target.sigma_angle**2) - (k - k_t[None, None, :]) ** 2 / (2 * target.sigma_distance**2))
    return g.max(axis=2)


# -- metrics ------------------------------------------------------------------------------------------------------


def waypoint_metrics(cells: Sequence[tuple[int, int]], xy: np.ndarray, targets: np.ndarray, free: np.ndarray,
                     cfg: WaypointConfig) -> dict[str, float]:  # fmt: skip
    """One position's |Delta|, %Open (as a 0..1 fraction), d_C and d_H of predicted cells against target points
    (d_C / d_H are NaN where either side is empty: there is nothing to match)."""
    xy = np.asarray(xy, dtype=np.float64).reshape(2)
    step = 2 * math.pi / cfg.num_angles
    pred = np.array([[xy[0] + (k + 1) * cfg.distance_step * math.sin(a * step),
                      xy[1] + (k + 1) * cfg.distance_step * math.cos(a * step)] for a, k in cells]).reshape(-1, 2)
    out = {"delta": float(len(cells) - len(targets)), "num_pred": float(len(cells)), "num_target": float(len(targets)),
           "open": float(np.mean([free[a, k] for a, k in cells])) if cells else math.nan}  # fmt: skip
    if len(pred) and len(targets):
        d = np.linalg.norm(pred[:, None] - targets[None], axis=-1)
        out["chamfer"] = float(0.5 * (d.min(0).mean() + d.min(1).mean()))
        out["hausdorff"] = float(max(d.min(0).max(), d.min(1).max()))
    else:
        out["chamfer"] = out["hausdorff"] = math.nan
    return out


def mean_metrics(rows: Sequence[Mapping[str, float]]) -> dict[str, float]:
    """Means over positions (%Open weighted by predictions, as Hong et al. count it; |Delta| of absolute values)."""
    if not rows:
        return {}
    num_pred = sum(r["num_pred"] for r in rows)
    open_count = sum(r["open"] * r["num_pred"] for r in rows if r["num_pred"])

    def nanmean(key: str) -> float:
        vals = [r[key] for r in rows if not math.isnan(r[key])]
        return float(np.mean(vals)) if vals else math.nan

    return {"abs_delta": float(np.mean([abs(r["delta"]) for r in rows])), "open": 100.0 * open_count / max(num_pred, 1),
            "chamfer": nanmean("chamfer"), "hausdorff": nanmean("hausdorff"),
            "waypoints": float(np.mean([r["num_pred"] for r in rows])),
            "targets": float(np.mean([r["num_target"] for r in rows])), "positions": float(len(rows))}  # fmt: skip


# -- the predictor ------------------------------------------------------------------------------------------------


class LearnedPredictor:
    """The trained network behind the env's predictor interface (``predict(space, floor, xy, views)``)."""

    name = "learned"

    def __init__(self, net: WaypointNet, cfg: WaypointConfig | None = None) -> None:
        self.net = net.eval()
        self.size = net.size
        self.cfg = cfg or WaypointConfig()
        mine = ObservationSize.of(self.cfg, self.size.feature_dim)
        if mine != self.size:
            raise ValueError(f"waypoint config {self.cfg} does not match the network's observation size {self.size}")

    @torch.no_grad()
    def heat(self, space: HouseSpace, floor: int, xy: np.ndarray, views: np.ndarray | None) -> np.ndarray:
        """(A, K) heat in [0, 1]: the softmax over all cells, divided by its peak (NMS thresholds relative heat)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(2)
        if views is None:
            raise ValueError("the learned waypoint predictor reads the panorama's view features; got views=None")
        angles = np.arange(self.cfg.num_angles) * (2 * math.pi / self.cfg.num_angles)
        depth = space.depth(floor, xy, angles, self.cfg.max_depth)
        feats = horizon(views)
        if feats.shape != (self.size.num_views, self.size.feature_dim):
            raise ValueError(f"the learned waypoint predictor expects {self.size.num_views} views of "
                             f"{self.size.feature_dim} features, got {feats.shape}")  # fmt: skip
        logits = self.net(torch.tensor(depth, dtype=torch.float32)[None], torch.tensor(feats)[None])[0]
        prob = torch.softmax(logits.flatten(), 0).reshape(logits.shape)
        return (prob / prob.max()).double().numpy()

    def predict(self, space: HouseSpace, floor: int, xy: np.ndarray, views: np.ndarray | None) -> list[Waypoint]:
        return waypoints_from_heat(space, floor, xy, self.heat(space, floor, xy, views), self.cfg)

    def save(self, path: str | Path) -> Path:
        from samenav.atomic import write_atomically

        state = {"format": CHECKPOINT_FORMAT, "observation": asdict(self.size), "model": asdict(self.net.model),
                 "state_dict": self.net.state_dict()}  # fmt: skip
        return write_atomically(path, lambda f: torch.save(state, f))

    @classmethod
    def load(cls, path: str | Path, *, feature_dim: int | None = None, cfg: WaypointConfig | None = None,
             map_location: str = "cpu") -> LearnedPredictor:  # fmt: skip
        """A saved predictor; ``feature_dim`` / ``cfg`` are the observation it will get: another size than the
        checkpoint's is an error naming the fields."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"waypoint checkpoint {path} not found")
        state = torch.load(path, map_location=map_location, weights_only=True)
        if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"{path}: not a waypoint predictor checkpoint (expected format {CHECKPOINT_FORMAT!r})")
        size = ObservationSize(**{f.name: state["observation"][f.name] for f in fields(ObservationSize)})
        cfg = cfg or WaypointConfig()
        wanted = ObservationSize.of(cfg, size.feature_dim if feature_dim is None else feature_dim)
        diff = [f.name for f in fields(ObservationSize) if getattr(size, f.name) != getattr(wanted, f.name)]
        if diff:
            pairs = ", ".join(f"{k}: checkpoint {getattr(size, k)} vs observation {getattr(wanted, k)}" for k in diff)
            raise ValueError(f"{path}: waypoint checkpoint for another observation size ({pairs})")
        net = WaypointNet(size, ModelConfig(**state["model"]))
        net.load_state_dict(state["state_dict"])
        return cls(net, cfg)


def predictor_metrics(predictor: Any, spaces: Sequence[HouseSpace], views: Any, positions: Sequence[np.ndarray],
                      cfg: WaypointConfig, target: TargetConfig = TargetConfig()) -> dict[str, float]:  # fmt: skip
    """Waypoint metrics of ``predictor`` (anything with ``heat(space, floor, xy, views)``) at ``positions``:
    rows of (space index, floor, x, y)."""
    rows = []
    for s, floor, x, y in positions:
        space, xy = spaces[int(s)], np.array([x, y], dtype=np.float64)
        floor = int(floor)
        vp = space.vp_ids[space.nearest_viewpoint(floor, xy)]
        heat = predictor.heat(space, floor, xy, views[space.scan, vp])
        free, _ = free_cells(space, floor, xy, cfg)
        rows.append(waypoint_metrics(nms(heat, cfg), xy, navigable_targets(space, floor, xy, cfg, target), free, cfg))
    return mean_metrics(rows)


def sample_positions(spaces: Sequence[HouseSpace], jitter: int, radius: float, seed: int) -> np.ndarray:
    """(N, 4) rows (space index, floor, x, y): every viewpoint's floor point and ``jitter`` free points within
    ``radius`` of it (seeded; a point inside a wall's margin is redrawn, up to 10 tries)."""
    rng = np.random.default_rng([seed, 5])
    rows = []
    for s, space in enumerate(spaces):
        for v in range(len(space.vp_ids)):
            floor, xy = int(space.vp_floor[v]), space.vp_xy[v]
            rows.append((s, floor, float(xy[0]), float(xy[1])))
            for _ in range(jitter):
                for _try in range(10):
                    r, h = radius * math.sqrt(rng.random()), 2 * math.pi * rng.random()
                    p = xy + r * np.array([math.sin(h), math.cos(h)])
                    if space.is_free(floor, float(p[0]), float(p[1])) and space.clearance(floor, p[None])[0] >= 0.2:
                        rows.append((s, floor, float(p[0]), float(p[1])))
                        break
    return np.array(rows, dtype=np.float64).reshape(-1, 4)


def training_arrays(spaces: Sequence[HouseSpace], views: Any, positions: np.ndarray, cfg: WaypointConfig,
                    target: TargetConfig = TargetConfig()) -> dict[str, np.ndarray]:  # fmt: skip
    """depth (N, A), views (N, 12, D), target (N, A, K) and has_target (N,) at ``positions``."""
    depth, feats, heat, has = [], [], [], []
    for s, floor, x, y in positions:
        space, xy = spaces[int(s)], np.array([x, y], dtype=np.float64)
        d, v = observe(space, views, int(floor), xy, cfg)
        t = navigable_targets(space, int(floor), xy, cfg, target)
        depth.append(d)
        feats.append(v)
        heat.append(target_heatmap(xy, t, cfg, target))
        has.append(len(t) > 0)
    return {"depth": np.asarray(depth, np.float32), "views": np.asarray(feats, np.float32),
            "target": np.asarray(heat, np.float32), "has_target": np.asarray(has, bool)}  # fmt: skip


def heatmap_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Cross-entropy of the softmax over all (angle, distance) cells against the normalised target heat map."""
    flat = logits.flatten(1)
    q = target.flatten(1)
    q = q / q.sum(1, keepdim=True).clamp(min=1e-9)
    return -(q * torch.log_softmax(flat, 1)).sum(1).mean()
