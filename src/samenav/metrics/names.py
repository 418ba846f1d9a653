"""How each metric key of ``metrics.json`` reads: which way is better, and the name tables and reports print.

Rates are in percent, distances in metres. The tables judge claims by these directions and the run report and the
tables print the same names, so both read them from here, below either.
"""

from __future__ import annotations

HIGHER_IS_BETTER = frozenset({"sr", "osr", "spl", "ndtw", "sdtw", "cls", "rgs", "rgspl", "gp", "det_sr"})
LOWER_IS_BETTER = frozenset({"ne"})
NEUTRAL = frozenset({"tl"})

_ARROW = {**{m: "↑" for m in HIGHER_IS_BETTER}, **{m: "↓" for m in LOWER_IS_BETTER}}
_NAMES = {"tl": "TL", "ne": "NE", "sr": "SR", "osr": "OSR", "spl": "SPL", "ndtw": "nDTW", "sdtw": "SDTW", "cls": "CLS",
          "rgs": "RGS", "rgspl": "RGSPL", "gp": "GP", "det_sr": "Det-SR"}  # fmt: skip


def metric_name(metric: str) -> str:
    """The printed name of a metric key with its direction: ``spl`` -> ``SPL↑``, ``ne`` -> ``NE↓``."""
    return _NAMES.get(metric, metric.upper()) + _ARROW.get(metric, "")


__all__ = ["HIGHER_IS_BETTER", "LOWER_IS_BETTER", "NEUTRAL", "metric_name"]
