"""Evaluation shared by validation during training, the end-of-training evaluation and ``samenav.eval``.

Predictions are produced in the standard submission format (so what is scored is exactly what is written to
``submit_{task}_{split}.json``) and scored by ``samenav.metrics``, the code behind ``samenav.score``. The final
evaluation also keeps every episode's scores (``episodes.jsonl.gz`` beside ``metrics.json``: instr_id, task, split,
each metric, in the units of ``metrics.json``), so intervals and paired comparisons need no rerun.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from samenav.data.episode import Episode
from samenav.tasks import CONTINUOUS_TASKS, MAX_STEPS, get_task
from samenav.train.results import (
    EPISODES_FILE,
    SCORE_METRIC,
    atomic_write_json,
    episode_rows,
    metric_key,
    normalised_spl,
    oracle_goal_progress,
    selection_score,
    write_episodes,
)
from samenav.train.routing_stats import RoutingStats

log = logging.getLogger(__name__)

PROGRESS_EVERY_S = 15.0  # evaluation logs `episodes i/N` at most this often per task and split


def submission_entry(
    ep: Episode, trajectory: list[list], obj_id: str | None, direction: tuple[float, float] | None
) -> dict[str, Any]:
    """One prediction in the submission format, with the task's extras (``TaskSpec.submission``): ``predObjId``
    (REVERIE, SOON), the normalised object direction (SOON)."""
    entry: dict[str, Any] = {
        "instr_id": ep.instr_id,
        "trajectory": [[vp, float(h), float(e)] for vp, h, e in trajectory],
    }
    extras = get_task(ep.task).submission
    if "pred_obj_id" in extras:
        entry["predObjId"] = obj_id
    if "obj_direction" in extras and direction is not None:
        from samenav.metrics.navigation import soon_direction

        h, e = soon_direction(*direction)
        entry["obj_heading"], entry["obj_elevation"] = [h], [e]
    return entry


def policy_predictions(
    policy: torch.nn.Module,
    env: Any,
    episodes: Sequence[Episode],
    *,
    max_steps: int | None,
    graphs: Any,
    routing: RoutingStats | None = None,
) -> list[dict[str, Any]]:
    """Greedy (argmax) rollout of one batch -> submission entries."""
    from samenav.agent.rollout import rollout

    if getattr(env, "is_continuous", False):
        graphs = env.graphs  # the continuous env's own waypoint maps, not the scan graphs
    out = rollout(policy, env, episodes, mode="argmax", max_steps=max_steps, graphs=graphs)
    if routing is not None:
        routing.add(out.routing, out.routing_active, out.task_ids)
    entries = [
        submission_entry(ep, traj, obj, d)
        for ep, traj, obj, d in zip(episodes, out.trajectories, out.pred_obj_ids, out.pred_obj_directions)
    ]
    return _with_positions(env, entries)


def _with_positions(env: Any, entries: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Continuous episodes are scored on their low-level path: add it (``positions``) to the entries."""
    if getattr(env, "is_continuous", False):
        from samenav.sim.continuous import add_positions

        add_positions(env, entries)
    return entries


def random_predictions(
    env: Any, episodes: Sequence[Episode], *, max_steps: int, rng: np.random.Generator
) -> list[dict[str, Any]]:
    """The acceptance control: each step a uniformly random choice among the candidates and stop.

    On stop (or at the step limit) the agent predicts a uniformly random object among those it sees.
    """
    obs = env.reset(episodes)
    done = np.zeros(len(episodes), dtype=bool)
    for step in range(max_steps):
        targets: list[str | None] = []
        for i, o in enumerate(obs):
            if done[i]:
                targets.append(None)
                continue
            choice = int(rng.integers(len(o.candidates) + 1))  # 0 = stop
            last = step == max_steps - 1
            if choice == 0 or last or not o.candidates:
                done[i] = True
                targets.append(None)
            else:
                targets.append(o.candidates[choice - 1].viewpoint)
        if done.all():
            break
        obs = env.step(targets)
    entries = []
    for ep, o, traj in zip(episodes, obs, env.trajectories):
        obj, direction = None, None
        if o.obj_ids:
            j = int(rng.integers(len(o.obj_ids)))
            obj = o.obj_ids[j]
            if o.obj_directions is not None:
                direction = (float(o.obj_directions[j, 0]), float(o.obj_directions[j, 1]))
        entries.append(submission_entry(ep, traj, obj, direction))
    return _with_positions(env, entries)


