"""``python -m samenav.train.waypoints [KEY=VALUE ...]`` — train the learned waypoint predictor.

Trains ``waypoint_model.WaypointNet`` on the training houses of a generated world (``world.preset`` /
``world.seed``, generated on first use like the training command's), a fixed number of steps with Lightning
(CSV logger), then measures it beside the ray-cast predictor on the held-out houses (val_unseen and test): the
waypoint metrics (|Delta|, %Open, d_C, d_H) and, with ``evaluate.r2r_ce=true``, R2R-CE SR / SPL / nDTW of the
privileged reference follower and of a seeded random waypoint choice with each predictor (the same policies,
only the candidates differ). Writes ``waypoints.pt`` (``LearnedPredictor.load``), ``metrics.json`` and
``checkpoints/last.ckpt`` into the run folder (``outputs/waypoints/runs/<time>``).

A command over the simulator's networks, the world and the run life cycle, so it lives with training, above the
layers it uses (the network itself stays in ``samenav.sim.continuous``).

Examples::

    python -m samenav.train.waypoints                       # tiny world, 400 steps, minutes on a CPU
    python -m samenav.train.waypoints world.preset=small max_steps=2000
"""

from __future__ import annotations

import json
import logging
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from samenav.cli import hydra_command
from samenav.sim.continuous.waypoint_model import (
    LearnedPredictor,
    ModelConfig,
    ObservationSize,
    TargetConfig,
    WaypointNet,
    heatmap_loss,
    predictor_metrics,
    sample_positions,
    training_arrays,
)
from samenav.sim.continuous.waypoints import RayCastPredictor, WaypointConfig

log = logging.getLogger(__name__)

HELD_OUT = ("val_unseen", "test")  # house splits the predictor never sees in training
WEIGHTS_FILE = "waypoints.pt"


class WaypointModule(L.LightningModule):
    def __init__(self, size: ObservationSize, model: ModelConfig, lr: float, weight_decay: float) -> None:
        super().__init__()
        self.net = WaypointNet(size, model)
        self.lr, self.weight_decay = lr, weight_decay

    def training_step(self, batch: Sequence[torch.Tensor], batch_idx: int) -> torch.Tensor:
        depth, views, target = batch
        loss = heatmap_loss(self.net(depth, views), target)
        self.log("train/loss", loss, on_step=True, prog_bar=False)
        return loss

    def validation_step(self, batch: Sequence[torch.Tensor], batch_idx: int) -> None:
        depth, views, target = batch
        self.log("val/loss", heatmap_loss(self.net(depth, views), target), on_epoch=True, batch_size=len(depth))

    def configure_optimizers(self) -> torch.optim.Optimizer:
        return torch.optim.AdamW(self.parameters(), lr=self.lr, weight_decay=self.weight_decay)


def _dataset(arrays: dict[str, np.ndarray]) -> torch.utils.data.TensorDataset:
    keep = arrays["has_target"]  # a position with no viewpoint in reach has no target heat map to learn
    return torch.utils.data.TensorDataset(*(torch.as_tensor(arrays[k][keep]) for k in ("depth", "views", "target")))


def _houses(root: Path) -> dict[str, list[str]]:
    from samenav.world.build import read_manifest

    return {split: list(scans) for split, scans in read_manifest(root)["houses"].items()}


def r2r_ce_comparison(root: Path, predictors: dict[str, Any], max_episodes: int, seed: int) -> dict[str, Any]:
    """R2R-CE metrics of the reference follower and of a random waypoint choice with each predictor, on the
    held-out houses' val_unseen and test episodes."""
    from samenav.data.layout import DataLayout
    from samenav.data.readers import read_episodes
    from samenav.metrics.continuous import evaluate_continuous
    from samenav.sim.continuous.env import ContinuousNavEnv
    from samenav.sim.continuous.oracle import follow_reference, random_waypoints
    from samenav.sim.features import FeatureStore
    from samenav.sim.graph import Connectivity
    from samenav.world.source import continuous_world

    layout = DataLayout(root)
    graphs = Connectivity.load(layout.connectivity)
    episodes = [e for s in ("val_unseen", "test") for e in read_episodes("r2r_ce", s, layout, graphs=graphs)]
    episodes = episodes[: int(max_episodes)]
    world = continuous_world(root, graphs)
    views = FeatureStore(layout.path("view_features"))
    out: dict[str, Any] = {"episodes": len(episodes)}
    for name, predictor in predictors.items():
        env = ContinuousNavEnv(world, views, predictor=predictor)
        for policy in ("reference_follower", "random"):
            rng = np.random.default_rng([seed, 13])
            start, entries = time.perf_counter(), []
            for lo in range(0, len(episodes), 8):
                batch = episodes[lo : lo + 8]
                entries += follow_reference(env, batch) if policy == "reference_follower" else \
                    random_waypoints(env, batch, rng)  # fmt: skip
            metrics = evaluate_continuous(episodes, entries, world)
            out[f"{name}/{policy}"] = {k: round(float(metrics[k]), 2) for k in ("sr", "spl", "ndtw", "ne")}
            out[f"{name}/{policy}"]["episodes_per_s"] = round(len(episodes) / (time.perf_counter() - start), 2)
    views.close()
    return out


