"""``python -m samenav.report RUN_DIR [data=DIR] [episodes=N] [out=DIR]``

A run as one HTML page: curves, metrics, experts, paths.

Writes ``RUN_DIR/report/index.html`` (or ``out=DIR/index.html``) with its PNG figures beside it: training curves,
validation over steps, final metrics, expert usage and a few episodes per task drawn with their reference and
predicted paths. ``data=DIR`` points at the data folder when the run's own (``config.json``'s ``data.root`` /
``data.world_dir``) has moved. Open the page from disk in any browser. Exit status 2 when RUN_DIR is not a folder
or an option is wrong; whatever the folder lacks is said on the page.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

from samenav.cli import command_args, parse_key_values

OPTIONS = ("data", "episodes", "out")
USAGE = "usage: python -m samenav.report RUN_DIR [data=DIR] [episodes=N] [out=DIR]"


def main(argv: Sequence[str] | None = None) -> int:
    args = command_args(argv, USAGE, __doc__)
    if args is None:
        return 0
    try:
        run_dir, opts = parse_key_values(args, USAGE, OPTIONS)
    except ValueError as err:
        print(err if str(err) == USAGE else f"error: {err}", file=sys.stderr)
        return 2
    try:
        episodes = int(opts.get("episodes", "2"))
        if episodes < 0:
            raise ValueError
    except ValueError:
        print(f"error: episodes={opts['episodes']!r}: expected a whole number >= 0", file=sys.stderr)
        return 2
    from samenav.report.page import build_report

    try:
        index = build_report(Path(run_dir), data=opts.get("data"), out_dir=opts.get("out"), episodes_per_task=episodes)
    except FileNotFoundError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(index)
    return 0


if __name__ == "__main__":
    sys.exit(main())
