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
from collections.abc import Callable, Collection, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, Protocol

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from samenav.agent.batching import ObservationBatch, batch_observations, device_tensor, text_inputs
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

    def scatter(x: Tensor) -> Tensor:
        x = x.detach()
        if len(rows) == b_size:  # every episode still navigating: rows are elements already
            return x
        per_row = x.reshape(len(rows), -1, *x.shape[1:])  # (A, tokens, ...): tokens = 1 unless token routing
        out = per_row.new_zeros(b_size, *per_row.shape[1:])
        out[device_tensor(rows, x.device)] = per_row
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
    index = device_tensor(rows, obj_logits.device)
    target = device_tensor(targets[rows], obj_logits.device)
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
    goal_set_tasks: Collection[str] = GOAL_SET_TASKS,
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
    plan = _plan(episodes, mode, max_steps, teacher, relocate_on_stop)
    with contextlib.nullcontext() if plan.train else torch.no_grad():
        run = _Run(policy, env, episodes, plan, env.graphs if graphs is None else graphs, distances, goal_set_tasks)
        for index in range(int(plan.limits.max())):
            step = run.observe(index, pano_hook)
            run.encode(step)
            run.navigate(step)
            run.supervise(step)
            run.choose_actions(step, generator)
            if run.step_env(step):
                break
        return run.finish()


@dataclass(frozen=True)
class _Plan:
    """What the arguments fix for the whole rollout (per element: ``(B,)`` arrays)."""

    modes: np.ndarray
    train: bool
    on_path: np.ndarray  # labels follow the reference path
    sampled: np.ndarray  # actions drawn from the policy (DAgger)
    relocate: bool
    limits: np.ndarray  # step budgets
    # the host reads the policy's outputs at every step (sampled or greedy actions, relocation); teacher-forced
    # training reads them once, after the last step
    decode_each_step: bool


def _plan(
    episodes: Sequence[Episode],
    mode: Mode | Sequence[Mode],
    max_steps: int | None,
    teacher: str | None,
    relocate_on_stop: bool | None,
) -> _Plan:
    """Check the arguments and fix each element's mode, labels and budget."""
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
    limits = np.full(b_size, max_steps, dtype=np.int64) if max_steps else max_steps_for(episodes, train)
    return _Plan(modes, train, on_path, sampled, relocate, limits,
                 decode_each_step=not train or bool(sampled.any()) or relocate)  # fmt: skip


@dataclass
class _Step:
    """One navigation step of the elements still navigating: row i of the batch / policy outputs is element
    ``rows[i]``; ``labels`` and ``actions`` are per element ``(B,)``."""

    index: int
    active: np.ndarray  # (B,) bool
    rows: np.ndarray
    batch: ObservationBatch
    inputs: PanoramaInputs
    pano: PanoramaState | None = None
    out: NavOutput | None = None
    labels: np.ndarray | None = None  # expert actions (training), IGNORE_INDEX where none
    actions: np.ndarray | None = None  # chosen map tokens (0 = stop)

    @property
    def every(self) -> bool:
        return len(self.rows) == len(self.active)


@dataclass
class _Pending:
    """A teacher-forced step's outputs left on the device until the rollout ends (see ``_Plan.decode_each_step``)."""

    index: int
    rows: np.ndarray
    values: Tensor  # (2 or 3, rows): P(stop), NaN flag, grounded object
    slots: np.ndarray  # the rows' current map nodes at that step
    obj_ids: list[list[str]]
    obj_directions: np.ndarray | None