def continuous_world_for(resources: Any, task: str) -> Any:
    """The ``ContinuousWorld`` a continuous task is scored in (None for the discrete tasks)."""
    return resources.continuous_world if task in CONTINUOUS_TASKS else None


def has_references(episodes: Sequence[Episode]) -> bool:
    """Whether a split can be scored (test splits of real data have no paths or goals)."""
    return bool(episodes) and all(ep.path or ep.goal_vps for ep in episodes)


def score_split(
    split: str,
    task: str,
    episodes: Sequence[Episode],
    predictions: Iterable[Mapping[str, Any]],
    graphs: Any,
    world: Any = None,
    per_episode: list[dict[str, Any]] | None = None,
) -> tuple[dict[str, float], float | None]:
    """Flat ``split/task/metric`` numbers and the task's normalised SPL (selection score contribution).

    ``world`` is the ``ContinuousWorld`` continuous tasks (R2R-CE) are scored in (free-space geodesics). They are
    zero-shot in the paper (Table 5), so they get no selection-score contribution (None). ``per_episode``, when
    given, receives one line per episode (:func:`samenav.train.results.episode_rows`); their means are the numbers.
    """
    from samenav.metrics import RATE_KEYS, aggregate, score_predictions
    from samenav.metrics.continuous import evaluate_continuous
    from samenav.metrics.evaluate import scorer

    predictions = list(predictions)
    if task in CONTINUOUS_TASKS:
        if world is None:
            raise ValueError(f"{split}/{task}: a continuous task is scored in its ContinuousWorld; pass world=")
        metrics = evaluate_continuous(episodes, predictions, world)
        if per_episode is not None:
            per_episode.extend(_continuous_episodes(split, task, episodes, predictions, world))
    else:
        rows = score_predictions(task, episodes, predictions, graphs)
        metrics = aggregate(task, rows)
        if per_episode is not None:
            per_episode.extend(episode_rows(split, task, rows, scorer(task).keys, RATE_KEYS))
    flat = {metric_key(split, task, k): float(v) for k, v in metrics.items()}
    if task in CONTINUOUS_TASKS:
        return flat, None
    oracle = oracle_goal_progress(episodes, graphs) if get_task(task).selection == "goal_progress" else None
    return flat, normalised_spl(task, metrics, oracle)


_COUNTS = ("num_episodes", "missing")  # keys of a scored split that count episodes, not per-episode metrics


def _continuous_episodes(split: str, task: str, episodes: Sequence[Episode], predictions: Sequence[Mapping[str, Any]],
                         world: Any) -> list[dict[str, Any]]:  # fmt: skip
    """Per-episode lines of a continuous task: each episode scored alone by the same evaluation (already in the
    units of ``metrics.json``)."""
    from samenav.metrics.continuous import evaluate_continuous

    by_id = {str(p.get("instr_id")): p for p in predictions}
    out = []
    for ep in episodes:
        pred = by_id.get(ep.instr_id)
        one = evaluate_continuous([ep], [pred] if pred is not None else [], world)
        out.extend(episode_rows(split, task, [{"instr_id": ep.instr_id, **one}],
                                [k for k in one if k not in _COUNTS], ()))  # fmt: skip
    return out


def add_scores(metrics: dict[str, float], per_split: Mapping[str, Mapping[str, float]]) -> dict[str, float]:
    """Add ``{split}/score`` (mean normalised SPL) and ``{split}/{task}/nspl`` to ``metrics``."""
    for split, per_task in per_split.items():
        for task, value in per_task.items():
            metrics[metric_key(split, task, "nspl")] = float(value)
        metrics[f"{split}/{SCORE_METRIC}"] = selection_score(per_task)
    return metrics


