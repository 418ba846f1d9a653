"""The proxy tasks (MLM, MRC, SAP, OG) on one batch of episodes, run through the policy's public calls.

DUET precomputes each trajectory's map and encodes it in one pass; here the batch walks its reference paths in the
navigation environment with the graph memory the agent uses, encoding one panorama per step
(``policy.encode_panorama`` -> ``GraphMemory.update``), so the map, its position features and the expert labels
are the ones fine-tuning sees. Each element stops at its *readout step* (the end of its walk) and the task
reads the model there:

* ``sap``: DUET's single-step action prediction. The walk ends at the path end (label: stop), at an earlier path
  viewpoint (label: the next one, ``Expert.follow_path``) or, having taken the shortest way to a viewpoint off the
  path, there (label: the "spl" expert's way toward the goal), in the shares ``sap_ends`` (DUET: 0.2 / 0.4 / 0.4).
  ``policy.navigate`` gives the global, local and fused logits; the local label is the candidate view of the
  labelled node; the loss is the sum of the three cross-entropies (DUET).
* ``mrc``: the path end; views of that panorama are masked at ``mrc_mask_rate`` (features zeroed) and the local
  branch's outputs of the masked views predict their class distribution (KL divergence to the target, DUET's
  MRC-kl). With ``mrc_obj_mask_rate`` the panorama's objects are masked too and predict theirs with the same head
  (DUET's REVERIE recipe: one classifier where objects and views share the classes; the losses pooled).
* ``mlm``: the path end, i.e. the whole trajectory's map. Instruction tokens masked by BERT's rule are predicted
  from the text attending to the map nodes through the global layers' cross-attention and to the last panorama
  through the local layers' (:meth:`samenav.pretrain.heads.PretrainHeads.lang_to_vision`).
* ``og``: the path end (REVERIE / SOON); the policy's grounding head scores the objects there, the label is the
  target object (steps where it is not in view carry no label).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from samenav.agent.batching import batch_observations, text_inputs
from samenav.agent.expert import IGNORE_INDEX, Expert, goal_viewpoints
from samenav.agent.graph_memory import GraphMemory
from samenav.agent.rollout import _object_targets, grounding_loss
from samenav.models.inputs import NavInputs, TextInputs
from samenav.pretrain.masking import mask_tokens, mask_views

if TYPE_CHECKING:
    from samenav.data.episode import Episode
    from samenav.models.policy import SAMEPolicy
    from samenav.pretrain.heads import PretrainHeads
    from samenav.sim.view_classes import ViewClassStore

PROXY_TASKS: tuple[str, ...] = ("mlm", "mrc", "sap", "og")
OBJECT_SOURCES = frozenset({"reverie", "soon"})  # OG needs a target object


def check_tasks(tasks: Mapping[str, float]) -> dict[str, float]:
    """``{task: mix ratio}`` with known names and at least one positive ratio, else a ValueError naming the key."""
    out = {str(k): float(v) for k, v in tasks.items()}
    for name in out:
        if name not in PROXY_TASKS:
            raise ValueError(f"proxy.tasks: unknown proxy task {name!r}; valid tasks: {', '.join(PROXY_TASKS)}")
    if any(v < 0 for v in out.values()) or not any(v > 0 for v in out.values()):
        raise ValueError(f"proxy.tasks needs non-negative mix ratios with at least one > 0: {out}")
    return {k: v for k, v in out.items() if v > 0}


def tasks_for(sources: set[str], tasks: Mapping[str, float], mrc_available: bool) -> dict[str, float]:
    """The tasks a batch of ``sources`` can run: OG only where every episode has a target object, MRC only with
    targets."""
    return {t: r for t, r in tasks.items()
            if (t != "og" or sources <= OBJECT_SOURCES) and (t != "mrc" or mrc_available)}  # fmt: skip


def draw_task(tasks: Mapping[str, float], rng: np.random.Generator) -> str:
    """One task per step with probability proportional to its mix ratio (DUET's task sampling)."""
    names = sorted(tasks)
    p = np.array([tasks[n] for n in names], dtype=np.float64)
    return names[int(rng.choice(len(names), p=p / p.sum()))]


@dataclass
class TaskResult:
    """Summed loss over the task's targets, their number and how many the model got right (top-1)."""

    loss_sum: Tensor
    count: int
    correct: int

    @property
    def loss(self) -> Tensor:
        return self.loss_sum / max(self.count, 1)

    def add(self, loss_sum: Tensor, count: int, correct: int) -> None:
        self.loss_sum = self.loss_sum + loss_sum
        self.count += count
        self.correct += correct


def select_nav(nav: NavInputs, index: Tensor) -> NavInputs:
    """The rows ``index`` of every batched tensor of ``nav``."""
    return dataclasses.replace(nav, **{f.name: getattr(nav, f.name)[index] for f in dataclasses.fields(nav)
                                       if isinstance(getattr(nav, f.name), Tensor)})  # fmt: skip


SAP_ENDS = (0.2, 0.4, 0.4)  # DUET: the walk ends at the path end / earlier on the path / at a viewpoint off it


@dataclass
class WalkPlan:
    """Per element: the viewpoints it walks, the step it is read at (the walk's end) and whether it left the path."""

    routes: list[tuple[str, ...]]
    steps: np.ndarray
    off_path: np.ndarray


def plan_walks(task: str, episodes: Sequence[Episode], graphs: Mapping[str, Any], rng: np.random.Generator,
               sap_ends: Sequence[float] = SAP_ENDS) -> WalkPlan:  # fmt: skip
    """Where each element's walk ends. ``mlm`` / ``mrc`` / ``og``: the path end (the whole trajectory). ``sap``
    (DUET's three cases, drawn with ``sap_ends``): the path end (label: stop); a viewpoint earlier on the path
    (label: the next path viewpoint); or the shortest way from the start to a viewpoint off the path (label: the
    "spl" expert's way back toward the goal)."""
    routes, steps, off = [], [], []
    ends = np.asarray(sap_ends, dtype=np.float64)
    if task == "sap" and (len(ends) != 3 or (ends < 0).any() or ends.sum() <= 0):
        raise ValueError(f"proxy.sap_ends needs three non-negative shares (path end, on the path, off the path), "
                         f"got {list(sap_ends)}")
    for e in episodes:
        if not e.path:
            raise ValueError(f"{e.task} episode {e.instr_id}: pretraining needs a reference path")
        last = len(e.path) - 1
        route, step, away = tuple(e.path), last, False
        if task == "sap":
            kind = int(rng.choice(3, p=ends / ends.sum()))
            if kind == 1 and last > 0:
                step = int(rng.integers(0, last))
            elif kind == 2:
                graph = graphs[e.scan]
                others = [v for v in graph.viewpoints if v not in set(e.path)]
                if others:
                    target = others[int(rng.integers(len(others)))]
                    route = tuple(graph.shortest_path(e.start_vp, target))
                    step, away = len(route) - 1, True
        routes.append(route)
        steps.append(step)
        off.append(away)
    return WalkPlan(routes, np.array(steps, dtype=np.int64), np.array(off, dtype=bool))


def local_labels(nav: NavInputs, labels: np.ndarray) -> np.ndarray:
    """The local token of each global label: 0 for stop, the navigable view of the target node, else ignore."""
    to_global = nav.local_to_global.cpu().numpy()
    navigable = nav.local_nav_mask.cpu().numpy()
    out = np.full(len(labels), IGNORE_INDEX, dtype=np.int64)
    for i, lab in enumerate(labels.tolist()):
        if lab == 0:
            out[i] = 0
        elif lab > 0:
            hits = np.flatnonzero((to_global[i] == lab) & navigable[i])
            if len(hits):
                out[i] = int(hits[0])
    return out


def _ce_sum(logits: Tensor, labels: np.ndarray) -> Tensor:
    return F.cross_entropy(logits, torch.from_numpy(labels).to(logits.device), ignore_index=IGNORE_INDEX,
                           reduction="sum")  # fmt: skip


def run_task(
    task: str,
    policy: SAMEPolicy,
    heads: PretrainHeads,
    env: Any,
    episodes: Sequence[Episode],
    rng: np.random.Generator,
    *,
    graphs: Mapping[str, Any],
    view_classes: ViewClassStore | None = None,
    mlm_mask_rate: float = 0.15,
    mrc_mask_rate: float = 0.15,
    sap_ends: Sequence[float] = SAP_ENDS,
    mrc_obj_mask_rate: float | None = None,
    object_classes: Callable[[np.ndarray], np.ndarray] | None = None,
    record: list[dict[str, Any]] | None = None,
) -> TaskResult:
    """Walk the batch along its reference paths and compute ``task``'s loss at each element's readout step.

    ``record``: a list that gets, per readout step, the elements read there, their step and their labels (map
    token, its viewpoint and local token for SAP; object index and id for OG; the picked views for MRC; text
    labels for MLM): what the tests check against the expert and the annotations.

    ``mrc_obj_mask_rate`` (None: objects are not masked) and ``object_classes`` ((K, D) object features -> (K, C)
    class distributions over the view targets' classes): MRC on the read panorama's objects as well.
    """
    if task not in PROXY_TASKS:
        raise ValueError(f"unknown proxy task {task!r}; valid tasks: {', '.join(PROXY_TASKS)}")
    if task == "mrc" and (view_classes is None or heads.mrc is None):
        raise ValueError("mrc needs view class targets (data.mrc_targets) and an MRC head")
    mask_objects = task == "mrc" and mrc_obj_mask_rate is not None
    if mask_objects and object_classes is None:
        raise ValueError("proxy.mrc_obj_mask_rate needs per-object class targets: the generated world's own "
                         "(data.root a generated world, data.mrc_targets unset)")  # fmt: skip
    if task == "mlm" and (heads.mlm is None or heads.lang_layers is None or heads.local_lang_layers is None):
        raise ValueError("mlm needs the MLM head")
    device = next(policy.parameters()).device
    b_size = len(episodes)
    plan = plan_walks(task, episodes, graphs, rng, sap_ends)
    steps, routes = plan.steps, plan.routes
    paths = [e.path for e in episodes]
    scan_graphs = [graphs[e.scan] for e in episodes]
    txt = text_inputs(episodes, device)
    text_labels = None
    if task == "mlm":
        ids, text_labels = mask_tokens(txt.ids, txt.mask, mlm_mask_rate, rng,
                                       vocab_size=policy.text_embeddings.word_embeddings.num_embeddings)  # fmt: skip
        txt = TextInputs(ids=ids, mask=txt.mask, task_ids=txt.task_ids)
    text = policy.encode_text(txt)
    memory = GraphMemory(scan_graphs)
    expert = Expert(scan_graphs, [goal_viewpoints(e) for e in episodes])
    obs = env.reset(episodes)
    result = TaskResult(torch.zeros((), device=device), 0, 0)
    for step in range(int(steps.max()) + 1):
        rows = np.flatnonzero(steps >= step)
        batch = batch_observations([obs[b] for b in rows.tolist()], device)
        inputs = batch.inputs
        picked = picked_obj = raw_obj = None
        here = np.flatnonzero(steps[rows] == step)
        if task == "mrc" and len(here):  # DUET masks the views of the panorama it reads (the trajectory's last)
            later = torch.from_numpy(steps[rows] != step).to(device)
            picked = mask_views(inputs.view_mask, mrc_mask_rate, rng)
            picked[later] = False
            inputs = dataclasses.replace(inputs, view_feats=inputs.view_feats.masked_fill(picked.unsqueeze(-1), 0.0))
            if mask_objects and inputs.obj_feats is not None and inputs.num_objects > 0:
                assert mrc_obj_mask_rate is not None and inputs.obj_mask is not None
                picked_obj = mask_views(inputs.obj_mask, mrc_obj_mask_rate, rng)
                picked_obj[later] = False
                raw_obj = inputs.obj_feats
                inputs = dataclasses.replace(inputs, obj_feats=raw_obj.masked_fill(picked_obj.unsqueeze(-1), 0.0))
        pano = policy.encode_panorama(inputs)
        memory.update(batch, pano, rows)
        if len(here):
            nav_all = memory.nav_inputs(batch, pano, rows)
            index = torch.from_numpy(here).to(device)
            nav = select_nav(nav_all, index)
            elems = rows[here]
            step_text = text.select(torch.from_numpy(elems).to(device))
            trace: dict[str, Any] = {"task": task, "step": step, "elems": elems.tolist()}
            if task == "sap":
                active = np.zeros(b_size, dtype=bool)
                active[elems] = True
                # on the path: the reference-path expert; off it: the "spl" expert toward the goal
                labels = np.where(plan.off_path[elems], expert.spl(memory, active)[elems],
                                  expert.follow_path(memory, paths, active)[elems])  # fmt: skip
                out = policy.navigate(step_text, pano, nav)
                local = local_labels(nav, labels)
                loss = _ce_sum(out.global_logits, labels) + _ce_sum(out.local_logits, local) \
                    + _ce_sum(out.fused_logits, labels)
                valid = labels != IGNORE_INDEX
                hit = out.fused_logits.detach().argmax(1).cpu().numpy() == labels
                result.add(loss, int(valid.sum()), int((hit & valid).sum()))
                trace.update(labels=labels.tolist(), local_labels=local.tolist(), routes=[routes[b] for b in elems],
                             off_path=plan.off_path[elems].tolist(),
                             label_vps=[memory.node_vp(b, int(a)) for b, a in zip(elems.tolist(), labels.tolist())])
            elif task == "og":
                out = policy.navigate(step_text, pano, nav)
                if out.obj_logits is not None:
                    targets = _object_targets(batch, [episodes[b] for b in rows.tolist()], out.obj_logits.shape[1])
                    targets = targets[here]
                    valid = targets != IGNORE_INDEX
                    hit = out.obj_logits.detach().argmax(1).cpu().numpy() == targets
                    result.add(grounding_loss(out.obj_logits, targets).sum(), int(valid.sum()),
                               int((hit & valid).sum()))  # fmt: skip
                    ids = [batch.obj_ids[i] for i in here.tolist()]
                    trace.update(targets=targets.tolist(),
                                 target_ids=[d[t] if t >= 0 else None for d, t in zip(ids, targets.tolist())])
            elif task == "mrc":
                assert picked is not None and view_classes is not None and heads.mrc is not None
                lb = policy.local_branch
                l_out, _ = lb(nav.local_embeds + lb.pos_embeddings(nav.local_pos_fts), nav.local_mask, step_text)
                chosen = picked[index]
                views = l_out[:, 1: 1 + nav.num_views][chosen]
                target = torch.from_numpy(np.concatenate([
                    view_classes[batch.scans[i], batch.viewpoints[i]][chosen[j].cpu().numpy()]
                    for j, i in enumerate(here.tolist())
                ])).to(device)  # fmt: skip
                trace.update(picked=chosen.cpu().numpy(), targets=target.cpu().numpy())
                if picked_obj is not None:  # the masked objects: same head, their targets pooled with the views'
                    assert raw_obj is not None and object_classes is not None
                    chosen_obj = picked_obj[index]
                    obj_target = torch.from_numpy(np.asarray(
                        object_classes(raw_obj[index][chosen_obj].cpu().numpy()), dtype=np.float32)).to(device)
                    views = torch.cat([views, l_out[:, 1 + nav.num_views:][chosen_obj]])
                    target = torch.cat([target, obj_target])
                    trace.update(picked_objects=chosen_obj.cpu().numpy(), object_targets=obj_target.cpu().numpy())
                logits = heads.mrc(views)
                loss = F.kl_div(F.log_softmax(logits, -1), target, reduction="none").sum()
                hit = logits.detach().argmax(1) == target.argmax(1)
                result.add(loss, len(target), int(hit.sum()))
            else:  # mlm
                assert text_labels is not None and heads.mlm is not None
                gb, lb = policy.global_branch, policy.local_branch
                nodes = nav.gmap_embeds + gb.step_embeddings(nav.gmap_step_ids) + gb.pos_embeddings(nav.gmap_pos_fts)
                views = nav.local_embeds + lb.pos_embeddings(nav.local_pos_fts)
                hidden = heads.lang_to_vision(policy, step_text.embeds, step_text.mask, nodes, nav.gmap_mask, views,
                                              nav.local_mask)  # fmt: skip
                labels_t = text_labels[torch.from_numpy(elems).to(device)]
                where = labels_t != IGNORE_INDEX
                logits = heads.mlm(hidden[where])
                target = labels_t[where]
                loss = F.cross_entropy(logits, target, reduction="sum")
                result.add(loss, int(where.sum()), int((logits.detach().argmax(1) == target).sum()))
                trace.update(text_labels=labels_t.cpu().numpy())
            if record is not None:
                record.append(trace)
        if step < int(steps.max()):
            obs = env.step([routes[b][step + 1] if steps[b] > step else None for b in range(b_size)])
    return result


__all__ = ["OBJECT_SOURCES", "PROXY_TASKS", "SAP_ENDS", "TaskResult", "WalkPlan", "check_tasks", "draw_task",
           "local_labels", "plan_walks", "run_task", "select_nav", "tasks_for"]