class _Run:
    """A rollout between its steps: observations, graph memory, expert, the losses and records so far."""

    def __init__(
        self,
        policy: Policy,
        env: NavBatchEnv,
        episodes: Sequence[Episode],
        plan: _Plan,
        graphs: Mapping[str, NavGraph],
        distances: Literal["map", "scan"],
        goal_set_tasks: Collection[str],
    ) -> None:
        self.policy, self.env, self.episodes, self.plan = policy, env, episodes, plan
        self.b_size = b_size = len(episodes)
        self.device = device = next(iter(policy.parameters())).device
        scan_graphs = [graphs[e.scan] for e in episodes]
        self.paths = [e.path if p else () for e, p in zip(episodes, plan.on_path)]  # no path: the "spl" expert
        self.obs = env.reset(episodes)
        self.memory = GraphMemory(scan_graphs, distances=distances)
        goals = [goal_viewpoints(e, goal_set_tasks) for e in episodes]
        self.expert = Expert(scan_graphs, goals) if plan.train else None
        self.txt = text_inputs(episodes, device)
        self.text = policy.encode_text(self.txt)
        self.ended = np.zeros(b_size, dtype=bool)
        self.nav_losses = torch.zeros(b_size, device=device)
        self.obj_losses = torch.zeros(b_size, device=device)
        self.num_labels = 0
        self.num_steps = 0
        self.balance: list[Tensor] = []
        self.routing: list[dict[str, RoutingInfo]] = []
        self.routing_active: list[Tensor] = []
        self.grounding: list[dict[str, tuple[str, tuple[float, float] | None]]] = [{} for _ in episodes]
        self.final_vps = [e.start_vp for e in episodes]
        self.pending: list[_Pending] = []

    # -- one navigation step, in order -------------------------------------------------------------------------
    def observe(self, index: int, pano_hook: Callable[[PanoramaInputs], PanoramaInputs] | None) -> _Step:
        """The observations of the episodes still navigating as policy inputs (finished ones cost nothing)."""
        self.num_steps = index + 1
        active = ~self.ended
        rows = np.flatnonzero(active)
        obs = self.obs if len(rows) == self.b_size else [self.obs[b] for b in rows.tolist()]
        batch = batch_observations(obs, self.device)
        inputs = pano_hook(batch.inputs) if pano_hook is not None else batch.inputs
        return _Step(index, active, rows, batch, inputs)

    def encode(self, step: _Step) -> None:
        """Encode the panoramas and add the current nodes and candidates to the graph memory."""
        step.pano = self.policy.encode_panorama(step.inputs)
        self.memory.update(step.batch, step.pano, step.rows)

    def navigate(self, step: _Step) -> None:
        """The policy's scores over the map tokens (and objects) from the instruction, panorama and map."""
        text = self.text if step.every else self.text.select(device_tensor(step.rows, self.device))
        step.out = self.policy.navigate(text, step.pano, self.memory.nav_inputs(step.batch, step.pano, step.rows))

    def supervise(self, step: _Step) -> None:
        """Training: the expert's labels and the navigation / grounding CE of each element at this step."""
        if self.expert is None:
            return
        out, rows = step.out, step.rows
        row_index = device_tensor(rows, self.device)
        if self.plan.on_path.any():
            labels = self.expert.follow_path(self.memory, self.paths, step.active)
        else:
            labels = self.expert.spl(self.memory, step.active)
        target = device_tensor(labels[rows], self.device)
        ce = F.cross_entropy(out.fused_logits, target, ignore_index=IGNORE_INDEX, reduction="none")
        self.nav_losses = self.nav_losses.index_add(0, row_index, ce)
        self.num_labels += int((labels != IGNORE_INDEX).sum())
        if out.obj_logits is not None:
            obj_t = _object_targets(step.batch, [self.episodes[b] for b in rows.tolist()], out.obj_logits.shape[1])
            self.obj_losses = self.obj_losses.index_add(0, row_index, grounding_loss(out.obj_logits, obj_t))
        step.labels = labels

    def choose_actions(self, step: _Step, generator: torch.Generator | None) -> None:
        """Teacher: the expert's label (none left: stop); sample: a draw from softmax(fused logits) over the row's
        own map width; argmax: the best token. P(stop), NaN flags and grounded objects are recorded with them."""
        out, rows = step.out, step.rows
        probs = torch.softmax(out.fused_logits.detach().float(), 1)
        packed = [probs[:, 0], probs.isnan().any(1).float()]
        if out.obj_logits is not None:
            packed.append(out.obj_logits.detach().argmax(1).float())
        step.actions = np.zeros(self.b_size, dtype=np.int64)
        if not self.plan.decode_each_step:  # teacher forcing: no device -> host transfer at this step
            step.actions[rows] = np.maximum(step.labels[rows], 0)
            self.pending.append(_Pending(step.index, rows, torch.stack(packed), self.memory.cur[rows].copy(),
                                         step.batch.obj_ids, step.batch.obj_directions))  # fmt: skip
            return
        if step.labels is None:
            action = probs.argmax(1)
        else:
            action = device_tensor(np.maximum(step.labels[rows], 0), self.device)
            draw = np.flatnonzero(self.plan.sampled[rows])
            if len(draw):  # over the sampled rows' own width: their draws ignore the other rows' padding
                draw_t = device_tensor(draw, self.device)
                width = 1 + int(self.memory.num_nodes[rows[draw]].max())
                drawn = probs[draw_t, :width]
                # a NaN row (exploded weights) would stop multinomial without naming its episode: it draws from a
                # stand-in and the NaN flag decoded below names it
                drawn = torch.where(drawn.isnan().any(1, keepdim=True), 1.0, drawn)
                action[draw_t] = torch.multinomial(drawn, 1, generator=generator).squeeze(1)
        decoded = torch.stack([action.float(), *packed]).cpu().numpy()  # the step's one device -> host transfer
        step.actions[rows] = decoded[0]
        self._decoded(step.index, rows, decoded[1:], self.memory.cur[rows], step.batch.obj_ids,
                      step.batch.obj_directions)  # fmt: skip

    def step_env(self, step: _Step) -> bool:
        """Record the step's routing, then move the elements that go on and end the others; True when all ended.

        Training: forced stop at the goal (or without a label); the policy's own stop elsewhere = stay (DUET).
        """
        out, active, actions, labels = step.out, step.active, step.actions, step.labels
        self.balance.append(out.balance_loss)
        self.routing.append(_detach(out.routing, step.rows, self.b_size))
        self.routing_active.append(torch.from_numpy(active.copy()))
        memory = self.memory
        stop = actions == 0 if labels is None else (labels == 0) | (labels == IGNORE_INDEX)
        stop |= memory.no_frontier() | (step.index >= self.plan.limits - 1)
        finishing = active & stop
        moving = active & ~stop
        moves = [memory.node_vp(b, a) if go else None for b, (a, go) in enumerate(zip(actions.tolist(), moving))]
        obs = self.env.step(moves)
        self.ended |= finishing
        relocate = self.plan.relocate
        for b in np.flatnonzero(finishing).tolist():
            self.final_vps[b] = memory.best_stop_vp(b) if relocate else obs[b].viewpoint
        if relocate and finishing.any():
            obs = self.env.step([self.final_vps[b] if finishing[b] and self.final_vps[b] != obs[b].viewpoint else None
                                 for b in range(self.b_size)])  # fmt: skip
        self.obs = obs
        return bool(self.ended.all())

    # -- records ---------------------------------------------------------------------------------------------
    def _decoded(
        self,
        index: int,
        rows: np.ndarray,
        values: np.ndarray,
        slots: np.ndarray,
        obj_ids: list[list[str]],
        obj_directions: np.ndarray | None,
    ) -> None:
        """Host side of a step's outputs: NaN check, P(stop) at each row's node, the object grounded there."""
        if values[1].any():  # NaN logits (exploded weights): an argmax over them means nothing
            _non_finite(self.episodes, rows[values[1] > 0], index)
        self.memory.record_stop(values[0], rows, slots)
        if len(values) > 2:
            _record_grounding(self.grounding, self.memory, rows, slots, obj_ids, obj_directions, values[2])

    def finish(self) -> RolloutOutput:
        """Decode the teacher-forced steps' outputs (one transfer), then the final viewpoints' object predictions."""
        if self.pending:
            flat = torch.cat([p.values.reshape(-1) for p in self.pending]).cpu().numpy()
            start = 0
            for p in self.pending:
                size = p.values.numel()
                values = flat[start : start + size].reshape(p.values.shape)
                start += size
                self._decoded(p.index, p.rows, values, p.slots, p.obj_ids, p.obj_directions)
        pred_ids: list[str | None] = []
        pred_dirs: list[tuple[float, float] | None] = []
        for b, vp in enumerate(self.final_vps):
            obj, direction = self.grounding[b].get(vp, (None, None))
            pred_ids.append(obj)
            pred_dirs.append(direction)
        return RolloutOutput(
            nav_losses=self.nav_losses,
            obj_losses=self.obj_losses,
            balance_loss=torch.stack(self.balance).mean() if self.balance else torch.zeros((), device=self.device),
            trajectories=self.env.trajectories,
            final_viewpoints=self.final_vps,
            pred_obj_ids=pred_ids,
            pred_obj_directions=pred_dirs,
            routing=self.routing,
            routing_active=self.routing_active,
            task_ids=self.txt.task_ids,
            num_steps=self.num_steps,
            num_labels=self.num_labels,
        )


def _record_grounding(
    grounding: list[dict[str, tuple[str, tuple[float, float] | None]]],
    memory: GraphMemory,
    rows: np.ndarray,
    slots: np.ndarray,
    obj_ids: list[list[str]],
    obj_directions: np.ndarray | None,
    best: np.ndarray,
) -> None:
    """Remember, per visited viewpoint, the object the policy grounded there (overwritten on revisit, as DUET);
    row i of ``obj_ids`` / ``best`` is element ``rows[i]``, standing on its map node ``slots[i]``."""
    for i, b in enumerate(rows.tolist()):
        ids = obj_ids[i]
        if not ids:
            continue
        j = int(best[i])
        if j >= len(ids):
            continue
        direction = None if obj_directions is None else (float(obj_directions[i, j, 0]), float(obj_directions[i, j, 1]))
        grounding[b][memory.node_vps[b][int(slots[i])]] = (ids[j], direction)


__all__ = ["MAX_STEPS", "MODES", "Policy", "RolloutOutput", "max_steps_for", "rollout"]
