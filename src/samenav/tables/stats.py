"""Intervals and verdicts for claims: a hierarchical bootstrap over seeds and, within each seed, episodes.

A claim's gap (:func:`samenav.tables.claims.claim_gap`, > 0 when it holds) is a function of the rows' means. Its
uncertainty has two sources: which training seeds the rows got (seed-to-seed spread) and which episodes the
evaluation drew (evaluation noise). One bootstrap replicate resamples both, as the data were produced: for each row,
its seeds with replacement; for each resampled seed, its episodes with replacement; the row's mean is the mean over
its resampled seeds of their resampled episode means. Where rows share an evaluation set (the same instr_ids of a
split and task) the episode draw is shared by them (paired by episode: the same hard episodes count against every
row, so they cancel in the gap). The 95 % interval is the 2.5 and 97.5 percentiles of the gap over the replicates.

Verdict: ``holds`` when the interval excludes zero on the claimed side, ``contradicted`` when it excludes zero on
the other side, else ``undecided`` — with how many seeds per row would roughly decide it at the measured variance
(the interval narrows as one over the square root of the seeds).

Runs without per-episode results (records older than ``episodes.jsonl.gz``) fall back to the seeds alone, when every
row has two or more: each pairwise gap gets a Welch t interval on the per-seed means, and the claim's interval runs
from the smallest lower bound to the smallest upper bound (the gap is the smallest pairwise one). With fewer seeds
the verdict is ``undecided (no per-episode results)`` and there is no interval.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from samenav.tables.claims import claim_gap, claim_rows
from samenav.tables.spec import HIGHER_IS_BETTER, Claim

LEVEL = 0.95
Z = 1.959963984540054  # the normal quantile of a two-sided 95 % interval
N_BOOT = 2000
BOOT_SEED = 20240611  # fixed: re-rendering a table gives the same intervals
VERDICTS = ("holds", "contradicted", "undecided")
NO_EPISODES = "undecided (no per-episode results)"


@dataclass(frozen=True)
class Sample:
    """One finished run's numbers for one ``split/task/metric`` key: its mean (``metrics.json``) and, when the run
    wrote them, every episode's value with the episodes' instr_ids (sorted by instr_id)."""

    mean: float
    ids: tuple[str, ...] | None = None
    values: np.ndarray | None = None

    @property
    def has_episodes(self) -> bool:
        return self.values is not None and self.ids is not None and len(self.ids) > 0


RowSamples = Sequence[Mapping[str, Sample]]  # one mapping (key -> Sample) per finished seed of a row


@dataclass(frozen=True)
class Verdict:
    """A claim judged with its interval: ``verdict`` is one of :data:`VERDICTS` or :data:`NO_EPISODES`."""

    verdict: str
    gap: float | None
    interval: tuple[float, float] | None
    method: str
    n_seeds: int  # the fewest finished seeds among the claim's rows
    seeds_to_decide: int | None = None  # roughly how many seeds per row would decide an undecided claim
    note: str = ""

    def text(self, decimals: int = 1) -> str:
        """``holds: gap +3.2 [+1.1, +5.0] (bootstrap ...)`` or the reason there is no interval."""
        if self.gap is None:
            return f"{self.verdict} ({self.note})" if self.note else self.verdict
        out = f"{self.verdict}: gap {self.gap:+.{decimals}f}"
        if self.interval is not None:
            out += f" [{self.interval[0]:+.{decimals}f}, {self.interval[1]:+.{decimals}f}]"
        return out


def _judge(lo: float, hi: float) -> str:
    return "holds" if lo > 0 else "contradicted" if hi < 0 else "undecided"


def seeds_to_decide(gap: float, interval: tuple[float, float], n_seeds: int) -> int | None:
    """Seeds per row at which an interval of this width, shrinking as 1/sqrt(seeds), would exclude zero; None when
    it cannot be said (one seed: no seed-to-seed variance measured; a gap of zero)."""
    half = (interval[1] - interval[0]) / 2
    if n_seeds < 2 or gap == 0 or not math.isfinite(half):
        return None
    return max(n_seeds + 1, math.ceil(n_seeds * (half / abs(gap)) ** 2))


def _signed(key: str, value: np.ndarray | float) -> np.ndarray | float:
    return value if key.rsplit("/", 1)[-1] in HIGHER_IS_BETTER else -value


def _eval_set(key: str) -> str:
    return key.rsplit("/", 1)[0]  # split/task: the episodes a key is measured on


Replicates = dict[str, dict[str, np.ndarray]]  # row -> key -> bootstrap replicates of the row's mean


def bootstrap_means(samples: Mapping[str, RowSamples], keys: Sequence[str], n_boot: int = N_BOOT,
                    rng: np.random.Generator | None = None) -> tuple[Replicates, bool]:  # fmt: skip
    """Replicates of every row's mean on every key (row -> key -> array of ``n_boot``), and whether every
    evaluation set was shared by all rows (paired by episode). Every sample must have per-episode values."""
    rng = rng if rng is not None else np.random.default_rng(BOOT_SEED)
    rows = list(samples)
    seed_draws = {r: rng.integers(0, len(samples[r]), size=(n_boot, len(samples[r]))) for r in rows}
    out: Replicates = {r: {} for r in rows}
    paired_all = True
    for group in sorted({_eval_set(k) for k in keys}):
        group_keys = [k for k in keys if _eval_set(k) == group]
        ids = {samples[r][j][k].ids for r in rows for j in range(len(samples[r])) for k in group_keys}
        paired = len(ids) == 1
        paired_all = paired_all and paired
        slots = max(len(samples[r]) for r in rows)
        shared = None
        if paired:
            n_ep = len(next(iter(ids)) or ())
            shared = [rng.integers(0, n_ep, size=(n_boot, n_ep))] * slots  # one draw: seeds x episodes are crossed
        for r in rows:
            seeds = samples[r]
            own = None
            if not paired:
                sizes = {len(s[k].ids or ()) for s in seeds for k in group_keys}
                if len({s[k].ids for s in seeds for k in group_keys}) != 1:
                    raise ValueError(f"{group}: the seeds of one row were evaluated on different episodes")
                n_ep = sizes.pop()
                own = [rng.integers(0, n_ep, size=(n_boot, n_ep))] * len(seeds)
            draws = shared if paired else own
            assert draws is not None
            for k in group_keys:
                table = np.stack([np.asarray(s[k].values, dtype=np.float64) for s in seeds])  # (seeds, episodes)
                total = np.zeros(n_boot)
                for j in range(len(seeds)):
                    total += table[seed_draws[r][:, j][:, None], draws[j]].mean(axis=1)
                out[r][k] = total / len(seeds)
    return out, paired_all


def _calibrated(gap: float, reps: np.ndarray, seeds: Sequence[int]) -> tuple[float, float]:
    """``gap ± z x SE``, SE the replicates' standard deviation widened by sqrt(n / (n - 1)) (n: the fewest seeds of a
    row) for the bootstrap's shrinkage of a spread measured on n seeds.

    Measured on synthetic rows with a zero true gap (tests/tables/test_stats.py, docs/tables.md): a plain percentile
    interval is far too narrow on 2 seeds when seeds differ (80-87 % coverage for a nominal 95 %); this one covers
    95-98 % there, and more (up to 100 %) where the evaluation noise dominates, which the two-level resampling
    counts at both levels — it errs towards "undecided", never towards a verdict."""
    n = min(seeds)
    se = float(np.std(reps, ddof=1)) if len(reps) > 1 else 0.0
    if n >= 2:
        se *= math.sqrt(n / (n - 1))
    return gap - Z * se, gap + Z * se


def _welch(a: Sequence[float], b: Sequence[float]) -> tuple[float, float]:
    """95 % Welch t interval of mean(a) - mean(b)."""
    from scipy import stats

    va, vb = np.var(a, ddof=1) / len(a), np.var(b, ddof=1) / len(b)
    diff = float(np.mean(a) - np.mean(b))
    se = math.sqrt(va + vb)
    if se == 0:
        return diff, diff
    df = (va + vb) ** 2 / (va**2 / (len(a) - 1) + vb**2 / (len(b) - 1))
    t = float(stats.t.ppf(0.5 + LEVEL / 2, df))
    return diff - t * se, diff + t * se


def _seed_interval(claim: Claim, samples: Mapping[str, RowSamples], others: Sequence[str]) -> tuple[float, float]:
    """Smallest lower and upper bounds of the pairwise Welch intervals behind the claim's gap (seeds only)."""

    def scores(row: str, keys: Sequence[str]) -> list[float]:
        return [float(np.mean([_signed(k, s[k].mean) for k in keys])) for s in samples[row]]

    lows, highs = [], []
    for key_set in ([claim.keys] if claim.reduce == "mean" else [(k,) for k in claim.keys]):
        mine = scores(claim.row, key_set)
        for o in others:
            theirs = scores(o, key_set)
            lo, hi = _welch(theirs, mine) if claim.kind == "worst" else _welch(mine, theirs)
            lows.append(lo - claim.margin)
            highs.append(hi - claim.margin)
    return min(lows), min(highs)


