"""Score predictions in the submission format against episodes, per task, as the reference evaluations do.

Per task (keys of the returned dict; rates in percent, lengths and errors in metres):

- ``r2r``, ``rxr_en``: tl, ne, sr, osr, spl, ndtw, sdtw, cls (goal = reference end).
- ``reverie``: tl, ne, sr, osr, spl, ndtw, sdtw, cls, rgs, rgspl (goal = any viewpoint that sees the object; RGS =
  object id match). NE, nDTW, SDTW and CLS as the SAME release computes them: against the reference path, NE to its
  end (not to the nearest goal), SDTW = SR (goal reached) x nDTW.
- ``soon``: tl, ne, sr, osr, spl, gp, det_sr, det_spl (goal = the bbox viewpoint the agent ends at, else the
  reference end; the oracle position is the one nearest the reference end, as in the original evaluation).
- ``cvdn``: tl, ne, sr, osr, spl, gp (goal = ``end_panos``; NDH's success is stopping at one of them). NE as the SAME
  release computes it: the distance to the end of the reference ("trusted") path.
- ``objnav``: tl, ne, sr, osr, spl, ndtw, sdtw, cls (goal = nearest goal viewpoint; nDTW/CLS against the demo path).

plus ``num_episodes`` and ``missing``. The continuous tasks (``TaskSpec.metrics = "continuous"``) are scored in
free space by ``samenav.metrics.continuous``: R2R-CE with tl, ne, sr, osr, spl, ndtw, sdtw, ObjectNav-CE by
Habitat's ObjectNav rule with tl, ne, sr, osr, spl, soft_spl (``continuous_rule``). :func:`metric_keys` gives any
scored task's keys in print order. Each task names its scorer (``TaskSpec.metrics``: a key of :data:`SCORERS`;
r2r and rxr_en share ``path``) and its SPL convention (``TaskSpec.spl_length``): L is the reference path length for
r2r / rxr_en / reverie / objnav (DUET) and d(start, goal) for soon / cvdn (their evaluations); ``spl_length`` forces
one convention everywhere ("shortest" is the official R2R definition).

A missing prediction is scored as a failure: the agent is taken to have stayed at the start (tl 0, ne = d(start,
goal), gp 0) and every rate (sr, osr, spl, ndtw, sdtw, cls, rgs, rgspl, det_sr, det_spl) is 0; ``missing`` counts
them. Unknown or duplicated instr_ids, trajectories that leave the graph or jump between non-adjacent viewpoints
are errors (``SubmissionError``) naming the prediction.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from samenav.episode import Episode
from samenav.metrics import navigation as nav
from samenav.sim.env import TrajectoryError, validate_trajectory
from samenav.sim.graph import NavGraph
from samenav.tasks import TaskSpec, TaskTable, get_task

__all__ = [
    "CONTINUOUS_METRIC_KEYS",
    "DEFAULT_SPL_LENGTH",
    "METRIC_KEYS",
    "OBJECTNAV_METRIC_KEYS",
    "RATE_KEYS",
    "SCORERS",
    "Prediction",
    "Scorer",
    "SubmissionError",
    "aggregate",
    "continuous_rule",
    "evaluate",
    "match_rxr_ids",
    "metric_keys",
    "parse_predictions",
    "score_episode",
    "score_predictions",
    "scorer",
]  # fmt: skip

SplLength = Literal["reference", "shortest"]

RATE_KEYS = frozenset({"sr", "osr", "spl", "ndtw", "sdtw", "cls", "rgs", "rgspl", "det_sr", "det_spl"})


class SubmissionError(ValueError):
    """Predictions that cannot be scored; the message names the prediction and the field.

    (Episodes that cannot be scored, e.g. a test split without reference paths, raise a plain ValueError.)
    """


@dataclass(frozen=True)
class Prediction:
    """One parsed submission entry."""

    instr_id: str
    trajectory: Sequence[Any]  # [[vp, heading, elevation], ...] (or bare vps / DUET path segments)
    pred_obj_id: str | None = None  # REVERIE ``predObjId``
    direction: tuple[float, float] | None = None  # SOON predicted object direction, normalised units


def _scalar(value: Any) -> float:
    """SOON files hold ``obj_heading`` as a one-element list."""
    if isinstance(value, list | tuple):
        if len(value) != 1:
            raise ValueError(f"expected one number, got {len(value)}")
        value = value[0]
    return float(value)


def _parse_one(k: int, item: Any) -> Prediction:
    if not isinstance(item, Mapping):
        raise SubmissionError(f"prediction {k}: expected an object with 'instr_id' and 'trajectory'")
    for key in ("instr_id", "trajectory"):
        if key not in item:
            raise SubmissionError(f"prediction {k}: missing field '{key}'")
    instr_id = str(item["instr_id"])
    traj, holder = item["trajectory"], item
    # SOON: {"path": [...], "obj_heading": [h], "obj_elevation": [e]} (DUET), or a list holding one such dict (SAME)
    if isinstance(traj, list) and len(traj) == 1 and isinstance(traj[0], Mapping):
        traj = traj[0]
    if isinstance(traj, Mapping):
        if "path" not in traj:
            raise SubmissionError(f"prediction {k} ({instr_id}): field 'trajectory' has no 'path'")
        traj, holder = traj["path"], traj
    if not isinstance(traj, list):
        raise SubmissionError(f"prediction {k} ({instr_id}): field 'trajectory' must be a list")
    direction = None
    try:
        if holder.get("obj_heading") is not None and holder.get("obj_elevation") is not None:
            direction = (_scalar(holder["obj_heading"]), _scalar(holder["obj_elevation"]))
        elif item.get("pred_obj_direction") is not None:
            h, e = item["pred_obj_direction"]
            direction = (float(h), float(e))
    except (TypeError, ValueError) as err:
        raise SubmissionError(f"prediction {k} ({instr_id}): bad predicted object direction ({err})") from None
    obj = item.get("predObjId", item.get("pred_objid"))
    return Prediction(instr_id, traj, None if obj is None else str(obj), direction)


def parse_predictions(predictions: Iterable[Any], episodes: Sequence[Episode]) -> dict[str, Prediction]:
    """instr_id -> Prediction, in file order; unknown or duplicated ids are errors."""
    known = {ep.instr_id for ep in episodes}
    seen: dict[str, int] = {}
    out: dict[str, Prediction] = {}
    for k, item in enumerate(predictions):
        pred = _parse_one(k, item)
        if pred.instr_id in seen:
            raise SubmissionError(
                f"prediction {k}: duplicated instr_id {pred.instr_id!r} (also prediction {seen[pred.instr_id]})"
            )
        if pred.instr_id not in known:
            raise SubmissionError(
                f"prediction {k}: unknown instr_id {pred.instr_id!r} (not one of the {len(known)} episodes scored)"
            )
        seen[pred.instr_id] = k
        out[pred.instr_id] = pred
    return out


# RxR submissions are keyed three ways: samenav's instr_id, RxR's own ``instruction_id`` and VLN-HAMT / DUET's
# ``{path_id}_{instruction_id}`` (the SAME release writes ``{path_id}_{k}``, which is samenav's instr_id for its files).
RXR_KEY_FORMS: Mapping[str, str] = {
    "instr_id": "samenav's instr_id",
    "instruction_id": "RxR's instruction_id",
    "path_id_instruction_id": "{path_id}_{instruction_id}, as VLN-HAMT / DUET result files",
}  # fmt: skip


def _rxr_keys(ep: Episode) -> dict[str, str | None]:
    rxr_id = (ep.extra or {}).get("instruction_id")
    return {
        "instr_id": ep.instr_id,
        "instruction_id": None if rxr_id is None else str(rxr_id),
        "path_id_instruction_id": None if rxr_id is None or ep.path_id in ("", None) else f"{ep.path_id}_{rxr_id}",
    }


def match_rxr_ids(predictions: Sequence[Any], episodes: Sequence[Episode]) -> tuple[list[Any], str]:
    """RxR predictions re-keyed to the episodes' ``instr_id``, and the key form they used (a ``RXR_KEY_FORMS`` key).

    A form is used when it resolves every prediction's key to exactly one episode. Keys that two forms resolve to
    different episodes, or a file that mixes forms, are a ``SubmissionError``; keys no form knows are left for
    ``parse_predictions`` to report.
    """
    tables: dict[str, dict[str, str | None]] = {form: {} for form in RXR_KEY_FORMS}
    for ep in episodes:
        for form, key in _rxr_keys(ep).items():
            if key is not None:
                table = tables[form]
                table[key] = ep.instr_id if table.get(key, ep.instr_id) == ep.instr_id else None  # None: ambiguous
    keys = [str(p["instr_id"]) for p in predictions if isinstance(p, Mapping) and "instr_id" in p]
    fits = [f for f, table in tables.items() if keys and all(table.get(k) is not None for k in keys)]
    if not fits:
        known = [k for k in keys if any(t.get(k) is not None for t in tables.values())]
        forms = {f for k in known for f, t in tables.items() if t.get(k) is not None}
        if len(known) == len(keys) and len(forms) > 1:
            raise SubmissionError("RxR prediction keys mix forms (" + "; ".join(RXR_KEY_FORMS[f] for f in sorted(forms))
                                  + "); key every prediction one way")  # fmt: skip
        for k in keys:
            hits = [f for f, t in tables.items() if k in t and t[k] is None]
            if hits:
                raise SubmissionError(f"RxR prediction key {k!r} is ambiguous: as {RXR_KEY_FORMS[hits[0]]} it names "
                                      "more than one episode")  # fmt: skip
        return list(predictions), "instr_id"
    form = fits[0]
    for other in fits[1:]:
        clash = next((k for k in keys if tables[other][k] != tables[form][k]), None)
        if clash is not None:
            raise SubmissionError(
                f"RxR prediction key {clash!r} is ambiguous: as {RXR_KEY_FORMS[form]} it is episode "
                f"{tables[form][clash]!r}, as {RXR_KEY_FORMS[other]} episode {tables[other][clash]!r}; key the file "
                "by one unambiguous form"
            )
    table = tables[form]
    out = [{**p, "instr_id": table[str(p["instr_id"])]} if isinstance(p, Mapping) and "instr_id" in p else p
           for p in predictions]  # fmt: skip
    return out, form


# --- per-episode scores -------------------------------------------------------------------------------------------


def _reference(ep: Episode) -> list[str]:
    if not ep.path:
        raise ValueError(f"episode {ep.instr_id}: no reference path to score against (a test split?)")
    return list(ep.path)


def _length(graph: NavGraph, ep: Episode, goals: Sequence[str], mode: SplLength) -> float:
    if mode == "shortest":
        return nav.distance_to_goal(graph, ep.start_vp, goals)
    return nav.path_length(graph, _reference(ep))


def _nav_task(graph: NavGraph, ep: Episode, path: list[str], goals: list[str], mode: SplLength, dtw: bool) -> dict:
    tl, ne = nav.trajectory_length(graph, path), nav.navigation_error(graph, path, goals)
    sr = ne < nav.ERROR_MARGIN
    scores = {
        "tl": tl,
        "ne": ne,
        "sr": float(sr),
        "osr": float(nav.oracle_success(graph, path, goals)),
        "spl": nav.spl(sr, tl, _length(graph, ep, goals, mode)),
    }
    if dtw:
        ref = _reference(ep)
        scores["ndtw"] = ndtw = nav.ndtw(graph, path, ref)
        scores["sdtw"] = float(sr) * ndtw  # SDTW = success x nDTW: one DTW per episode, not two
        scores["cls"] = nav.cls(graph, path, ref)
    return scores


def _goal_vps(ep: Episode, key: str | None = None) -> list[str]:
    goals = list(ep.goal_vps) or list((ep.extra or {}).get(key, ()) if key else ())
    if not goals:
        raise ValueError(f"episode {ep.instr_id}: no goal viewpoints")
    return goals


def _soon_bboxes(ep: Episode) -> dict[str, Mapping[str, Any]]:
    boxes = (ep.extra or {}).get("bboxes")
    if boxes is None:
        raise ValueError(f"episode {ep.instr_id}: SOON episode without 'bboxes' in extra")
    if isinstance(boxes, Mapping):
        return dict(boxes)
    return {str(b["image_id"]): b for b in boxes}


def _score_path(ep: Episode, path: list[str], graph: NavGraph, mode: SplLength, **_: Any) -> dict[str, float]:
    """R2R-style: the goal is the reference end; nDTW / SDTW / CLS against the reference."""
    return _nav_task(graph, ep, path, [_reference(ep)[-1]], mode, dtw=True)


def _score_objnav(ep: Episode, path: list[str], graph: NavGraph, mode: SplLength, **_: Any) -> dict[str, float]:
    goals = _goal_vps(ep) + list(ep.path[-1:])  # the demo's end counts as a goal too (SAME)
    return _nav_task(graph, ep, path, goals, mode, dtw=bool(ep.path))


def _score_reverie(ep: Episode, path: list[str], graph: NavGraph, mode: SplLength, *, pred_obj_id: str | None = None,
                   **_: Any) -> dict[str, float]:  # fmt: skip
    tl = nav.trajectory_length(graph, path)
    goals = _goal_vps(ep)
    length = _length(graph, ep, goals, mode)
    sr = nav.goal_reached(path, goals)
    rgs = pred_obj_id is not None and ep.obj_id is not None and pred_obj_id == str(ep.obj_id)
    ref = _reference(ep)
    ndtw = nav.ndtw(graph, path, ref)  # once: SDTW = success x nDTW
    return {
        "tl": tl,
        "ne": nav.distance_to_goal(graph, path[-1], ref[-1]),
        "sr": float(sr),
        "osr": float(nav.goal_visited(path, goals)),
        "spl": nav.spl(sr, tl, length),
        "ndtw": ndtw,
        "sdtw": float(sr) * ndtw,
        "cls": nav.cls(graph, path, ref),
        "rgs": float(rgs),
        "rgspl": nav.spl(rgs, tl, length),
    }


def _score_cvdn(ep: Episode, path: list[str], graph: NavGraph, mode: SplLength, **_: Any) -> dict[str, float]:
    tl = nav.trajectory_length(graph, path)
    goals = _goal_vps(ep, "end_panos")
    sr = nav.goal_reached(path, goals)
    return {
        "tl": tl,
        "ne": nav.distance_to_goal(graph, path[-1], _reference(ep)[-1]),
        "sr": float(sr),
        "osr": float(nav.goal_visited(path, goals)),
        "spl": nav.spl(sr, tl, _length(graph, ep, goals, mode)),
        "gp": nav.goal_progress(graph, path, goals),
    }


def _score_soon(ep: Episode, path: list[str], graph: NavGraph, mode: SplLength, *,
                direction: tuple[float, float] | None = None, soon_wrap_heading: bool = True,
                **_: Any) -> dict[str, float]:  # fmt: skip
    tl = nav.trajectory_length(graph, path)
    ref, bboxes, final = _reference(ep), _soon_bboxes(ep), path[-1]
    dist, idx = graph.dist, graph.index
    nearest = min(path, key=lambda vp: dist[idx[vp], idx[ref[-1]]])  # first nearest to the reference end
    goal = final if final in bboxes else ref[-1]
    ne = nav.distance_to_goal(graph, final, goal)
    sr = ne < nav.ERROR_MARGIN
    length = nav.distance_to_goal(graph, ep.start_vp, goal) if mode == "shortest" else nav.path_length(graph, ref)
    det = (
        final in bboxes
        and direction is not None
        and nav.detection_success(*direction, bboxes[final]["target"], wrap_heading=soon_wrap_heading)
    )
    return {
        "tl": tl,
        "ne": ne,
        "sr": float(sr),
        "osr": float(nav.distance_to_goal(graph, nearest, goal) < nav.ERROR_MARGIN),
        "spl": nav.spl(sr, tl, length),
        "gp": nav.distance_to_goal(graph, ep.start_vp, goal) - ne,
        "det_sr": float(det),
        "det_spl": nav.spl(det, tl, length),
    }


@dataclass(frozen=True)
class Scorer:
    """One way of scoring an episode: its metric keys (in print order) and the per-episode function
    ``fn(ep, path, graph, spl_length, *, pred_obj_id, direction, soon_wrap_heading) -> {key: score}``."""

    keys: tuple[str, ...]
    fn: Callable[..., dict[str, float]]


# The scorers a TaskSpec.metrics names (the continuous tasks' rules live in samenav.metrics.continuous): path (R2R,
# RxR: the reference end), grounding (REVERIE: any viewpoint seeing the object, plus RGS), detection (SOON: the bbox
# viewpoints, plus the direction's detection), goal_progress (CVDN: end_panos, plus GP), object_goal (ObjectNav: any
# goal instance's viewpoint or the demo's end).
SCORERS: dict[str, Scorer] = {
    "path": Scorer(("tl", "ne", "sr", "osr", "spl", "ndtw", "sdtw", "cls"), _score_path),
    "grounding": Scorer(("tl", "ne", "sr", "osr", "spl", "ndtw", "sdtw", "cls", "rgs", "rgspl"), _score_reverie),
    "detection": Scorer(("tl", "ne", "sr", "osr", "spl", "gp", "det_sr", "det_spl"), _score_soon),
    "goal_progress": Scorer(("tl", "ne", "sr", "osr", "spl", "gp"), _score_cvdn),
    "object_goal": Scorer(("tl", "ne", "sr", "osr", "spl", "ndtw", "sdtw", "cls"), _score_objnav),
}


def _scored(spec: Any) -> bool:
    return spec.metrics in SCORERS


# Views of the task registry: each scored task's metric keys and default SPL convention.
METRIC_KEYS: Mapping[str, tuple[str, ...]] = TaskTable(lambda spec: SCORERS[spec.metrics].keys, _scored)
DEFAULT_SPL_LENGTH: Mapping[str, SplLength] = TaskTable(lambda spec: spec.spl_length, _scored)


# The continuous rules' keys (samenav.metrics.continuous): R2R-CE paths, Habitat's ObjectNav rule (with SoftSPL).
CONTINUOUS_METRIC_KEYS: tuple[str, ...] = ("tl", "ne", "sr", "osr", "spl", "ndtw", "sdtw")
OBJECTNAV_METRIC_KEYS: tuple[str, ...] = ("tl", "ne", "sr", "osr", "spl", "soft_spl")


def continuous_rule(spec: TaskSpec) -> Literal["path", "objectnav"]:
    """How episodes of ``spec`` are scored in continuous space: a continuous task whose goal is a set (ObjectNav-CE:
    goal view points) by Habitat's ObjectNav rule; R2R-CE, and graph episodes run in continuous space, as paths."""
    return "objectnav" if spec.continuous and spec.goal == "goal_set" else "path"


