"""Batched navigation rollouts of the DUET/SAME policy: teacher forcing, DAgger sampling, greedy evaluation.

One step: observations -> :class:`PanoramaInputs` -> ``policy.encode_panorama`` -> graph-memory update ->
:class:`NavInputs` -> ``policy.navigate`` -> an action over the map tokens (0 = stop, else a map node, possibly
far away: the environment teleports along the shortest path, backtracking included). Only the episodes still
navigating are encoded at a step (DUET pads finished ones along to the end): a trained agent's sampled rollouts
leave about a third of the batch's element-steps finished, and nothing else changes.

DUET behaviours mirrored (``map_nav_src/r2r/agent.py``, ``reverie/agent_obj.py``, ``soon/agent_obj.py``):
- CE on the fused logits with reduction "sum", divided by the batch size; finished episodes carry no label.
- DAgger's two rollouts (teacher forcing, then sampling with expert labels) see the same weights, so one rollout
  can run both: ``mode`` takes one mode per element and the losses come per element
  (:meth:`RolloutOutput.losses` of a slice). Each op then works on one batch of 2B instead of two of B, which on
  the CPU costs far less than twice (small models are bound by per-op overhead).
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
from samenav.tasks import MAX_STEPS

if TYPE_CHECKING:
    from samenav.data.episode import Episode
    from samenav.sim.env import NavBatchEnv
    from samenav.sim.graph import NavGraph

Mode = Literal["teacher", "sample", "argmax"]
MODES: tuple[str, ...] = ("teacher", "sample", "argmax")

# MAX_STEPS["train" | "eval"][task]: the step budgets of the task registry (``TaskSpec.max_steps_train`` / ``_eval``).


class Policy(Protocol):
    """What a rollout needs from ``models.policy.SAMEPolicy``."""

    def encode_text(self, text: TextInputs) -> TextState: ...
    def encode_panorama(self, pano: PanoramaInputs) -> PanoramaState: ...
    def navigate(self, text: TextState, pano: PanoramaState, nav: NavInputs) -> NavOutput: ...
    def parameters(self) -> Iterator[torch.nn.Parameter]: ...


@dataclass
class RolloutOutput:
    """Losses (unweighted) and what the agent did, for metrics, submissions and routing statistics."""

    nav_losses: Tensor  # (B,) navigation CE of each element summed over its steps (0 in argmax mode)
    obj_losses: Tensor  # (B,) object-grounding CE, the same way (0 without objects or in argmax mode)
    balance_loss: Tensor  # MoE balance loss averaged over steps (over all elements of the step)
    trajectories: list[list[list]]  # env.trajectories: [[vp, heading, elevation], ...] per element
    final_viewpoints: list[str]
    pred_obj_ids: list[str | None]  # predicted object at the final viewpoint (REVERIE / SOON), else None
    pred_obj_directions: list[tuple[float, float] | None]  # its absolute (heading, elevation) (SOON)
    routing: list[dict[str, RoutingInfo]]  # per step, detached; finished elements' rows are zeros
    routing_active: list[Tensor]  # per step, (B,) bool: elements still navigating at that step
    task_ids: Tensor  # (B,)
    num_steps: int
    num_labels: int  # labelled (element, step) pairs of the navigation loss

    def losses(self, part: slice = slice(None)) -> tuple[Tensor, Tensor]:
        """(navigation, grounding) CE of the elements in ``part``, summed over steps and divided by their number
        (DUET's reduction "sum" / batch size)."""
        nav, obj = self.nav_losses[part], self.obj_losses[part]
        return nav.sum() / len(nav), obj.sum() / len(obj)

    @property
    def nav_loss(self) -> Tensor:
        return self.losses()[0]

    @property
    def obj_loss(self) -> Tensor:
        return self.losses()[1]


def max_steps_for(episodes: Sequence[Episode], train: bool) -> np.ndarray:
    """Per-element step budget from the task registry (mixed-task batches keep each task's own)."""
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
    """(rows,) CE of each row that has a target object (``targets`` != ignore), 0 for the others.

    Every row stays connected to ``obj_logits`` (the rows without a target by a zero): the grounding head then
    gets a (zero) gradient wherever object tokens were scored. Otherwise a DDP rank whose shard of a mixed batch
    reached no target object would skip the head's gradient while the other rank all-reduces it, and both would
    wait forever.
    """
    losses = torch.where(obj_logits.isfinite(), obj_logits, 0.0).sum(1) * 0.0
    rows = np.flatnonzero(targets != IGNORE_INDEX)
    if len(rows) == 0:
        return losses
    index = torch.from_numpy(rows).to(obj_logits.device)
    target = torch.from_numpy(targets[rows]).to(obj_logits.device)
    return losses.index_add(0, index, F.cross_entropy(obj_logits.index_select(0, index), target, reduction="none"))


def _non_finite(episodes: Sequence[Episode], rows: np.ndarray, step: int) -> None:
    from samenav.errors import NonFiniteProbabilityError

    raise NonFiniteProbabilityError("action probabilities", None, None, [episodes[int(b)].instr_id for b in rows],
                                    f"(navigation step {step})")


def rollout(
    policy: Policy,
    env: NavBatchEnv,
    episodes: Sequence[Episode],
    *,
    mode: Mode | Sequence[Mode],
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
            against the "spl" expert (DAgger), "argmax" is greedy evaluation without labels (under no_grad); one
            mode for the batch, or one per element ("teacher" and "sample" elements mixed: both DAgger rollouts
            in one).
        max_steps: step budget for every element; default per task from :data:`MAX_STEPS` (train / eval).
        graphs: scan -> NavGraph; default ``env.graphs``.
        teacher: labels "path" (follow the reference path) or "spl" (shortest detour to the goal) for every
            element; default "path" for teacher-forced elements, "spl" for sampled ones.
        relocate_on_stop: end at the visited node with the highest P(stop); default only in argmax mode (DUET does
            it in every mode, which changes training trajectories but no loss).
        pano_hook: applied to each step's :class:`PanoramaInputs` before encoding (e.g. feature dropout).
        generator: RNG of the sampled actions.
        distances: graph-memory distances, "map" (DUET) or "scan" (see :mod:`samenav.agent.graph_memory`).
    """
    if not episodes:
        raise ValueError("rollout needs at least one episode")
    b_size = len(episodes)
    modes = np.array([mode] * b_size if isinstance(mode, str) else list(mode), dtype=object)
    if len(modes) != b_size:
        raise ValueError(f"rollout got {len(modes)} modes for {b_size} episodes")
    for m in set(modes.tolist()) - set(MODES):
        raise ValueError(f"unknown rollout mode {m!r}; valid modes: {', '.join(MODES)}")
    evaluating = modes == "argmax"
    if evaluating.any() and not evaluating.all():
        raise ValueError("argmax (evaluation) elements cannot share a rollout with teacher / sample ones")
    train = not evaluating.any()
    if teacher not in (None, "path", "spl"):
        raise ValueError(f"teacher must be 'path' or 'spl', got {teacher!r}")
    on_path = modes == "teacher" if teacher is None else np.full(b_size, teacher == "path")
    sampled = modes == "sample"
    relocate = not train if relocate_on_stop is None else relocate_on_stop
    graphs = env.graphs if graphs is None else graphs
    device = next(iter(policy.parameters())).device
    scan_graphs = [graphs[e.scan] for e in episodes]
    limits = np.full(b_size, max_steps, dtype=np.int64) if max_steps else max_steps_for(episodes, train)
    paths = [e.path if p else () for e, p in zip(episodes, on_path)]  # no path: the "spl" expert

    grad = contextlib.nullcontext() if train else torch.no_grad()
    with grad:
        obs = env.reset(episodes)
        memory = GraphMemory(scan_graphs, distances=distances)
        expert = Expert(scan_graphs, [goal_viewpoints(e, goal_set_tasks) for e in episodes]) if train else None
        txt = text_inputs(episodes, device)
        text = policy.encode_text(txt)

        ended = np.zeros(b_size, dtype=bool)
        zero = torch.zeros((), device=device)
        nav_losses, obj_losses = torch.zeros(b_size, device=device), torch.zeros(b_size, device=device)
        balance = []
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
                row_index = torch.from_numpy(rows).to(device)
                labels = expert.follow_path(memory, paths, active) if on_path.any() else expert.spl(memory, active)
                target = torch.from_numpy(labels[rows]).to(device)
                ce = F.cross_entropy(logits, target, ignore_index=IGNORE_INDEX, reduction="none")
                nav_losses = nav_losses.index_add(0, row_index, ce)
                num_labels += int((labels != IGNORE_INDEX).sum())
                if out.obj_logits is not None:
                    obj_t = _object_targets(batch, [episodes[b] for b in rows.tolist()], out.obj_logits.shape[1])
                    obj_losses = obj_losses.index_add(0, row_index, grounding_loss(out.obj_logits, obj_t))

            probs = torch.softmax(logits.detach().float(), 1)
            if labels is None:
                action = probs.argmax(1)
            else:
                action = torch.from_numpy(np.maximum(labels[rows], 0)).to(device)  # no label (nothing left): stop
                draw = np.flatnonzero(sampled[rows])
                if len(draw):  # over the sampled rows' own width: their draws ignore the other rows' padding
                    draw_t = torch.from_numpy(draw).to(device)
                    width = 1 + int(memory.num_nodes[rows[draw]].max())
                    drawn = probs[draw_t, :width]
                    if bool(drawn.isnan().any()):  # multinomial would fail without naming the episode
                        _non_finite(episodes, rows[draw[drawn.isnan().any(1).cpu().numpy()]], step)
                    action[draw_t] = torch.multinomial(drawn, 1, generator=generator).squeeze(1)
            packed = [action.float(), probs[:, 0], probs.isnan().any(1).float()]
            if out.obj_logits is not None:
                packed.append(out.obj_logits.detach().argmax(1).float())
            decoded = torch.stack(packed).cpu().numpy()  # the step's one device -> host transfer
            if decoded[2].any():  # NaN logits (exploded weights): an argmax over them means nothing
                _non_finite(episodes, rows[decoded[2] > 0], step)
            actions = np.zeros(b_size, dtype=np.int64)
            actions[rows] = decoded[0]
            stop_probs = np.zeros(b_size)
            stop_probs[rows] = decoded[1]
            memory.record_stop(stop_probs, active)
            if out.obj_logits is not None:
                _record_grounding(grounding, batch, memory, rows, decoded[3])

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
        nav_losses=nav_losses,
        obj_losses=obj_losses,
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