def judge(claim: Claim, samples: Mapping[str, RowSamples], rows: tuple[str, ...], n_boot: int = N_BOOT,
          rng: np.random.Generator | None = None) -> Verdict:  # fmt: skip
    """The claim's verdict with the gap's interval (module docstring); ``samples`` holds every row of the table
    that has finished seeds, ``rows`` the table's rows eligible for best / worst."""
    involved = (claim.row, *claim_rows(claim, rows))
    usable: dict[str, list[Mapping[str, Sample]]] = {}
    for r in involved:
        usable[r] = [s for s in samples.get(r, ()) if all(k in s for k in claim.keys)]
    missing = [r for r in involved if not usable[r]]
    if missing:
        return Verdict("undecided", None, None, "none", 0, note=f"no finished run with these numbers: "
                       f"{', '.join(missing)}")  # fmt: skip
    n_seeds = min(len(v) for v in usable.values())
    point = {r: {k: float(np.mean([s[k].mean for s in v])) for k in claim.keys} for r, v in usable.items()}
    gap = float(claim_gap(claim, point, rows))
    if all(s[k].has_episodes for v in usable.values() for s in v for k in claim.keys):
        means, paired = bootstrap_means(usable, claim.keys, n_boot, rng)
        reps = np.asarray(claim_gap(claim, means, rows))
        lo, hi = _calibrated(gap, reps, [len(v) for v in usable.values()])
        method = f"bootstrap over seeds and episodes{' (paired by episode)' if paired else ''}"
        note = "1 seed per row: the interval covers evaluation noise only" if n_seeds < 2 else ""
    elif n_seeds >= 2:
        lo, hi = _seed_interval(claim, usable, involved[1:])
        method, note = "Welch t over seeds (no per-episode results)", ""
    else:
        return Verdict(NO_EPISODES, gap, None, "none", n_seeds, note="one seed per row and no per-episode "
                       "results: no interval")  # fmt: skip
    verdict = _judge(lo, hi)
    more = seeds_to_decide(gap, (lo, hi), n_seeds) if verdict == "undecided" else None
    return Verdict(verdict, gap, (lo, hi), method, n_seeds, more, note)


def episode_sample(mean: float, episodes: Mapping[str, float] | None) -> Sample:
    """A :class:`Sample` from a run's mean and its per-episode values by instr_id (None: not recorded)."""
    if not episodes:
        return Sample(float(mean))
    ids = tuple(sorted(episodes))
    return Sample(float(mean), ids, np.asarray([episodes[i] for i in ids], dtype=np.float64))
