"""``python -m samenav.data.check ROOT [layout=NAME] [tasks=a,b] [splits=x,y] [layout.KEY=VALUE ...]``.

List, per task and split, the files of a data root that are found, missing or malformed. A user learns before any
training starts (``NavDataModule.setup`` runs the same check for the tasks it needs) which file of a release is
absent or in the wrong shape. Cheap on real data: annotation files are read through the task's own reader but only
their first records; feature files are opened and their keys compared with the scans of the connectivity; the
graphs are parsed only where a record names them. Exit status 0 when everything asked for is there, 2 otherwise.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from samenav.cli import command_args, parse_key_values
from samenav.data.layout import DataLayout, available_layouts, resolve_layout
from samenav.tasks import TASKS, get_task

SAMPLE_RECORDS = 3  # records read per annotation file (per scene file for ObjectNav)


@dataclass(frozen=True)
class Finding:
    """One file (or folder) the check looked at."""

    task: str  # "" for the files every task shares (connectivity, view features)
    split: str
    what: str
    path: Path
    status: str  # "ok" | "missing" | "malformed"
    detail: str = ""

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def line(self, root: Path) -> str:
        try:
            shown = str(self.path.relative_to(root))
        except ValueError:
            shown = str(self.path)
        label = f"{self.task} {self.split}".strip() or "shared"
        detail = f": {self.detail}" if self.detail else ""
        return f"{self.status:<9} {label:<22} {self.what:<16} {shown}{detail}"


def _message(err: BaseException) -> str:
    text = str(err.args[0]) if isinstance(err, KeyError) and err.args else str(err)
    return text.splitlines()[0] if text else type(err).__name__


def _scans(layout: DataLayout) -> tuple[Finding, list[str], Any]:
    from samenav.sim.graph import Connectivity

    folder = layout.connectivity
    if not folder.is_dir():
        return Finding("", "", "connectivity", folder, "missing"), [], None
    try:
        graphs = Connectivity.load(folder)
        if graphs.scans:
            graphs[graphs.scans[0]]  # parse one graph: a malformed format shows here
    except (ValueError, OSError, KeyError) as err:
        return Finding("", "", "connectivity", folder, "malformed", _message(err)), [], None
    return Finding("", "", "connectivity", folder, "ok", f"{len(graphs.scans)} scans"), list(graphs.scans), graphs


def _features(path: Path, what: str, task: str, scans: Sequence[str], need_all: bool) -> Finding:
    """An HDF5 file or LMDB folder keyed ``{scan}_{viewpoint}`` (``samenav.sim.features.feature_format``): its keys
    must cover the scans (all of them for view features; object files skip viewpoints without objects, so any scan
    key counts) and its first value must read (``store[scan, vp]``)."""
    from samenav.sim.features import FeatureStore, ObjectStore, feature_format

    if not path.exists():
        return Finding(task, "", what, path, "missing")
    try:
        kind = feature_format(path)
        with (ObjectStore if task else FeatureStore)(path, cache_size=0) as store:
            keys = list(store.file)
            keyed = {k.rpartition("_")[0] for k in keys}
            if keys:
                scan, _, vp = keys[0].rpartition("_")
                store[scan, vp]
    except (OSError, ValueError, KeyError) as err:
        hint = "not an HDF5 file: " if isinstance(err, OSError) and path.is_file() else ""
        return Finding(task, "", what, path, "malformed", hint + _message(err))
    absent = [s for s in scans if s not in keyed]
    if scans and (absent if need_all else len(absent) == len(scans)):
        shown = ", ".join(absent[:5]) + (f" (+{len(absent) - 5} more)" if len(absent) > 5 else "")
        return Finding(task, "", what, path, "malformed", f"no '{{scan}}_{{viewpoint}}' keys for scans {shown}")
    return Finding(task, "", what, path, "ok", f"{kind}, {len(scans) - len(absent)} of {len(scans)} scans")


def _annotations(layout: DataLayout, task: str, split: str, graphs: Any) -> Finding:
    from samenav.data.readers import read_episodes

    if not has_split(layout, task, split):
        known = ", ".join(layout.task_splits(task))
        return Finding(task, split, "annotations", layout.root, "missing",
                       f"layout {layout.name!r} has no {split!r} split for {task} (it has {known})")  # fmt: skip
    path = layout.annotations(task, split)
    if not path.exists():
        return Finding(task, split, "annotations", path, "missing")
    try:
        episodes = read_episodes(task, split, layout, graphs=graphs, limit=SAMPLE_RECORDS)
    except FileNotFoundError as err:  # a file the reader needs beside the annotations (REVERIE's BBoxes.json)
        return Finding(task, split, "annotations", path, "missing", _message(err))
    except (ValueError, KeyError, OSError) as err:
        return Finding(task, split, "annotations", path, "malformed", _message(err))
    if not episodes and get_task(task).file_format != "rxr":  # RxR guide files may hold no English record
        return Finding(task, split, "annotations", path, "malformed", "no records")
    return Finding(task, split, "annotations", path, "ok", f"first {len(episodes)} episodes read")


def has_split(layout: DataLayout, task: str, split: str) -> bool:
    names = layout.task_splits(task)
    return task not in layout.splits or split in names or split in names.values()


def requested_splits(layout: DataLayout, task: str, splits: Iterable[str] | None, strict: bool) -> list[str]:
    """The splits to check for ``task``: all it has, or those asked for (only those it has unless ``strict``)."""
    if splits is None:
        return list(layout.task_splits(task))
    return [s for s in splits if strict or has_split(layout, task, s)]


def check(
    layout: DataLayout,
    tasks: Iterable[str] | None = None,
    splits: Iterable[str] | Mapping[str, Iterable[str]] | None = None,
) -> list[Finding]:
    """Findings for the shared files and every (task, split) asked for.

    Args:
        tasks: task names (default: every task; then ``splits`` only checks the tasks that have those splits).
        splits: split names for every task, or task -> split names (default: the splits the layout gives each task).
    """
    strict = tasks is not None
    tasks = list(TASKS if tasks is None else tasks)
    for task in tasks:
        get_task(task)
    conn, scans, graphs = _scans(layout)
    out = [conn, _features(layout.path("view_features"), "view features", "", scans, need_all=True)]
    for task in tasks:
        path = layout.object_features(task)
        if path is not None:
            out.append(_features(path, "object features", task, scans, need_all=False))
        asked = splits.get(task) if isinstance(splits, Mapping) else splits
        for split in requested_splits(layout, task, asked, strict):
            out.append(_annotations(layout, task, split, graphs))
    return out


def needed_files(layout: DataLayout) -> list[tuple[str, str]]:
    """``(task, files)`` rows: what each task needs under ``layout``, split names as the files spell them (the
    table of docs/real-data.md)."""

    def with_splits(task: str) -> str:
        names = layout.task_splits(task)
        pattern = layout.annotation_pattern(task)
        named = layout.files.get(task, {})
        plain = [names[s] for s in names if s not in named]
        spelled = plain[0] if len(plain) == 1 else "{" + ",".join(plain) + "}"
        text = pattern.replace("{split}", spelled) if plain else pattern
        extra = [f"{path} ({split})" for split, path in named.items()]
        return ", ".join([text] * bool(plain) + extra)

    rows = [("every task", f"{layout.connectivity_dir}/{{scans.txt,{{scan}}_connectivity.json}}, "
                           f"{layout.view_features}")]  # fmt: skip
    for task in TASKS:
        spec = get_task(task)
        shared = {"connectivity_dir", "view_features"}  # listed once, in the first row
        keys = [k for k in (*spec.reader_files.values(), spec.object_features) if k is not None and k not in shared]
        files = ", ".join([with_splits(task), *(str(getattr(layout, k)) for k in keys)])
        if spec.file_format == "scenes":
            files += " (one {scan}.json per scene)"
        rows.append((task, files))
    return rows


def report(layout: DataLayout, findings: Sequence[Finding]) -> str:
    counts = {s: sum(f.status == s for f in findings) for s in ("ok", "missing", "malformed")}
    lines = [f"data root {layout.root} (layout {layout.name})"]
    lines += [f"  {f.line(layout.root)}" for f in findings]
    lines.append(f"{len(findings)} checked: {counts['ok']} ok, {counts['missing']} missing, "
                 f"{counts['malformed']} malformed")  # fmt: skip
    return "\n".join(lines)


def problems(layout: DataLayout, findings: Sequence[Finding]) -> str:
    """The lines of what is missing or malformed (what training stops with)."""
    return "\n".join(f"  {f.line(layout.root)}" for f in findings if not f.ok)


def _split_list(value: str) -> list[str]:
    return [v for v in (x.strip() for x in value.split(",")) if v]


USAGE = "usage: python -m samenav.data.check ROOT [layout=NAME] [tasks=a,b] [splits=x,y] [layout.KEY=VALUE ...]"


def parse(argv: Sequence[str]) -> tuple[DataLayout, list[str] | None, list[str] | None]:
    """``ROOT`` then ``key=value`` arguments; unknown keys are errors naming the valid ones."""
    valid = f"layout ({', '.join(available_layouts())}), tasks, splits, layout.KEY"
    given, opts = parse_key_values([*argv[:1], *(a.lstrip("+") for a in argv[1:])], USAGE,
                                   ("layout", "tasks", "splits", "layout.", "data.layout."), valid)  # fmt: skip
    root = Path(given).expanduser()
    name = opts.pop("layout", "samenav")
    tasks = _split_list(opts.pop("tasks")) if "tasks" in opts else None
    splits = _split_list(opts.pop("splits")) if "splits" in opts else None
    overrides = {key.rpartition("layout.")[2]: value for key, value in opts.items()}
    if not root.is_dir():
        raise ValueError(f"data root {root} does not exist")
    return DataLayout.preset(name, root, **overrides), tasks, splits


def main(argv: Sequence[str] | None = None) -> int:
    args = command_args(argv, USAGE, __doc__)
    if args is None:
        return 0
    try:
        layout, tasks, splits = parse(args)
        findings = check(layout, tasks, splits)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(report(layout, findings))
    return 0 if all(f.ok for f in findings) else 2


__all__ = ["Finding", "check", "main", "needed_files", "problems", "report", "resolve_layout"]

if __name__ == "__main__":
    sys.exit(main())
