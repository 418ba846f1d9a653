"""See what a run is doing: the run report (``python -m samenav.report RUN_DIR``), progress that tells the truth,
run names a lab can search. Submodules load on use, so importing the package (the config resolvers do) is cheap.
"""

from __future__ import annotations

from typing import Any


def build_report(*args: Any, **kwargs: Any) -> Any:
    """:func:`samenav.report.page.build_report`."""
    from samenav.report.page import build_report as build

    return build(*args, **kwargs)


def write_run_report(*args: Any, **kwargs: Any) -> Any:
    """:func:`samenav.report.page.write_run_report` (the end of every training and evaluation run)."""
    from samenav.report.page import write_run_report as write

    return write(*args, **kwargs)


__all__ = ["build_report", "write_run_report"]