def metric_keys(task: str | TaskSpec) -> tuple[str, ...]:
    """The keys a task is scored with, in the order ``samenav.score`` prints them (the run report reads the same)."""
    spec = get_task(task) if isinstance(task, str) else task
    if spec.metrics in SCORERS:
        return SCORERS[spec.metrics].keys
    if spec.metrics == "continuous":
        return OBJECTNAV_METRIC_KEYS if continuous_rule(spec) == "objectnav" else CONTINUOUS_METRIC_KEYS
    raise ValueError(f"task {spec.name!r} is never scored (TaskSpec.metrics is {spec.metrics!r})")


def scorer(task: str) -> Scorer:
    """The scorer of ``task``; tasks this module does not score (continuous, augmentation) are an error."""
    spec = get_task(task)
    if spec.metrics not in SCORERS:
        raise ValueError(f"no metrics for task {task!r}; scored tasks: {', '.join(METRIC_KEYS)}")
    return SCORERS[spec.metrics]


def score_episode(
    task: str,
    ep: Episode,
    path: list[str],
    graph: NavGraph,
    *,
    pred_obj_id: str | None = None,
    direction: tuple[float, float] | None = None,
    spl_length: SplLength | None = None,
    soon_wrap_heading: bool = True,
) -> dict[str, float]:
    """Per-episode scores (rates as 0/1, not percent) of an already validated viewpoint path."""
    fn = scorer(task).fn
    mode = spl_length or get_task(task).spl_length
    return fn(ep, path, graph, mode, pred_obj_id=pred_obj_id, direction=direction,
              soon_wrap_heading=soon_wrap_heading)  # fmt: skip