def evaluate_all(
    predict: Any,
    datamodule: Any,
    *,
    tasks: Sequence[str],
    splits: Sequence[str],
    batch_size: int,
    max_steps: Mapping[str, int | None],
    out_dir: str | Path | None,
    timings: dict[str, float] | None = None,
    max_episodes: int | None = None,
    per_episode: list[dict[str, Any]] | None = None,
) -> dict[str, float]:
    """Run ``predict(env, episodes, max_steps)`` on every task and split; write submissions; return metrics.

    Splits without references (a real test split) get a submission file and no metrics. ``timings`` receives
    episodes per second per ``split/task`` (kept out of the metrics: they are not scores). ``max_episodes`` caps
    each task and split (the first ones, a quick check; None = all). ``per_episode`` receives every scored
    episode's line (:func:`score_split`).
    """
    res = datamodule.resources
    metrics: dict[str, float] = {}
    per_split: dict[str, dict[str, float]] = {}
    for split in splits:
        for task in tasks:
            episodes = datamodule.episodes(task, split, required=split != "test")
            if max_episodes is not None:
                episodes = episodes[: int(max_episodes)]
            if not episodes:
                continue
            start = time.perf_counter()
            env = res.env(task)
            preds: list[dict[str, Any]] = []
            shown = start
            for lo in range(0, len(episodes), batch_size):
                preds.extend(predict(env, episodes[lo : lo + batch_size], max_steps.get(task)))
                if time.perf_counter() - shown >= PROGRESS_EVERY_S and len(preds) < len(episodes):
                    shown = time.perf_counter()  # predictions are host lists already: this adds no device sync
                    log.info("%s %s: episodes %d/%d", split, task, len(preds), len(episodes))
            elapsed = time.perf_counter() - start
            if out_dir is not None:
                atomic_write_json(Path(out_dir) / f"submit_{task}_{split}.json", preds)
            if has_references(episodes):
                flat, nspl = score_split(split, task, episodes, preds, res.graphs, continuous_world_for(res, task),
                                         per_episode)  # fmt: skip
                metrics.update(flat)
                if nspl is not None:
                    per_split.setdefault(split, {})[task] = nspl
            if timings is not None:
                timings[f"{split}/{task}"] = len(episodes) / max(elapsed, 1e-9)
            log.info("%s %s: episodes %d/%d in %.1f s", split, task, len(preds), len(episodes), elapsed)
    return add_scores(metrics, per_split)


def eval_max_steps(task_cfg: Mapping[str, Any] | None, tasks: Sequence[str]) -> dict[str, int]:
    """Evaluation step budget per task: the ``task`` config, else the task's own (``TaskSpec.max_steps_eval``)."""
    out = {}
    for task in tasks:
        value = (task_cfg or {}).get(task, {}).get("max_steps_eval")
        out[task] = int(value) if value is not None else int(MAX_STEPS["eval"][task])
    return out


def evaluate_policy(
    policy: torch.nn.Module | None,
    datamodule: Any,
    *,
    splits: Sequence[str],
    batch_size: int,
    task_cfg: Mapping[str, Any] | None,
    out_dir: str | Path | None,
    timings: dict[str, float] | None = None,
    max_episodes: int | None = None,
    seed: int = 0,
) -> dict[str, float]:
    """Evaluate a policy (argmax rollouts) or, with ``policy=None``, the uniformly random control on every task and
    split; submissions go to ``out_dir/submissions``, routing statistics to ``out_dir/routing_eval.json``, every
    episode's scores to ``out_dir/episodes.jsonl.gz``."""
    res = datamodule.resources
    tasks = datamodule.eval_tasks
    budgets = eval_max_steps(task_cfg, tasks)
    routing = RoutingStats()
    if policy is None:
        rng = np.random.default_rng([int(seed), 11])

        def predict(env: Any, episodes: Sequence[Episode], max_steps: int | None) -> list[dict[str, Any]]:
            return random_predictions(env, episodes, max_steps=int(max_steps or 15), rng=rng)
    else:
        policy.eval()

        def predict(env: Any, episodes: Sequence[Episode], max_steps: int | None) -> list[dict[str, Any]]:
            return policy_predictions(policy, env, episodes, max_steps=max_steps, graphs=res.graphs, routing=routing)

    sub_dir = None if out_dir is None else Path(out_dir) / "submissions"
    per_episode: list[dict[str, Any]] = []
    metrics = evaluate_all(predict, datamodule, tasks=tasks, splits=splits, batch_size=batch_size, max_steps=budgets,
                           out_dir=sub_dir, timings=timings, max_episodes=max_episodes,
                           per_episode=per_episode)  # fmt: skip
    if out_dir is not None:
        write_episodes(Path(out_dir) / EPISODES_FILE, per_episode)
    if out_dir is not None and routing:
        atomic_write_json(Path(out_dir) / "routing_eval.json", routing.to_json())
    return metrics


__all__ = [
    "add_scores",
    "continuous_world_for",
    "eval_max_steps",
    "evaluate_all",
    "evaluate_policy",
    "has_references",
    "policy_predictions",
    "random_predictions",
    "score_split",
    "submission_entry",
]
