"""Score a submission file offline: ``python -m samenav.score --data-dir D --task T --split S --preds P.json``.

Reads the split's annotations and the connectivity graphs under the data root D (laid out like DUET's
``datasets/`` folder, see ``samenav.data.layout.DataLayout``) and prints one JSON object of metrics on stdout,
keyed as ``samenav.metrics.evaluate`` documents (rates in percent, lengths in metres). Bad input ends with a
one-line error naming the file and the field, and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from samenav.data.layout import DataLayout, available_layouts
from samenav.data.readers import read_episodes
from samenav.metrics.evaluate import RXR_KEY_FORMS, SubmissionError, evaluate, match_rxr_ids
from samenav.sim.graph import Connectivity
from samenav.tasks import get_task, task_names

USER_ERRORS = (ValueError, KeyError, OSError)


class ScoreError(Exception):
    """A user error, already phrased with the file it is about."""


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m samenav.score", description=__doc__.splitlines()[0])
    parser.add_argument("--data-dir", type=Path, default=Path("."), help="data root laid out like DUET's datasets/")
    parser.add_argument("--task", required=True, choices=task_names(lambda spec: spec.metrics is not None))
    parser.add_argument("--split", required=True, help="e.g. val_seen, val_unseen (the annotation file's split)")
    parser.add_argument("--preds", required=True, type=Path, help="submission JSON: [{instr_id, trajectory}, ...]")
    parser.add_argument("--layout", default="samenav", choices=available_layouts(),
                        help="file names of the data root: samenav (default), duet, scalevln, same (docs/data.md)")
    parser.add_argument("--annotations", type=Path, help="annotation file (ObjectNav: folder) instead of the layout's")
    parser.add_argument("--connectivity", type=Path, help="connectivity folder instead of the layout's")
    parser.add_argument("--bboxes", type=Path, help="REVERIE BBoxes.json instead of the layout's")
    parser.add_argument(
        "--spl-length",
        choices=["reference", "shortest"],
        help="SPL's L: reference path length (DUET) or d(start, goal) (official R2R); default: each task's evaluation",
    )
    parser.add_argument(
        "--soon-raw-polygon",
        action="store_true",
        help="SOON detection on the raw normalised polygon as DUET tests it (wrong for boxes straddling heading 0)",
    )
    return parser.parse_args(argv)


def load_predictions(path: Path) -> list:
    try:
        preds = json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: predictions file not found") from None
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: not valid JSON ({err})") from None
    if not isinstance(preds, list):
        raise ValueError(f"{path}: expected a JSON list of {{instr_id, trajectory}} objects")
    return preds


def score(args: argparse.Namespace) -> dict[str, float]:
    spec = get_task(args.task)
    if args.bboxes is not None and "bboxes" not in spec.reader_files:
        takes = [t for t in task_names() if "bboxes" in get_task(t).reader_files]
        raise ValueError(f"--bboxes only applies to --task {' | '.join(takes)}")
    layout = DataLayout.preset(args.layout, args.data_dir)
    graphs = Connectivity.load(args.connectivity or layout.connectivity)
    annotations = args.annotations or layout.annotations(args.task, args.split)
    episodes = read_episodes(args.task, args.split, layout, annotations=annotations, bboxes=args.bboxes, graphs=graphs)
    preds = load_predictions(args.preds)
    try:
        if spec.file_format == "rxr":  # RxR's three ways of keying a prediction
            preds, form = match_rxr_ids(preds, episodes)
            print(f"{args.task}: predictions keyed by {RXR_KEY_FORMS[form]}", file=sys.stderr)
        if spec.continuous:  # low-level paths in the continuous world (a generated data root)
            from samenav.metrics.continuous import evaluate_continuous
            from samenav.world.source import continuous_world

            return evaluate_continuous(episodes, preds, continuous_world(args.data_dir, graphs))
        return evaluate(
            args.task, episodes, preds, graphs, spl_length=args.spl_length, soon_wrap_heading=not args.soon_raw_polygon
        )
    except SubmissionError as err:
        raise ScoreError(f"{args.preds}: {err}") from None
    except USER_ERRORS as err:  # an episode that cannot be scored
        raise ScoreError(f"{annotations}: {_message(err)}") from None


def _message(err: BaseException) -> str:
    # KeyError's str() is the repr of its argument: show the plain message
    return str(err.args[0]) if isinstance(err, KeyError) and err.args else str(err)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        metrics = score(args)
    except (ScoreError, *USER_ERRORS) as err:
        print(f"error: {_message(err)}", file=sys.stderr)
        return 2
    print(json.dumps(metrics))
    return 0


if __name__ == "__main__":
    sys.exit(main())
