"""``python -m samenav.tables.compare RUN_A RUN_B [--task T ...] [--metric M] [--split S]``: the gap between two
runs, or two groups of seeds, with its 95 % interval and a verdict — the tool for one's own ablation.

RUN_A and RUN_B are each a run folder (with ``metrics.json``), several separated by commas, or a folder whose
``seed*/`` subfolders are the runs (a row of ``experiments/runs/<profile>/<table>/``). Every run must be finished
and is checked as the tables check it (step budget, config hash, per-episode results matching ``metrics.json``).
The interval comes from :mod:`samenav.tables.stats` (a hierarchical bootstrap over seeds and episodes, paired by
episode when both sides were evaluated on the same episodes). The gap is A - B in the metric's units; the verdict
says which side is better (for NE, lower is better) when the interval excludes zero, else ``undecided`` with about
how many seeds per side would decide it.

Bad input (a folder that is no finished run, a refused record, a key no run has, runs of different code versions
without ``--allow-mixed-versions``) is one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from samenav.tables.collect import METRICS_FILE, SeedRun, mean_std, read_run
from samenav.tables.spec import HIGHER_IS_BETTER, LOWER_IS_BETTER, Claim
from samenav.tables.stats import N_BOOT, Verdict, judge


class CompareError(ValueError):
    """Input the comparison cannot use; the message names the folder or key."""


def run_folders(arg: str) -> list[Path]:
    """The run folders one side names: comma-separated folders, a folder of ``seed*/`` runs expanded."""
    out: list[Path] = []
    for part in (p for p in arg.split(",") if p.strip()):
        path = Path(part.strip())
        if (path / METRICS_FILE).is_file():
            out.append(path)
        elif path.is_dir() and (seeds := sorted(p for p in path.glob("seed*") if (p / METRICS_FILE).is_file())):
            out.extend(seeds)
        else:
            raise CompareError(f"{path}: no {METRICS_FILE} here nor in seed*/ subfolders")
    if not out:
        raise CompareError(f"{arg!r}: no run folders")
    return out


def load_side(arg: str) -> list[SeedRun]:
    """Every run of one side, finished and accepted (or a CompareError naming the first that is not)."""
    runs = []
    for path in run_folders(arg):
        run = read_run(path, seed=-1)
        if run.status != "done":
            why = (run.reason or "not finished").splitlines()[0]
            raise CompareError(f"{path / METRICS_FILE}: {'refused' if run.refused else run.status}: {why}")
        runs.append(run)
    return runs


def keys_for(a: Sequence[SeedRun], b: Sequence[SeedRun], split: str, tasks: Sequence[str], metric: str) -> list[str]:
    """``split/task/metric`` keys every run of both sides has (all tasks they share when none is named)."""
    runs = [*a, *b]
    if tasks:
        keys = [f"{split}/{t}/{metric}" for t in tasks]
        for key in keys:
            lacking = [str(r.path) for r in runs if key not in r.metrics]
            if lacking:
                raise CompareError(f"{key}: not in {METRICS_FILE} of {', '.join(lacking)}")
        return keys
    common = set.intersection(*(set(r.metrics) for r in runs))
    keys = sorted(k for k in common if k.startswith(f"{split}/") and k.endswith(f"/{metric}"))
    if not keys:
        raise CompareError(f"no {split}/<task>/{metric} key that every run has")
    return keys


def compare_key(a: Sequence[SeedRun], b: Sequence[SeedRun], key: str, n_boot: int = N_BOOT) -> Verdict:
    """The verdict of "A is better than B on ``key``" (gap > 0: A better, in the metric's better direction)."""
    claim = Claim(f"A better than B on {key}", "better", "A", (key,), ("B",), strict=True)
    samples = {"A": [{key: r.sample(key)} for r in a], "B": [{key: r.sample(key)} for r in b]}
    return judge(claim, samples, ("A", "B"), n_boot=n_boot)


def describe(key: str, a: Sequence[SeedRun], b: Sequence[SeedRun], v: Verdict) -> list[str]:
    """Lines for one key: both sides' mean ± std (n), A - B with its interval, the verdict and how it was made."""
    metric = key.rsplit("/", 1)[-1]
    sign = 1.0 if metric in HIGHER_IS_BETTER else -1.0  # the verdict's gap is signed "better"; print A - B

    def side(runs: Sequence[SeedRun]) -> str:
        mean, std = mean_std([r.metrics[key] for r in runs])
        return f"{mean:.2f}" + ("" if std is None else f" ± {std:.2f}") + f" (n={len(runs)})"

    head = f"{key}: A {side(a)}, B {side(b)}"
    if v.gap is None:
        return [f"{head}; {v.text()}"]
    diff = f"A - B = {sign * v.gap:+.2f}"
    if v.interval is not None:
        lo, hi = sorted(sign * x for x in v.interval)
        diff += f" [{lo:+.2f}, {hi:+.2f}]"
    direction = "lower" if metric in LOWER_IS_BETTER else "higher"
    word = {"holds": f"A better ({direction} {metric})", "contradicted": f"B better ({direction} {metric})"}
    lines = [f"{head}; {diff} -> {word.get(v.verdict, v.verdict)}"]
    how = [v.method] if v.method != "none" else []
    if v.seeds_to_decide is not None:
        how.append(f"~{v.seeds_to_decide} seeds per side would decide it at this variance")
    if v.note:
        how.append(v.note)
    if how:
        lines.append("  " + "; ".join(how))
    return lines


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m samenav.tables.compare", description=__doc__.split("\n\n")[0])
    p.add_argument("run_a", help="run folder(s) of side A: DIR, DIR1,DIR2, or a folder of seed*/ runs")
    p.add_argument("run_b", help="run folder(s) of side B, as RUN_A")
    p.add_argument("--task", action="append", default=[], help="task (repeatable); default: every shared task")
    p.add_argument("--metric", default="sr", help="metric key of metrics.json (default sr)")
    p.add_argument("--split", default="val_unseen", help="evaluation split (default val_unseen)")
    p.add_argument("--allow-mixed-versions", action="store_true", help="compare runs of different code versions")
    p.add_argument("--n-boot", type=int, default=N_BOOT, help=f"bootstrap replicates (default {N_BOOT})")
    return p.parse_args(argv)


def compare(args: argparse.Namespace) -> list[str]:
    """The report's lines (CompareError on bad input)."""
    a, b = load_side(args.run_a), load_side(args.run_b)
    versions = sorted({r.code for r in [*a, *b]})
    if len(versions) > 1 and not args.allow_mixed_versions:
        per = "; ".join(f"{side}: {', '.join(sorted({r.code for r in runs}))}" for side, runs in (("A", a), ("B", b)))
        raise CompareError(f"the runs come from different code versions ({per}); pass --allow-mixed-versions")
    lines = [f"A: {len(a)} run(s), B: {len(b)} run(s); code {' / '.join(versions)}"
             + (" (mixed, allowed)" if len(versions) > 1 else "")]  # fmt: skip
    for key in keys_for(a, b, args.split, args.task, args.metric):
        lines += describe(key, a, b, compare_key(a, b, key, args.n_boot))
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        lines = compare(args)
    except (CompareError, ValueError) as e:
        print(f"compare: {e}", file=sys.stderr)
        return 2
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
