"""The LightningModule: DAgger / imitation / sample-only training of the SAME policy, argmax validation.

One training step = one batch of Episodes (one task, or mixed) run as up to two rollouts in the batched env:
teacher forcing along the reference path (weight ``algo.teacher_weight``, 0.2 for DAgger) and a rollout that
samples its actions with "spl" expert labels (``algo.sample_weight``, 1.0). Both see the same weights, so they run
as one rollout of two copies of the batch (one mode per copy), which on the CPU costs far less than two. Per
rollout the loss is navigation CE + ``algo.obj_weight`` x object-grounding CE, each over its own copy; the MoE
balance loss of the joint rollout (both copies' routing decisions, averaged over its steps; ``moe.balance_reduction``
says how routers and steps combine, ``samenav.models.moe.balance_objective``) is added with ``balance_coef``
(paper: L = L_DAgger + lambda L_balance).

Determinism: every training step reseeds torch / numpy / random from (seed, global step, rank), so a step's
dropout masks and sampled actions do not depend on what ran before it (validation, a restart). Together with the
step-derived batch schedule and the optimizer state in the checkpoint this makes ``ckpt_path=last`` continue
exactly as the uninterrupted run would. The one exception is a learning rate on the wall clock
(``lr_schedule.clock=time``): a resumed run continues the saved clock, but its rates follow its own timing.

The environment comes from the datamodule (``NavResources``), see ``samenav.data.datamodule``.
"""

from __future__ import annotations

import logging
import math
import random
from collections import defaultdict
from collections.abc import Mapping, Sequence
from typing import Any

import lightning as L
import numpy as np
import torch
from hydra.utils import instantiate
from lightning.pytorch.callbacks import Timer
from omegaconf import DictConfig, OmegaConf

from samenav.data.episode import Episode
from samenav.errors import NonFiniteGradientError, NonFiniteLossError, NonFiniteProbabilityError
from samenav.models.config import build_policy
from samenav.models.moe import balance_objective
from samenav.train.evaluate import continuous_world_for, policy_predictions, score_split
from samenav.train.results import SCORE_METRIC, selection_score
from samenav.train.routing_stats import RoutingStats
from samenav.train.schedule import budget_used, timer_of

log = logging.getLogger(__name__)


def _plain(cfg: Any) -> Any:
    """Resolved plain containers (checkpoints must not hold interpolations into a config they no longer have)."""
    if isinstance(cfg, DictConfig):
        return OmegaConf.to_container(cfg, resolve=True)
    return dict(cfg) if isinstance(cfg, Mapping) else cfg


def step_seed(seed: int, step: int, rank: int) -> int:
    return int(np.random.SeedSequence([int(seed), int(step), int(rank)]).generate_state(1)[0])


def init_policy(policy: torch.nn.Module, path: str, source: str) -> Any:
    """Load ``init_from`` into ``policy``; a missing, unreadable or unfitting file is one clear error (exit 2)."""
    from samenav.errors import CheckpointMismatchError, CheckpointNotFoundError
    from samenav.models.weights import CheckpointShapeError, load_checkpoint

    try:
        report = load_checkpoint(policy, path, source=source)
    except FileNotFoundError as err:
        raise CheckpointNotFoundError(f"init_from={path}: {err}") from None
    except CheckpointShapeError as err:
        raise CheckpointMismatchError(f"init_from={path}: {err}") from None
    except ValueError as err:
        raise CheckpointMismatchError(f"init_from={path} (init_source={source}): {err}") from None
    log.info("initialised from %s: %s", path, report.summary())
    return report