def score_predictions(
    task: str,
    episodes: Sequence[Episode],
    predictions: Iterable[Any],
    graphs: Mapping[str, NavGraph],
    *,
    spl_length: SplLength | None = None,
    soon_wrap_heading: bool = True,
) -> list[dict[str, Any]]:
    """One row per episode (predictions in file order, then missing episodes): instr_id, missing, the scores."""
    scorer(task)
    if spl_length not in (None, "reference", "shortest"):
        raise ValueError(f"spl_length must be 'reference' or 'shortest', got {spl_length!r}")
    by_id: dict[str, Episode] = {}
    for ep in episodes:
        if ep.instr_id in by_id:
            raise ValueError(f"duplicated episode instr_id {ep.instr_id!r} in the annotations")
        by_id[ep.instr_id] = ep
    preds = parse_predictions(predictions, episodes)
    rows = []
    order = list(preds) + [i for i in by_id if i not in preds]
    for instr_id in order:
        ep, pred = by_id[instr_id], preds.get(instr_id)
        graph = graphs[ep.scan]
        if pred is None:
            path = [ep.start_vp]
        else:
            try:
                path = validate_trajectory(graph, pred.trajectory, start=ep.start_vp)
            except TrajectoryError as err:
                raise SubmissionError(f"prediction {instr_id}: field 'trajectory': {err}") from None
        scores = score_episode(
            task, ep, path, graph,
            pred_obj_id=pred.pred_obj_id if pred else None, direction=pred.direction if pred else None,
            spl_length=spl_length, soon_wrap_heading=soon_wrap_heading,
        )  # fmt: skip
        if pred is None:
            scores.update({k: 0.0 for k in scores if k in RATE_KEYS})
        rows.append({"instr_id": instr_id, "missing": pred is None, **scores})
    return rows


def aggregate(task: str, rows: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    """Means over episodes, rates x 100, plus num_episodes and missing."""
    out: dict[str, float] = {}
    for key in scorer(task).keys:
        values = np.asarray([row[key] for row in rows], dtype=np.float64)
        mean = float(np.mean(values)) if len(values) else 0.0
        out[key] = mean * 100 if key in RATE_KEYS else mean
    out["num_episodes"] = len(rows)
    out["missing"] = sum(bool(row["missing"]) for row in rows)
    return out


def evaluate(
    task: str,
    episodes: Sequence[Episode],
    predictions: Iterable[Any],
    graphs: Mapping[str, NavGraph],
    *,
    spl_length: SplLength | None = None,
    soon_wrap_heading: bool = True,
) -> dict[str, float]:
    """Metrics of a whole submission for one task and split (see the module docstring for keys and conventions)."""
    rows = score_predictions(
        task, episodes, predictions, graphs, spl_length=spl_length, soon_wrap_heading=soon_wrap_heading
    )
    return aggregate(task, rows)
