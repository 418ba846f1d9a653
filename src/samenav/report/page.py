"""The run report: one static HTML page (``<run dir>/report/index.html``) with its figures as PNG files beside it.

Sections, each drawn from what the run folder holds, each saying what is missing instead of failing the page:

* summary — run name, status, profile, steps, times (``metrics.json``'s ``run`` record, ``config.json``);
* training — losses, DAgger's loss parts, the MoE balance loss, the learning rate (``csv/metrics.csv``);
* validation — SR / SPL per task and the selection score over steps (the same CSV);
* metrics — the final numbers per split and task (``metrics.json``);
* routing — expert usage per task and per navigation step (``routing_eval.json``, else ``routing_val.json``:
  :mod:`samenav.tables.figures` draws it);
* episodes — for a few episodes per task, the house top-down with the reference and the predicted path, the
  instruction and where the agent stopped (``submissions/``, drawn by :mod:`samenav.world.plot`).

The page needs no server: it opens from disk, images are referenced by relative file names.
"""

from __future__ import annotations

import html
import json
import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from samenav.data.episode import SPLITS, TASKS

log = logging.getLogger(__name__)

REPORT_DIR = "report"
INDEX = "index.html"
METRICS_FILE = "metrics.json"
CONFIG_FILE = "config.json"
SUBMISSIONS = "submissions"
SECTIONS = ("summary", "training", "validation", "metrics", "routing", "episodes")
EPISODES_PER_TASK = 2
SPLIT_ORDER = ("val_unseen", "val_seen", "test", "train")  # which split's submissions the episodes come from
COUNT_KEYS = ("num_episodes", "missing")

