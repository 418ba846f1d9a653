"""Check the paper's claims on a table of means — ours, and the paper's own numbers as a control.

A claim is judged on means only; ``gap`` (how far the claimed row is ahead, in the metric's units, positive when the
claim holds) lets a reader see whether it holds by a hair or clearly. A claim whose numbers are missing is
``undetermined``, never ``holds``; so is one where every row has the same number on every key (an untrained smoke
run scores 0 everywhere, and "ties count" must not turn that into agreement with the paper).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from samenav.tables.spec import HIGHER_IS_BETTER, Claim

Values = Mapping[str, Mapping[str, Any]]  # row id -> metrics key -> mean, or an array of bootstrap means (None: none)


@dataclass(frozen=True)
class ClaimResult:
    """Outcome of one claim: ``holds`` is True / False, or None when a number it needs is missing."""

    claim: Claim
    holds: bool | None
    gap: float | None
    detail: str

    @property
    def verdict(self) -> str:
        return {True: "holds", False: "does not hold", None: "undetermined"}[self.holds]


def _score(values: Values, row: str, keys: tuple[str, ...], key: str | None) -> Any:
    """Signed score (higher = better) of ``row`` on one key, or the mean over ``keys`` when ``key`` is None (numbers
    or numpy arrays of bootstrap replicates alike)."""
    ks = keys if key is None else (key,)
    scores = []
    for k in ks:
        v = values.get(row, {}).get(k)
        if v is None:
            return None
        scores.append(v if k.rsplit("/", 1)[-1] in HIGHER_IS_BETTER else -v)
    return sum(scores) / len(scores)


def claim_rows(claim: Claim, rows: tuple[str, ...]) -> tuple[str, ...]:
    """The rows ``claim`` compares its row against: its ``than`` / ``among``, else every other eligible row."""
    others = claim.others or tuple(r for r in rows if r != claim.row)
    return tuple(r for r in others if r != claim.row)


def claim_gap(claim: Claim, values: Values, rows: tuple[str, ...]) -> Any:
    """The claim's gap (> 0 when it holds: the smallest margin over its keys, less ``margin``), computed elementwise
    so that arrays of bootstrap replicates give one gap per replicate; None when a number is missing."""
    others = claim_rows(claim, rows)
    gaps = []
    for key in (None,) if claim.reduce == "mean" else claim.keys:
        mine = _score(values, claim.row, claim.keys, key)
        theirs = [_score(values, o, claim.keys, key) for o in others]
        if mine is None or any(t is None for t in theirs):
            return None
        stacked = np.stack([np.asarray(t, dtype=np.float64) for t in theirs])
        gap = stacked.min(axis=0) - mine if claim.kind == "worst" else mine - stacked.max(axis=0)
        gaps.append(gap - claim.margin)
    return np.stack(gaps).min(axis=0)


def check_claim(claim: Claim, values: Values, rows: tuple[str, ...]) -> ClaimResult:
    """Judge ``claim`` on ``values``; ``rows`` are the table's rows eligible by default for best / worst."""
    others = claim_rows(claim, rows)
    per_key: tuple[str | None, ...] = (None,) if claim.reduce == "mean" else claim.keys
    missing: list[str] = []
    all_equal = True
    for key in per_key:
        label = key or f"mean({', '.join(claim.keys)})"
        mine = _score(values, claim.row, claim.keys, key)
        theirs = {o: _score(values, o, claim.keys, key) for o in others}
        absent = [claim.row] * (mine is None) + [o for o, s in theirs.items() if s is None]
        if absent:
            missing.append(f"{label}: no number for {', '.join(absent)}")
            continue
        all_equal = all_equal and all(s == mine for s in theirs.values())
    if missing:
        return ClaimResult(claim, None, None, "; ".join(missing))
    if all_equal:
        return ClaimResult(claim, None, 0.0, "every row has the same number: nothing to compare")
    # > 0 when the claim holds: ahead of every other row (best / better) or behind all of them (worst)
    worst_gap = float(claim_gap(claim, values, rows))
    holds = worst_gap > 0 if claim.strict else worst_gap >= 0
    tie = "" if claim.strict else " (ties count)"
    return ClaimResult(claim, holds, worst_gap, f"smallest margin {worst_gap:+.2f}{tie}")


def check_claims(claims: tuple[Claim, ...], values: Values, rows: tuple[str, ...]) -> list[ClaimResult]:
    """Judge every claim of a table."""
    return [check_claim(c, values, rows) for c in claims]
