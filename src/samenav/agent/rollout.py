"""Batched navigation rollouts of the DUET/SAME policy: teacher forcing, DAgger sampling, greedy evaluation.

One step: observations -> :class:`PanoramaInputs` -> ``policy.encode_panorama`` -> graph-memory update ->
:class:`NavInputs` -> ``policy.navigate`` -> an action over the map tokens (0 = stop, else a map node, possibly
far away: the environment teleports along the shortest path, backtracking included). Only the episodes still
navigating are encoded at a step (DUET pads finished ones along to the end): a trained agent's sampled rollouts
leave about a third of the batch's element-steps finished, and nothing else changes.

DUET behaviours mirrored (``map_nav_src/r2r/agent.py``, ``reverie/agent_obj.py``, ``soon/agent_obj.py``):
- CE on the fused logits with reduction "sum", divided by the batch size; finished episodes carry no label.
- Training rollouts end when the expert says stop (at the goal: DUET's forced stop at the reference end) or has
  no label left; a stop the policy chooses (or samples) elsewhere keeps the agent where it is for the next step,
  as in DUET. Evaluation rollouts end on the policy's stop. Every rollout also ends when no frontier node is left
  or at the last allowed step (the action of step ``max_steps - 1`` is replaced by stop).
- P(stop) is recorded at every visited node (overwritten on revisit); in evaluation the agent finally moves to
  the visited node with the highest one, and its object prediction is the one made at that node.
- Object grounding (REVERIE / SOON): CE of ``obj_logits`` against the target object at every step where the
  agent stands on a goal viewpoint that sees the target, in teacher and sample rollouts alike.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Literal, Protocol

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from samenav.agent.batching import ObservationBatch, batch_observations, text_inputs
from samenav.agent.expert import GOAL_SET_TASKS, IGNORE_INDEX, Expert, goal_viewpoints
from samenav.agent.graph_memory import GraphMemory
from samenav.models.inputs import (
    NavInputs,
    NavOutput,
    PanoramaInputs,
    PanoramaState,
    RoutingInfo,
    TextInputs,
    TextState,
)

if TYPE_CHECKING:
    from samenav.data.episode import Episode
    from samenav.sim.env import NavBatchEnv
    from samenav.sim.graph import NavGraph

Mode = Literal["teacher", "sample", "argmax"]
MODES: tuple[str, ...] = ("teacher", "sample", "argmax")

# REFERENCE §4 (R2R-CE: §5's high-level budget; ScaleVLN: R2R-style augmentation).
MAX_STEPS: Mapping[str, Mapping[str, int]] = MappingProxyType(
    {
        "train": MappingProxyType(
            {"r2r": 15, "reverie": 15, "cvdn": 15, "soon": 15, "scalevln": 15, "rxr_en": 20, "objnav": 20,
             "r2r_ce": 20}
        ),
        "eval": MappingProxyType(
            {"r2r": 15, "reverie": 15, "scalevln": 15, "soon": 20, "r2r_ce": 20, "rxr_en": 30, "cvdn": 30,
             "objnav": 30}
        ),
    }
)  # fmt: skip


class Policy(Protocol):
    """What a rollout needs from ``models.policy.SAMEPolicy``."""

    def encode_text(self, text: TextInputs) -> TextState: ...
    def encode_panorama(self, pano: PanoramaInputs) -> PanoramaState: ...
    def navigate(self, text: TextState, pano: PanoramaState, nav: NavInputs) -> NavOutput: ...
    def parameters(self) -> Iterator[torch.nn.Parameter]: ...


@dataclass
class RolloutOutput:
    """Losses (scalars, unweighted) and what the agent did, for metrics, submissions and routing statistics."""

    nav_loss: Tensor  # CE summed over steps and elements / batch size (0 in argmax mode)
    obj_loss: Tensor  # object-grounding CE, same normalisation (0 without objects or in argmax mode)
    balance_loss: Tensor  # MoE balance loss averaged over steps
    trajectories: list[list[list]]  # env.trajectories: [[vp, heading, elevation], ...] per element
    final_viewpoints: list[str]
    pred_obj_ids: list[str | None]  # predicted object at the final viewpoint (REVERIE / SOON), else None
    pred_obj_directions: list[tuple[float, float] | None]  # its absolute (heading, elevation) (SOON)
    routing: list[dict[str, RoutingInfo]]  # per step, detached; finished elements' rows are zeros
    routing_active: list[Tensor]  # per step, (B,) bool: elements still navigating at that step
    task_ids: Tensor  # (B,)
    num_steps: int
    num_labels: int  # labelled (element, step) pairs of the navigation loss


def max_steps_for(episodes: Sequence[Episode], train: bool) -> np.ndarray:
    """Per-element step budget (mixed-task batches keep each task's own)."""
    table = MAX_STEPS["train" if train else "eval"]
    return np.array([table[e.task] for e in episodes], dtype=np.int64)


def _detach(routing: Mapping[str, RoutingInfo], rows: np.ndarray, b_size: int) -> dict[str, RoutingInfo]:
    """Detached routing decisions scattered back to the whole batch (``rows`` were computed; the other rows are
    zeros, marked inactive by ``routing_active``), so that per-step statistics index elements, not rows."""
    index = torch.from_numpy(rows)

    def scatter(x: Tensor) -> Tensor:
        x = x.detach()
        if len(rows) == b_size:  # every episode still navigating: rows are elements already
            return x
        per_row = x.reshape(len(rows), -1, *x.shape[1:])  # (A, tokens, ...): tokens = 1 unless token routing
        out = per_row.new_zeros(b_size, *per_row.shape[1:])
        out[index.to(x.device)] = per_row
        return out.reshape(-1, *x.shape[1:])

    return {
        k: RoutingInfo(
            scatter(v.probs), scatter(v.topk_idx), scatter(v.topk_weight), None if v.mask is None else scatter(v.mask)
        )
        for k, v in routing.items()
    }


def _object_targets(batch: ObservationBatch, episodes: Sequence[Episode], width: int) -> np.ndarray:
    """Index of the target object among the current viewpoint's objects where it is a goal viewpoint, else ignore
    (row b of ``batch`` is ``episodes[b]``)."""
    targets = np.full(len(episodes), IGNORE_INDEX, dtype=np.int64)
    for b, ep in enumerate(episodes):
        if ep.obj_id is None or batch.viewpoints[b] not in ep.goal_vps:
            continue
        ids = batch.obj_ids[b]
        target = str(ep.obj_id)
        if target in ids and ids.index(target) < width:
            targets[b] = ids.index(target)
    return targets


def grounding_loss(obj_logits: Tensor, targets: np.ndarray) -> Tensor:
    """Summed CE of the rows that have a target object (``targets`` != ignore).

    A step whose rows have none still returns a zero connected to ``obj_logits``: the grounding head then gets a
    (zero) gradient wherever object tokens were scored. Otherwise a DDP rank whose shard of a mixed batch reached no
    target object would skip the head's gradient while the other rank all-reduces it, and both would wait forever.
    """
    rows = np.flatnonzero(targets != IGNORE_INDEX)
    if len(rows) == 0:
        return torch.where(obj_logits.isfinite(), obj_logits, 0.0).sum() * 0.0
    index = torch.from_numpy(rows).to(obj_logits.device)
    target = torch.from_numpy(targets[rows]).to(obj_logits.device)
    return F.cross_entropy(obj_logits.index_select(0, index), target, reduction="sum")


def rollout(
    policy: Policy,
    env: NavBatchEnv,
    episodes: Sequence[Episode],
    *,
    mode: Mode,
    max_steps: int | None = None,
    graphs: Mapping[str, NavGraph] | None = None,
    teacher: Literal["path", "spl"] | None = None,
    relocate_on_stop: bool | None = None,
    pano_hook: Callable[[PanoramaInputs], PanoramaInputs] | None = None,
    generator: torch.Generator | None = None,
    distances: Literal["map", "scan"] = "map",
    goal_set_tasks: frozenset[str] = GOAL_SET_TASKS,
) -> RolloutOutput:
    """Run one batch of episodes to the end.

    Args:
        mode: "teacher" takes the teacher action (CE on it), "sample" samples from softmax(fused logits) with CE
            against the "spl" expert (DAgger), "argmax" is greedy evaluation without labels (under no_grad).
        max_steps: step budget for every element; default per task from :data:`MAX_STEPS` (train / eval).
        graphs: scan -> NavGraph; default ``env.graphs``.
        teacher: labels "path" (follow the reference path) or "spl" (shortest detour to the goal); default
            "path" for teacher forcing, "spl" for sampling.
        relocate_on_stop: end at the visited node with the highest P(stop); default only in argmax mode (DUET does
            it in every mode, which changes training trajectories but no loss).
        pano_hook: applied to each step's :class:`PanoramaInputs` before encoding (e.g. feature dropout).
        generator: RNG of the sampled actions.
        distances: graph-memory distances, "map" (DUET) or "scan" (see :mod:`samenav.agent.graph_memory`).
    """
    if mode not in MODES:
        raise ValueError(f"unknown rollout mode {mode!r}; valid modes: {', '.join(MODES)}")
    if not episodes:
        raise ValueError("rollout needs at least one episode")
    train = mode != "argmax"
    teacher = teacher or ("path" if mode == "teacher" else "spl")
    if teacher not in ("path", "spl"):
        raise ValueError(f"teacher must be 'path' or 'spl', got {teacher!r}")
    relocate = (mode == "argmax") if relocate_on_stop is None else relocate_on_stop
    graphs = env.graphs if graphs is None else graphs
    device = next(iter(policy.parameters())).device
    b_size = len(episodes)
    scan_graphs = [graphs[e.scan] for e in episodes]
    limits = np.full(b_size, max_steps, dtype=np.int64) if max_steps else max_steps_for(episodes, train)
    paths = [e.path for e in episodes]

    grad = contextlib.nullcontext() if train else torch.no_grad()
    with grad:
        obs = env.reset(episodes)
        memory = GraphMemory(scan_graphs, distances=distances)
        expert = Expert(scan_graphs, [goal_viewpoints(e, goal_set_tasks) for e in episodes]) if train else None
        txt = text_inputs(episodes, device)
        text = policy.encode_text(txt)

        ended = np.zeros(b_size, dtype=bool)
        zero = torch.zeros((), device=device)
        nav_loss, obj_loss, balance = zero, zero, []
        num_labels = 0
        routing: list[dict[str, RoutingInfo]] = []
        routing_active: list[Tensor] = []
        grounding: list[dict[str, tuple[str, tuple[float, float] | None]]] = [{} for _ in episodes]
        final_vps = [e.start_vp for e in episodes]
        step = 0
        for step in range(int(limits.max())):
            # only the episodes still navigating are encoded (row i = element rows[i]); finished ones cost nothing
            active = ~ended
            rows = np.flatnonzero(active)
            every = len(rows) == b_size
            batch = batch_observations(obs if every else [obs[b] for b in rows.tolist()], device)
            inputs = pano_hook(batch.inputs) if pano_hook is not None else batch.inputs
            pano = policy.encode_panorama(inputs)
            memory.update(batch, pano, rows)
            step_text = text if every else text.select(torch.from_numpy(rows).to(device))
            out = policy.navigate(step_text, pano, memory.nav_inputs(batch, pano, rows))
            logits = out.fused_logits

            labels = None
            if expert is not None:
                labels = expert.follow_path(memory, paths, active) if teacher == "path" else expert.spl(memory, active)
                target = torch.from_numpy(labels[rows]).to(device)
                nav_loss = nav_loss + F.cross_entropy(logits, target, ignore_index=IGNORE_INDEX, reduction="sum")
                num_labels += int((labels != IGNORE_INDEX).sum())
                if out.obj_logits is not None:
                    obj_t = _object_targets(batch, [episodes[b] for b in rows.tolist()], out.obj_logits.shape[1])
                    obj_loss = obj_loss + grounding_loss(out.obj_logits, obj_t)

            probs = torch.softmax(logits.detach().float(), 1)
            if mode == "teacher":
                action = torch.from_numpy(np.maximum(labels[rows], 0)).to(device)  # no label (nothing left): stop
            elif mode == "sample":
                action = torch.multinomial(probs, 1, generator=generator).squeeze(1)
            else:
                action = probs.argmax(1)
            packed = [action.float(), probs[:, 0]]
            if out.obj_logits is not None:
                packed.append(out.obj_logits.detach().argmax(1).float())
            decoded = torch.stack(packed).cpu().numpy()  # the step's one device -> host transfer
            actions = np.zeros(b_size, dtype=np.int64)
            actions[rows] = decoded[0]
            stop_probs = np.zeros(b_size)
            stop_probs[rows] = decoded[1]
            memory.record_stop(stop_probs, active)
            if out.obj_logits is not None:
                _record_grounding(grounding, batch, memory, rows, decoded[2])

            balance.append(out.balance_loss)
            routing.append(_detach(out.routing, rows, b_size))
            routing_active.append(torch.from_numpy(active.copy()))

            # training: forced stop at the goal (or without a label); the policy's own stop elsewhere = stay (DUET)
            stop = actions == 0 if labels is None else (labels == 0) | (labels == IGNORE_INDEX)
            stop |= memory.no_frontier() | (step >= limits - 1)
            finishing = active & stop
            moving = active & ~stop
            moves = [memory.node_vp(b, a) if go else None for b, (a, go) in enumerate(zip(actions.tolist(), moving))]
            obs = env.step(moves)
            ended |= finishing
            for b in np.flatnonzero(finishing).tolist():
                final_vps[b] = memory.best_stop_vp(b) if relocate else obs[b].viewpoint
            if relocate and finishing.any():
                obs = env.step([final_vps[b] if finishing[b] and final_vps[b] != obs[b].viewpoint else None
                                for b in range(b_size)])  # fmt: skip
            if ended.all():
                break

    pred_ids: list[str | None] = []
    pred_dirs: list[tuple[float, float] | None] = []
    for b, vp in enumerate(final_vps):
        obj, direction = grounding[b].get(vp, (None, None))
        pred_ids.append(obj)
        pred_dirs.append(direction)
    return RolloutOutput(
        nav_loss=nav_loss / b_size,
        obj_loss=obj_loss / b_size,
        balance_loss=torch.stack(balance).mean() if balance else zero,
        trajectories=env.trajectories,
        final_viewpoints=final_vps,
        pred_obj_ids=pred_ids,
        pred_obj_directions=pred_dirs,
        routing=routing,
        routing_active=routing_active,
        task_ids=txt.task_ids,
        num_steps=step + 1,
        num_labels=num_labels,
    )


def _record_grounding(
    grounding: list[dict[str, tuple[str, tuple[float, float] | None]]],
    batch: ObservationBatch,
    memory: GraphMemory,
    rows: np.ndarray,
    best: np.ndarray,
) -> None:
    """Remember, per visited viewpoint, the object the policy grounded there (overwritten on revisit, as DUET);
    row i of ``batch`` / ``best`` is element ``rows[i]``."""
    current = memory.current_vps
    for i, b in enumerate(rows.tolist()):
        ids = batch.obj_ids[i]
        if not ids:
            continue
        j = int(best[i])
        if j >= len(ids):
            continue
        dirs = batch.obj_directions
        direction = None if dirs is None else (float(dirs[i, j, 0]), float(dirs[i, j, 1]))
        grounding[b][current[b]] = (ids[j], direction)


__all__ = ["MAX_STEPS", "MODES", "Policy", "RolloutOutput", "max_steps_for", "rollout"]