CSS = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 1150px; color: #222; background: #fff; }
h1 { font-size: 1.5em; margin-bottom: 0.2em; } h2 { border-bottom: 1px solid #ccc; margin-top: 1.6em; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0 1em; }
td, th { border: 1px solid #ccc; padding: 2px 6px; text-align: right; } th { background: #f2f2f2; }
td:first-child, th:first-child { text-align: left; }
img.figure { max-width: 100%; border: 1px solid #ddd; margin: 0.4em 0; display: block; }
p.missing { color: #8a4b00; background: #fff4e0; padding: 4px 8px; border-left: 4px solid #e0a030; }
div.episode { margin: 1em 0 1.6em; } p.caption { font-size: 0.9em; margin: 0.2em 0; }
nav a { margin-right: 1em; } code { font-size: 0.9em; }
"""


@dataclass
class Section:
    id: str
    title: str
    parts: list[str] = field(default_factory=list)

    def add(self, text: str) -> None:
        self.parts.append(text)

    def missing(self, text: str) -> None:
        """What the run folder lacks for this section, shown on the page (and logged)."""
        log.info("report %s: %s", self.id, text)
        self.parts.append(f'<p class="missing">{html.escape(text)}</p>')

    def image(self, path: Path, alt: str) -> None:
        """A figure beside the page, by its relative name; a click opens it at full size."""
        src = html.escape(path.name)
        self.parts.append(f'<a href="{src}"><img class="figure" src="{src}" alt="{html.escape(alt)}"></a>')

    def render(self) -> str:
        body = "\n".join(self.parts)
        return f'<section id="{self.id}">\n<h2>{html.escape(self.title)}</h2>\n{body}\n</section>'


def _read_json(path: Path) -> tuple[Any, str | None]:
    """(data, None), or (None, why not) for a missing or damaged file."""
    if not path.is_file():
        return None, f"no {path.name} in {path.parent}"
    try:
        return json.loads(path.read_text()), None
    except (OSError, ValueError) as err:
        return None, f"{path}: not readable JSON ({err})"


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = "\n".join("<tr>" + "".join(f"<td>{html.escape(_fmt(v))}</td>" for v in r) + "</tr>" for r in rows)
    return f"<table>\n<tr>{head}</tr>\n{body}\n</table>"


def _cell(value: float | None, metric: str) -> float | int | None:
    return int(value) if value is not None and metric in COUNT_KEYS else value


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.2f}"
    return "" if value is None else str(value)


# -- sections ----------------------------------------------------------------------------------------------------
def summary_section(run_dir: Path, metrics: Mapping[str, Any] | None, config: Mapping[str, Any] | None,
                    metrics_problem: str | None) -> Section:  # fmt: skip
    from samenav.report.progress import format_duration

    sec = Section("summary", "Run")
    run = dict((metrics or {}).get("run") or {})
    cfg = config or {}
    rows = [
        ("run name", cfg.get("run_name")),
        ("group / tags", " / ".join([str(cfg.get("run_group") or ""), ", ".join(map(str, cfg.get("run_tags") or []))])),
        ("folder", str(run_dir.resolve())),
        ("status", run.get("status")),
        ("profile", run.get("profile") or cfg.get("profile_name")),
        ("seed", run.get("seed", cfg.get("seed"))),
        ("training steps", run.get("global_step")),
        ("training time", format_duration(run.get("train_time_s")) if run.get("train_time_s") is not None else None),
        ("wall time", format_duration(run.get("wall_time_s")) if run.get("wall_time_s") is not None else None),
        ("evaluated checkpoint", run.get("eval_checkpoint") or run.get("ckpt")),
        ("code", code.get("version") if isinstance(code := run.get("code"), Mapping) else code),
        ("policy", run.get("policy")),
        ("error", run.get("error")),
    ]
    sec.add(_table(("", ""), [(k, v) for k, v in rows if v not in (None, "", " / ")]))
    if metrics_problem:
        sec.missing(f"{metrics_problem}: no final metrics or run record")
    if config is None:
        sec.missing(f"no {CONFIG_FILE} (nor a config in {METRICS_FILE}): run name and data folder unknown")
    return sec


def training_sections(run_dir: Path, out: Path) -> tuple[Section, Section]:
    from samenav.report.curves import CSV_FILE, read_csv_log, training_figure, validation_figure

    train = Section("training", "Training curves")
    val = Section("validation", "Validation during training")
    path = run_dir / CSV_FILE
    try:
        csv_log = read_csv_log(path)
    except FileNotFoundError:
        for sec in (train, val):
            sec.missing(f"no training log {path} (an evaluation run, or logger=none)")
        return train, val
    except OSError as err:
        for sec in (train, val):
            sec.missing(f"{path}: not readable ({err})")
        return train, val
    for problem in csv_log.problems[:10]:
        train.missing(problem)
    if len(csv_log.problems) > 10:
        train.missing(f"... and {len(csv_log.problems) - 10} more damaged rows or values in {path}")
    fig, absent = training_figure(csv_log, out / "training.png")
    if fig is None:
        train.missing(f"{path} has no training series (train/loss, train/balance, train/lr)")
    else:
        train.image(fig, "training losses, balance loss and learning rate over steps")
        for title in absent:
            train.missing(f"{path}: no series for the {title} panel")
    vfig = validation_figure(csv_log, out / "validation.png")
    if vfig is None:
        val.missing(f"{path} has no validation columns ({{split}}/{{task}}/sr)")
    else:
        val.image(vfig, "validation SR and SPL per task over steps")
    return train, val


def metric_order(task: str) -> tuple[str, ...]:
    """The task's metrics in the order ``samenav.score`` prints them (``metric_keys``, the scoring's own list); none
    for a task this install does not score (its columns then come in sorted order)."""
    from samenav.metrics.evaluate import metric_keys

    try:
        return metric_keys(task)
    except ValueError:
        return ()


def metrics_section(metrics: Mapping[str, Any] | None, problem: str | None) -> Section:
    from samenav.metrics.names import metric_name

    sec = Section("metrics", "Final metrics per task and split")
    if metrics is None:
        sec.missing(problem or f"no {METRICS_FILE}")
        return sec
    per: dict[str, dict[str, dict[str, float]]] = {}
    for key, value in metrics.items():
        parts = key.split("/")
        if len(parts) == 3 and isinstance(value, int | float):
            per.setdefault(parts[0], {}).setdefault(parts[1], {})[parts[2]] = float(value)
    if not per:
        status = (metrics.get("run") or {}).get("status")
        sec.missing(f"{METRICS_FILE} holds no split/task/metric numbers (run status: {status})")
        return sec
    for split in sorted(per, key=lambda s: SPLITS.index(s) if s in SPLITS else len(SPLITS)):
        tasks = sorted(per[split], key=lambda t: TASKS.index(t) if t in TASKS else len(TASKS))
        cols: list[str] = []
        for task in tasks:
            for m in (*metric_order(task), *sorted(per[split][task])):
                if m in per[split][task] and m not in cols and m not in COUNT_KEYS:
                    cols.append(m)
        cols += [c for c in COUNT_KEYS if any(c in per[split][t] for t in tasks)]
        rows = [[task, *(_cell(per[split][task].get(c), c) for c in cols)] for task in tasks]
        score = metrics.get(f"{split}/score")
        title = f"<h3>{html.escape(split)}" + (f" — selection score {score:.2f}" if isinstance(score, float) else "")
        sec.add(title + "</h3>")
        sec.add(_table(["task", *(metric_name(c) if c not in COUNT_KEYS else c for c in cols)], rows))
    return sec


def routing_section(run_dir: Path, out: Path) -> Section:
    from samenav.report.routing import ROUTING_STATS_FILES, find_routing_stats, load_routing_stats, routing_figure

    sec = Section("routing", "Expert usage (MoE routing)")
    path = find_routing_stats(run_dir)
    if path is None:
        sec.missing(f"no routing statistics ({' / '.join(ROUTING_STATS_FILES)}) in {run_dir}: a dense model, the "
                    "random policy, or no evaluation yet")  # fmt: skip
        return sec
    try:
        stats = load_routing_stats(path)
    except ValueError as err:
        sec.missing(str(err))
        return sec
    what = "final evaluation" if path.name == ROUTING_STATS_FILES[0] else "last validation"
    sec.add(f"<p>From <code>{html.escape(path.name)}</code> ({what}): left, the share of top-k selections of each "
            "expert per task; then, per task, the share at each navigation step.</p>")  # fmt: skip
    png = routing_figure(stats, out / "routing.png", title=f"expert usage, {what}")
    sec.image(png, "expert usage per task and navigation step")
    return sec


def data_root(run_dir: Path, config: Mapping[str, Any] | None, override: Path | None) -> Path | None:
    """Where the run's episodes live: ``override``, else the config's ``data.root`` / ``data.world_dir``."""
    if override is not None:
        return Path(override)
    data = (config or {}).get("data") or {}
    root = data.get("root") or data.get("world_dir")
    return None if not root else Path(root).expanduser()


def _submission_split(sub_dir: Path, task: str) -> str | None:
    return next((s for s in SPLIT_ORDER if (sub_dir / f"submit_{task}_{s}.json").is_file()), None)


def episodes_section(run_dir: Path, out: Path, config: Mapping[str, Any] | None, root: Path | None,
                     per_task: int) -> Section:  # fmt: skip
    import numpy as np

    from samenav.data.layout import DataLayout
    from samenav.data.readers import read_episodes
    from samenav.metrics.navigation import ERROR_MARGIN, distance_to_goal
    from samenav.sim.continuous import CONTINUOUS_TASKS
    from samenav.sim.coords import from_habitat
    from samenav.sim.graph import Connectivity
    from samenav.world.build import MANIFEST, rebuild_house
    from samenav.world.plot import check_prediction, check_trace, figure, load_predictions, save

    sec = Section("episodes", "Episodes: reference and predicted paths")
    sub_dir = run_dir / SUBMISSIONS
    if not sub_dir.is_dir():
        sec.missing(f"no {sub_dir} (the run wrote no submissions: evaluate=false, or it did not finish)")
        return sec
    if root is None or not root.is_dir():
        sec.missing(f"data folder {root} not found: the houses cannot be drawn (python -m samenav.report RUN_DIR "
                    "data=DIR)")  # fmt: skip
        return sec
    layout = DataLayout(root)
    try:
        graphs = Connectivity.load(layout.connectivity)
    except Exception as err:  # any unreadable graph folder is said on the page
        sec.missing(f"{layout.connectivity}: {err}")
        return sec
    generated = (root / MANIFEST).is_file()
    sec.add(f"<p>The first {per_task} episodes of each task (data: <code>{html.escape(str(root))}</code>). Red: the "
            "reference path from the start (circle) to its end (star); green rings: goal viewpoints; orange, dashed: "
            "the agent's path, with a cross where it stopped.</p>")  # fmt: skip
    houses: dict[str, Any] = {}
    for task in TASKS:
        split = _submission_split(sub_dir, task)
        if split is None:
            continue
        path = sub_dir / f"submit_{task}_{split}.json"
        try:
            preds = load_predictions(path)
            episodes = read_episodes(task, split, layout, graphs=graphs)
        except Exception as err:  # a bad submission / annotation file is named
            sec.missing(f"{task} {split}: {err}")
            continue
        shown = [ep for ep in episodes if ep.instr_id in preds][:per_task]
        if not shown:
            sec.missing(f"{path}: none of its {len(preds)} predictions is an episode of {task} {split} in {root}")
            continue
        sec.add(f"<h3>{html.escape(task)} — {html.escape(split)}</h3>")
        for i, ep in enumerate(shown):
            graph = graphs.get(ep.scan) if ep.scan in graphs else None
            if graph is None:
                sec.missing(f"{task} {ep.instr_id}: scan {ep.scan} has no connectivity in {layout.connectivity}")
                continue
            continuous = task in CONTINUOUS_TASKS
            try:  # a continuous episode's path is its low-level positions, a discrete one's its viewpoints
                trace = check_trace(path, preds, ep) if continuous else None
                vps = None if continuous else check_prediction(path, preds, ep, graph, split)
            except ValueError as err:
                sec.missing(str(err))
                continue
            if generated and ep.scan not in houses:
                houses[ep.scan] = rebuild_house(root, ep.scan)
            fig = figure(graph, houses.get(ep.scan), ep, vps, title=f"{task} {split} {ep.instr_id}",
                         path_floors_only=True, trace=trace)  # fmt: skip
            png = save(fig, out / f"episode_{task}_{i}.png", dpi=90)
            if trace is not None:
                goal = ep.extra.get("goals") or ()
                where = f"stopped after {len(trace) - 1} low-level moves"
                if goal:
                    d = float(np.linalg.norm(trace[-1] - from_habitat(goal[0]["position"])))
                    where += f", {d:.1f} m in a straight line from the goal"
            else:
                assert vps is not None
                where = f"stopped at <code>{html.escape(vps[-1])}</code> after {len(vps) - 1} moves"
                if ep.goal_vps:
                    d = distance_to_goal(graph, vps[-1], ep.goal_vps)
                    where += f", {d:.1f} m from the nearest goal ({'success' if d <= ERROR_MARGIN else 'failure'})"
            obj = preds[ep.instr_id].get("predObjId")
            if ep.obj_id is not None and "predObjId" in preds[ep.instr_id]:
                where += f"; object {html.escape(str(obj))} (target {html.escape(str(ep.obj_id))})"
            sec.add(f'<div class="episode"><p class="caption"><b>{html.escape(ep.instr_id)}</b> '
                    f"({html.escape(ep.scan)}): {html.escape(ep.instruction)}</p>"
                    f'<p class="caption">{where}</p>')  # fmt: skip
            sec.image(png, f"{task} {ep.instr_id}: house top-down with reference and predicted paths")
            sec.add("</div>")
    return sec


# -- the page ----------------------------------------------------------------------------------------------------
def build_report(run_dir: str | Path, *, data: str | Path | None = None, out_dir: str | Path | None = None,
                 episodes_per_task: int = EPISODES_PER_TASK,
                 config: Mapping[str, Any] | None = None) -> Path:  # fmt: skip
    """Write ``<out_dir or run_dir/report>/index.html`` and its PNGs; returns the page's path.

    ``config`` is the run's resolved config where the folder has no ``config.json`` (an evaluation run passes its own).

    Raises ``FileNotFoundError`` only when ``run_dir`` is not a folder; everything else that is missing or
    damaged is said on the page.
    """
    started = time.perf_counter()
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"run folder {run_dir} does not exist")
    out = Path(out_dir) if out_dir is not None else run_dir / REPORT_DIR
    out.mkdir(parents=True, exist_ok=True)
    for old in out.glob("*.png"):  # figures of an earlier report that this one may not redraw
        old.unlink()
    metrics, metrics_problem = _read_json(run_dir / METRICS_FILE)
    if metrics is not None and not isinstance(metrics, dict):
        metrics, metrics_problem = None, f"{run_dir / METRICS_FILE}: expected a JSON object"
    saved, _ = _read_json(run_dir / CONFIG_FILE)
    if isinstance(saved, dict):
        config = saved
    elif config is None and metrics:
        config = (metrics.get("run") or {}).get("config")
    train, val = training_sections(run_dir, out)
    root = data_root(run_dir, config, Path(data) if data else None)
    sections = [
        summary_section(run_dir, metrics, config, metrics_problem),
        train,
        val,
        metrics_section(metrics, metrics_problem),
        routing_section(run_dir, out),
        episodes_section(run_dir, out, config, root, int(episodes_per_task)),
    ]
    name = (config or {}).get("run_name") or run_dir.name
    nav = " ".join(f'<a href="#{s.id}">{html.escape(s.title)}</a>' for s in sections)
    page = (f"<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>samenav report: {html.escape(str(name))}</title>\n<style>{CSS}</style>\n</head>\n<body>\n"
            f"<h1>samenav run report: {html.escape(str(name))}</h1>\n<nav>{nav}</nav>\n"
            + "\n".join(s.render() for s in sections)
            + f"\n<p><small>written by python -m samenav.report in {time.perf_counter() - started:.1f} s</small></p>"
            "\n</body>\n</html>\n")  # fmt: skip
    index = out / INDEX
    tmp = out / f".{INDEX}.tmp"
    tmp.write_text(page)
    tmp.replace(index)
    return index


def write_run_report(run_dir: str | Path, enabled: bool = True, config: Mapping[str, Any] | None = None) -> Path | None:
    """The end-of-run report (training and evaluation call this): a failure to draw it is logged as a warning
    naming the error, never raised, so a finished run's results are not lost to a figure."""
    if not enabled:
        return None
    try:
        index = build_report(run_dir, config=config)
    except Exception as err:  # results are written; say why there is no report
        log.warning("run report not written for %s: %s: %s", run_dir, type(err).__name__, err)
        return None
    log.info("run report: %s", index)
    return index


__all__ = ["SECTIONS", "build_report", "write_run_report"]