class NavLightningModule(L.LightningModule):
    """SAME policy + training algorithm.

    Args:
        model: the ``model`` config node (``_target_`` SAMEPolicy and its sizes).
        moe: the ``moe`` config node (routing, position, experts, top-k, balance_coef).
        algo: ``teacher_weight``, ``sample_weight``, ``obj_weight`` (``conf/algo``).
        optim: the optimizer node (``conf/optim``), a ``_partial_`` taking the parameters: AdamW ``lr``,
            ``weight_decay``, ``betas``.
        lr_schedule: the schedule node (``conf/lr_schedule``), a ``_partial_`` of
            :func:`samenav.train.schedule.schedule_factor`; ``None``: a constant rate.
        tasks: per-task settings (``conf/task``): ``max_steps_train``, ``max_steps_eval``.
        seed: the run's seed (per-step reseeding).
        init_from: optional checkpoint to initialise the policy from: a samenav policy file (``samenav.convert``), a
            samenav training ``.ckpt``, or a DUET / ScaleVLN / SAME checkpoint.
        init_source: its format: ``auto`` (read from the file), ``samenav`` (either samenav kind), ``duet``,
            ``scalevln``, ``same``; a named format must agree with the file.
    """

    def __init__(
        self,
        model: Mapping[str, Any],
        moe: Mapping[str, Any] | None,
        algo: Mapping[str, Any],
        optim: Mapping[str, Any],
        tasks: Mapping[str, Mapping[str, Any]],
        seed: int = 0,
        init_from: str | None = None,
        init_source: str = "auto",
        lr_schedule: Mapping[str, Any] | None = None,
    ) -> None:
        super().__init__()
        model, moe, algo, optim, lr_schedule, tasks = map(_plain, (model, moe, algo, optim, lr_schedule, tasks))
        self.save_hyperparameters({"model": model, "moe": moe, "algo": algo, "optim": optim,
                                   "lr_schedule": lr_schedule, "tasks": tasks, "seed": int(seed)})  # fmt: skip
        self.policy = build_policy(model, moe)
        self.init_report = None  # what init_from loaded (LoadReport), for the log and the tests
        if init_from:
            self.init_report = init_policy(self.policy, str(init_from), init_source)
        self.algo = {"teacher_weight": 0.2, "sample_weight": 1.0, "obj_weight": 1.0, **algo}
        if self.algo["teacher_weight"] <= 0 and self.algo["sample_weight"] <= 0:
            raise ValueError("algo: teacher_weight and sample_weight cannot both be 0")
        self.balance_coef = float((moe or {}).get("balance_coef", 0.0))
        self.task_cfg = tasks
        self.seed = int(seed)
        self.last_batch: dict[str, Any] = {}
        self._val_preds: dict[int, list[dict[str, Any]]] = defaultdict(list)
        self.routing_train = RoutingStats()
        self.routing_val = RoutingStats()
        self._time_clock = False  # optim.schedule.clock=time: the rate follows the share of max_time used
        self._budget_used = 0.0

    # -- helpers ---------------------------------------------------------------------------------------------
    @property
    def resources(self) -> Any:
        return self.trainer.datamodule.resources

    def max_steps(self, task: str, train: bool) -> int | None:
        cfg = self.task_cfg.get(task, {})
        value = cfg.get("max_steps_train" if train else "max_steps_eval")
        return None if value is None else int(value)

    def _budget(self, episodes: Sequence[Episode], train: bool) -> int | None:
        """One task: its configured budget; a mixed batch: None, i.e. each element keeps its task's default."""
        tasks = {ep.task for ep in episodes}
        return self.max_steps(next(iter(tasks)), train) if len(tasks) == 1 else None

    # -- training --------------------------------------------------------------------------------------------
    def on_train_batch_start(self, batch: Any, batch_idx: int) -> None:
        if self._time_clock:  # rank 0's clock for every rank: the ranks' rates must not drift apart
            self._budget_used = float(self.trainer.strategy.broadcast(budget_used(self._timer()), src=0))
        s = step_seed(self.seed, self.global_step, self.global_rank)
        torch.manual_seed(s)
        np.random.seed(s % 2**32)
        random.seed(s)

    def training_step(self, batch: list[Episode], batch_idx: int) -> torch.Tensor:
        from samenav.agent.rollout import rollout

        tasks = sorted({ep.task for ep in batch})
        task = tasks[0] if len(tasks) == 1 else "mix"
        env = self.resources.env(batch[0].task)
        budget = self._budget(batch, train=True)
        n = len(batch)
        groups = [(mode, w) for mode, w in (("teacher", self.algo["teacher_weight"]),
                                            ("sample", self.algo["sample_weight"])) if w > 0]  # fmt: skip
        instr_ids = [ep.instr_id for ep in batch]
        self.last_batch = {"step": self.global_step, "task": task, "instr_ids": instr_ids}
        # both DAgger rollouts as one batch of len(groups) * n elements (samenav.agent.rollout)
        try:
            out = rollout(self.policy, env, list(batch) * len(groups), mode=[m for m, _ in groups for _ in batch],
                          max_steps=budget, graphs=self.resources.graphs)  # fmt: skip
        except NonFiniteProbabilityError as err:  # exploded weights: name the training step and task too
            raise NonFiniteProbabilityError(err.what, self.global_step, task, err.instr_ids, err.detail) from None
        loss = torch.zeros((), device=self.device)
        parts: dict[str, float] = {}
        for i, (mode, weight) in enumerate(groups):
            nav, obj = out.losses(slice(i * n, (i + 1) * n))
            loss = loss + weight * (nav + self.algo["obj_weight"] * obj)
            parts[f"{mode}_nav"] = float(nav.detach())
            parts[f"{mode}_obj"] = float(obj.detach())
        self.routing_train.add(out.routing, out.routing_active, out.task_ids)
        balance = balance_objective(out.balance_loss, out.num_steps, len(groups), n,
                                    self.policy.moe_config.balance_reduction)
        loss = loss + self.balance_coef * balance
        parts["balance"] = float(balance.detach())
        self.last_batch["parts"] = parts
        value = float(loss.detach())
        if not math.isfinite(value):  # before backward / the optimizer step: the last checkpoint stays good
            raise NonFiniteLossError(self.global_step, task, value, parts, instr_ids)
        self.log("train/loss", loss.detach(), prog_bar=True, batch_size=n)
        self.log("train/lr", self.trainer.optimizers[0].param_groups[0]["lr"], batch_size=n)
        for name, value in parts.items():
            self.log(f"train/{name}", value, batch_size=n)
        if task != "mix":
            self.log(f"train/{task}/loss", loss.detach(), batch_size=n)
        return loss

    def on_before_optimizer_step(self, optimizer: torch.optim.Optimizer) -> None:
        """A finite loss can still give inf / NaN gradients (an overflow in backward); stop before the optimizer
        (and clipping, which would turn them into NaN weights) touches the weights."""
        grads = [p.grad for p in self.policy.parameters() if p.grad is not None]
        if not grads or bool(torch.stack([torch.isfinite(g).all() for g in grads]).all()):  # one host sync
            return
        bad = [name for name, p in self.policy.named_parameters()
               if p.grad is not None and not bool(torch.isfinite(p.grad).all())]  # fmt: skip
        info = self.last_batch
        raise NonFiniteGradientError("gradient", self.global_step, info.get("task"), info.get("instr_ids", ()),
                                     f"({len(bad)} tensors: {', '.join(bad[:3])}{' ...' if len(bad) > 3 else ''})")

    def configure_optimizers(self) -> Any:
        """The ``optim`` partial over :meth:`optimized_parameters`, and ``LambdaLR`` over the ``lr_schedule``
        partial completed with the trainer's budgets (none for a constant rate)."""
        optimizer = instantiate(self.hparams["optim"])(self.optimized_parameters())
        schedule = self.hparams["lr_schedule"]
        if schedule is None:
            return optimizer
        factor = instantiate(schedule)(max_steps=self.trainer.max_steps, timer=self._timer(),
                                       used=lambda: self._budget_used)  # fmt: skip
        if factor is None:
            return optimizer
        self._time_clock = schedule.get("clock", "steps") == "time"
        scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, factor)
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": scheduler, "interval": "step"}}

    def optimized_parameters(self) -> Any:
        """What AdamW updates: the policy (a subclass with heads of its own adds them)."""
        return self.policy.parameters()

    def _timer(self) -> Timer | None:
        return timer_of(self.trainer)

    # -- validation ------------------------------------------------------------------------------------------
    def on_validation_epoch_start(self) -> None:
        self._val_preds.clear()
        self.routing_val = RoutingStats()

    def validation_step(self, batch: list[Episode], batch_idx: int, dataloader_idx: int = 0) -> None:
        task = batch[0].task
        preds = policy_predictions(
            self.policy,
            self.resources.env(task),
            batch,
            max_steps=self.max_steps(task, train=False),
            graphs=self.resources.graphs,
            routing=None if self.trainer.sanity_checking else self.routing_val,
        )
        self._val_preds[dataloader_idx].extend(preds)

    def _gather(self, obj: Any) -> list[Any]:
        if self.trainer.world_size == 1 or not torch.distributed.is_initialized():
            return [obj]
        out: list[Any] = [None] * self.trainer.world_size
        torch.distributed.all_gather_object(out, obj)
        return out

    def on_validation_epoch_end(self) -> None:
        if self.trainer.sanity_checking:
            return
        dm = self.trainer.datamodule
        gathered = self._gather(dict(self._val_preds))
        stats = self._gather(self.routing_val)
        merged = RoutingStats()
        for s in stats:
            merged.merge(s)
        self.routing_val = merged
        per_split: dict[str, dict[str, float]] = defaultdict(dict)
        for i, (split, task, episodes) in enumerate(dm.val_sets):
            preds = [p for part in gathered for p in part.get(i, [])]
            world = continuous_world_for(self.resources, task)
            flat, nspl = score_split(split, task, episodes, preds, self.resources.graphs, world)
            for key, value in flat.items():
                if not key.endswith(("/num_episodes", "/missing")):
                    self.log(key, value, rank_zero_only=False, sync_dist=False)
            if nspl is not None:  # continuous tasks are zero-shot: not part of checkpoint selection
                per_split[split][task] = nspl
                self.log(f"{split}/{task}/nspl", nspl)
        for split, per_task in per_split.items():
            self.log(f"{split}/{SCORE_METRIC}", selection_score(per_task), prog_bar=split == "val_unseen")
        self._val_preds.clear()


__all__ = ["NavLightningModule", "init_policy", "step_seed"]