def train_waypoints(cfg: DictConfig) -> dict[str, Any]:
    from samenav.atomic import atomic_write_json
    from samenav.errors import ConfigError
    from samenav.sim.features import FeatureStore
    from samenav.world.source import continuous_world, ensure_world

    if int(cfg.max_steps) < 1 or int(cfg.batch_size) < 1:
        raise ConfigError(f"max_steps and batch_size must be >= 1, got {cfg.max_steps} and {cfg.batch_size}")
    out_dir = Path(cfg.paths.output_dir)
    if cfg.get("torch_threads"):
        torch.set_num_threads(int(cfg.torch_threads))
    L.seed_everything(int(cfg.seed), workers=True, verbose=False)
    root = ensure_world(Path(cfg.world.dir), str(cfg.world.preset), int(cfg.world.seed))
    houses = _houses(root)
    world = continuous_world(root)
    from samenav.data.layout import DataLayout

    views = FeatureStore(DataLayout(root).path("view_features"))
    wcfg = WaypointConfig()
    target = TargetConfig(**OmegaConf.to_container(cfg.target, resolve=True))  # type: ignore[arg-type]
    model = ModelConfig(**OmegaConf.to_container(cfg.model, resolve=True))  # type: ignore[arg-type]
    train_spaces = [world.space(s) for s in houses["train"]]
    held_spaces = [world.space(s) for split in HELD_OUT for s in houses.get(split, [])]
    world.MAX_SPACES = len(train_spaces) + len(held_spaces)  # keep them all: positions index into these lists
    t0 = time.perf_counter()
    train_pos = sample_positions(train_spaces, int(cfg.samples.jitter_per_viewpoint), float(cfg.samples.jitter_radius),
                                 int(cfg.seed))  # fmt: skip
    held_pos = sample_positions(held_spaces, int(cfg.samples.jitter_per_viewpoint), float(cfg.samples.jitter_radius),
                                int(cfg.seed) + 1)  # fmt: skip
    train = training_arrays(train_spaces, views, train_pos, wcfg, target)
    held = training_arrays(held_spaces, views, held_pos, wcfg, target)
    log.info("waypoint samples: %d train positions (%d houses), %d held-out (%d houses), %.1f s", len(train_pos),
             len(train_spaces), len(held_pos), len(held_spaces), time.perf_counter() - t0)  # fmt: skip
    size = ObservationSize.of(wcfg, views.feature_dim)
    module = WaypointModule(size, model, float(cfg.optim.lr), float(cfg.optim.weight_decay))
    gen = torch.Generator().manual_seed(int(cfg.seed))
    loader = torch.utils.data.DataLoader(_dataset(train), batch_size=int(cfg.batch_size), shuffle=True, generator=gen,
                                         drop_last=False)  # fmt: skip
    val_loader = torch.utils.data.DataLoader(_dataset(held), batch_size=256)
    from lightning.pytorch.loggers import CSVLogger

    trainer = L.Trainer(max_steps=int(cfg.max_steps), logger=CSVLogger(str(out_dir), name="csv", version=""),
                        default_root_dir=str(out_dir), **OmegaConf.to_container(cfg.trainer, resolve=True))  # fmt: skip
    trainer.fit(module, loader, val_loader)
    trainer.save_checkpoint(out_dir / "checkpoints" / "last.ckpt")
    learned = LearnedPredictor(module.net.cpu().eval(), wcfg)
    learned.save(out_dir / WEIGHTS_FILE)
    predictors = {"raycast": RayCastPredictor(wcfg), "learned": learned}
    with torch.no_grad():  # the held-out loss of the final weights (validation runs only at epoch ends)
        losses = [float(heatmap_loss(learned.net(d, v), t)) * len(d) for d, v, t in val_loader]
    metrics: dict[str, Any] = {"held_out_houses": len(held_spaces), "train_positions": len(train_pos),
                               "held_out_loss": round(sum(losses) / max(len(val_loader.dataset), 1), 4)}  # fmt: skip
    for name, predictor in predictors.items():
        metrics[f"waypoints/{name}"] = {k: round(v, 4) for k, v in
                                        predictor_metrics(predictor, held_spaces, views, held_pos, wcfg,
                                                          target).items()}  # fmt: skip
    views.close()
    if cfg.evaluate.r2r_ce:
        metrics["r2r_ce"] = r2r_ce_comparison(root, predictors, int(cfg.evaluate.max_episodes), int(cfg.seed))
    atomic_write_json(out_dir / "metrics.json", metrics)
    log.info("waypoint predictor metrics (held-out houses):\n%s", json.dumps(metrics, indent=2))
    print(json.dumps(metrics, indent=2))
    return metrics


def _main(cfg: DictConfig) -> int:
    from samenav.train.run import run_command

    return run_command(train_waypoints, cfg)


if __name__ == "__main__":
    hydra_command("waypoints", _main)()
    sys.exit(0)
