"""The pretraining LightningModule: one proxy task per step on one batch of a pretraining source.

It extends :class:`samenav.train.module.NavLightningModule` (policy construction, ``init_from``, per-step reseeding
for exact resume, the learning-rate schedules, the datamodule's environment) with the pretraining heads and the
proxy tasks. Each step draws its task from ``proxy.tasks`` (mix ratios, DUET's task sampling) among those the batch
can run, with a generator derived from (seed, step, rank) like every other random choice of a step. Validation
scores every task on the held-out training-house episodes; ``heldout/score`` (the mean top-1 accuracy over sources
and tasks, in percent) picks the best checkpoint.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch

from samenav.errors import NonFiniteLossError
from samenav.pretrain.heads import PretrainHeads
from samenav.pretrain.tasks import SAP_ENDS, check_tasks, draw_task, run_task, tasks_for
from samenav.train.module import NavLightningModule, _plain

SCORE_KEY = "heldout/score"


class PretrainLightningModule(NavLightningModule):
    """Args: ``model`` / ``optim`` / ``lr_schedule`` / ``seed`` / ``init_from`` as for training; ``proxy``:
    ``tasks`` (mix ratios), ``mlm_mask_rate``, ``mrc_mask_rate``, ``sap_ends``; ``mrc_classes``: the number of MRC
    classes (None: no MRC)."""

    def __init__(self, model: Mapping[str, Any], optim: Mapping[str, Any], proxy: Mapping[str, Any], seed: int = 0,
                 mrc_classes: int | None = None, init_from: str | None = None, init_source: str = "auto",
                 lr_schedule: Mapping[str, Any] | None = None) -> None:  # fmt: skip
        super().__init__(model=model, moe=None, algo={}, optim=optim, tasks={}, seed=seed, init_from=init_from,
                         init_source=init_source, lr_schedule=lr_schedule)  # fmt: skip
        proxy = _plain(proxy)
        self.tasks = check_tasks(proxy.get("tasks") or {})
        if "mrc" in self.tasks and not mrc_classes:
            raise ValueError("proxy.tasks has mrc but the data has no view class targets (data.mrc_targets)")
        self.proxy = {"mlm_mask_rate": 0.15, "mrc_mask_rate": 0.15, "sap_ends": list(SAP_ENDS), **proxy,
                      "tasks": self.tasks}
        self.save_hyperparameters({**self.hparams, "proxy": self.proxy, "mrc_classes": mrc_classes})
        m = _plain(model)
        self.heads = PretrainHeads(
            self.policy, mlm="mlm" in self.tasks, mrc_classes=mrc_classes if "mrc" in self.tasks else None,
            num_heads=int(m.get("num_heads", 12)), ffn_size=int(m.get("ffn_size", 3072)),
            dropout=float(m.get("dropout", 0.1)), attn_dropout=float(m.get("attn_dropout", 0.1)),
            eps=float(m.get("layer_norm_eps", 1e-12)),
        )  # fmt: skip
        self._heldout: dict[tuple[str, str], list[float]] = {}  # (source, task) -> [loss sum, count, correct]

    # -- one task on one batch -------------------------------------------------------------------------------
    def _run(self, task: str, batch: list[Any], rng: np.random.Generator) -> Any:
        dm = self.trainer.datamodule
        return run_task(task, self.policy, self.heads, self.resources.env(batch[0].task), batch, rng,
                        graphs=self.resources.graphs, view_classes=dm.view_classes if task == "mrc" else None,
                        mlm_mask_rate=float(self.proxy["mlm_mask_rate"]),
                        mrc_mask_rate=float(self.proxy["mrc_mask_rate"]),
                        sap_ends=tuple(self.proxy["sap_ends"]), mrc_obj_mask_rate=self._obj_rate,
                        object_classes=dm.object_classes if task == "mrc" and self._obj_rate else None)  # fmt: skip

    @property
    def _obj_rate(self) -> float | None:
        """``proxy.mrc_obj_mask_rate``: MRC masks the read panorama's objects too (absent: views only)."""
        rate = self.proxy.get("mrc_obj_mask_rate")
        return None if rate is None else float(rate)

    def batch_tasks(self, batch: list[Any]) -> dict[str, float]:
        have_mrc = self.heads.mrc is not None and self.trainer.datamodule.view_classes is not None
        return tasks_for({ep.task for ep in batch}, self.tasks, have_mrc)

    def training_step(self, batch: list[Any], batch_idx: int) -> torch.Tensor:
        rng = np.random.default_rng([self.seed, self.global_step, self.global_rank, 1])
        sources = sorted({ep.task for ep in batch})
        source = sources[0] if len(sources) == 1 else "mix"
        choices = self.batch_tasks(batch)
        if not choices:
            raise ValueError(f"no proxy task of {sorted(self.tasks)} applies to a {source} batch")
        task = draw_task(choices, rng)
        result = self._run(task, batch, rng)
        # every parameter gets a (zero) gradient each step: the heads a task does not use must not stall DDP
        loss = result.loss + sum(p.sum() for p in self.parameters()) * 0.0
        value = float(loss.detach())
        if not math.isfinite(value):
            raise NonFiniteLossError(self.global_step, f"{source}/{task}", value)
        n = len(batch)
        self.last_batch = {"step": self.global_step, "task": f"{source}/{task}", "parts": {task: value}}
        self.log("train/loss", loss.detach(), prog_bar=True, batch_size=n)
        self.log("train/lr", self.trainer.optimizers[0].param_groups[0]["lr"], batch_size=n)
        self.log(f"train/{task}/loss", loss.detach(), batch_size=n)
        self.log(f"train/{task}/acc", 100.0 * result.correct / max(result.count, 1), batch_size=n)
        return loss

    def optimized_parameters(self) -> Any:
        """The policy and the proxy-task heads (the optimizer and schedule are training's: ``optim``,
        ``lr_schedule``)."""
        return self.parameters()

    # -- held-out validation ---------------------------------------------------------------------------------
    def on_validation_epoch_start(self) -> None:
        self._heldout.clear()

    def validation_step(self, batch: list[Any], batch_idx: int, dataloader_idx: int = 0) -> None:
        source = batch[0].task
        for k, task in enumerate(sorted(self.batch_tasks(batch))):
            rng = np.random.default_rng([self.seed, dataloader_idx, batch_idx, k, 2])  # the same masks every time
            result = self._run(task, batch, rng)
            acc = self._heldout.setdefault((source, task), [0.0, 0, 0])
            acc[0] += float(result.loss_sum)
            acc[1] += result.count
            acc[2] += result.correct

    def on_validation_epoch_end(self) -> None:
        if self.trainer.sanity_checking:
            return
        totals: dict[tuple[str, str], list[float]] = {}
        for part in self._gather(dict(self._heldout)):
            for key, (loss, count, correct) in part.items():
                t = totals.setdefault(key, [0.0, 0, 0])
                t[0] += loss
                t[1] += count
                t[2] += correct
        accs = []
        for (source, task), (loss, count, correct) in sorted(totals.items()):
            if not count:
                continue
            acc = 100.0 * correct / count
            accs.append(acc)
            self.log(f"heldout/{source}/{task}/loss", loss / count, rank_zero_only=False, sync_dist=False)
            self.log(f"heldout/{source}/{task}/acc", acc, rank_zero_only=False, sync_dist=False)
        if accs:
            self.log(SCORE_KEY, float(np.mean(accs)), prog_bar=True, rank_zero_only=False, sync_dist=False)
        self._heldout.clear()


__all__ = ["SCORE_KEY", "PretrainLightningModule"]
