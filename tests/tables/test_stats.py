"""Claim verdicts with intervals (``samenav.tables.stats``) on synthetic results whose true gap is known."""

from __future__ import annotations

import numpy as np
import pytest

from samenav.tables.spec import Claim
from samenav.tables.stats import NO_EPISODES, Sample, episode_sample, judge, seeds_to_decide

KEY = "val_unseen/r2r/sr"
BETTER = Claim("A beats B on R2R SR", "better", "a", (KEY,), ("b",), strict=True)


def synthetic(rng: np.random.Generator, p: float, seeds: int, episodes: int, seed_sd: float,
              ids: tuple[str, ...] | None = None) -> list[dict[str, Sample]]:  # fmt: skip
    """Seeds of one row: each seed's success rate is p plus a seed effect; every episode succeeds with that rate."""
    ids = ids or tuple(f"ep{i:04d}" for i in range(episodes))
    out = []
    for _ in range(seeds):
        rate = float(np.clip(p + rng.normal(0, seed_sd), 0, 1))
        values = 100.0 * (rng.random(episodes) < rate)
        out.append({KEY: episode_sample(values.mean(), dict(zip(ids, values)))})
    return out


def test_a_large_gap_is_found_and_its_direction_matters():
    rng = np.random.default_rng(0)
    a, b = synthetic(rng, 0.6, 3, 300, 0.02), synthetic(rng, 0.4, 3, 300, 0.02)
    v = judge(BETTER, {"a": a, "b": b}, ("a", "b"))
    assert v.verdict == "holds" and v.interval[0] > 0 and v.gap == pytest.approx(20, abs=6)
    assert "paired by episode" in v.method and v.n_seeds == 3 and v.seeds_to_decide is None
    flipped = judge(BETTER, {"a": b, "b": a}, ("a", "b"))
    assert flipped.verdict == "contradicted" and flipped.interval[1] < 0
    assert v.text().startswith("holds: gap +")


def shared_difficulty(rng: np.random.Generator, difficulty: np.ndarray, shift: float, seeds: int,
                      seed_sd: float) -> list[dict[str, Sample]]:  # fmt: skip
    """Seeds of one row on one evaluation set: episode i succeeds with probability sigmoid(difficulty_i + shift +
    seed effect), so hard episodes are hard for every row and seed, as in a real evaluation."""
    ids = tuple(f"ep{i:04d}" for i in range(len(difficulty)))
    out = []
    for _ in range(seeds):
        p = 1 / (1 + np.exp(-(difficulty + shift + rng.normal(0, seed_sd))))
        values = 100.0 * (rng.random(len(p)) < p)
        out.append({KEY: episode_sample(values.mean(), dict(zip(ids, values)))})
    return out


def verdict_rates(shift: float, seeds: int, draws: int = 150) -> dict[str, float]:
    rng = np.random.default_rng(1)
    verdicts = []
    for _ in range(draws):
        difficulty = rng.normal(0, 1.5, 300)  # a fresh evaluation set each draw
        rows = {"a": shared_difficulty(rng, difficulty, shift, seeds, 0.2),
                "b": shared_difficulty(rng, difficulty, 0.0, seeds, 0.2)}  # fmt: skip
        verdicts.append(judge(BETTER, rows, ("a", "b"), n_boot=300, rng=rng).verdict)
    return {v: verdicts.count(v) / draws for v in ("holds", "contradicted", "undecided")}


@pytest.mark.parametrize("seeds", [2, 3])
def test_a_zero_gap_is_undecided_at_about_the_nominal_rate(seeds):
    """Both rows draw from the same distribution: the 95 % interval should contain zero about 95 % of the time."""
    rates = verdict_rates(0.0, seeds)
    assert 0.90 <= rates["undecided"] <= 0.995, rates
    assert abs(rates["holds"] - rates["contradicted"]) < 0.05, rates  # no side favoured


def test_a_gap_of_three_seed_spreads_is_found_most_of_the_time_on_three_seeds():
    """Not an interval that never decides: ~12 SR points (a logit shift of 0.6) where seeds differ by ~4.5 points,
    at 3 seeds x 300 episodes (an ideal test at this size finds it ~90 % of the time)."""
    rates = verdict_rates(0.6, 3)
    assert rates["holds"] >= 0.6 and rates["contradicted"] == 0.0, rates


def test_an_undecided_claim_says_how_many_seeds_would_decide_it():
    rng = np.random.default_rng(2)
    a, b = synthetic(rng, 0.52, 2, 100, 0.08), synthetic(rng, 0.48, 2, 100, 0.08)
    v = judge(BETTER, {"a": a, "b": b}, ("a", "b"))
    if v.verdict == "undecided":
        assert v.seeds_to_decide is not None and v.seeds_to_decide > 2
    assert seeds_to_decide(2.0, (-1.0, 5.0), 3) == 7  # half-width 3 at 3 seeds: 3 * (3 / 2)^2 = 6.75
    assert seeds_to_decide(0.0, (-1.0, 1.0), 3) is None and seeds_to_decide(1.0, (-1.0, 3.0), 1) is None


def test_unpaired_rows_and_best_of_several_rows():
    rng = np.random.default_rng(3)
    other_ids = tuple(f"other{i}" for i in range(200))
    rows = {"a": synthetic(rng, 0.7, 2, 200, 0.01), "b": synthetic(rng, 0.3, 2, 200, 0.01, other_ids),
            "c": synthetic(rng, 0.35, 3, 200, 0.01)}  # fmt: skip
    best = Claim("A is best", "best", "a", (KEY,))
    v = judge(best, rows, ("a", "b", "c"))
    assert v.verdict == "holds" and "paired" not in v.method and v.n_seeds == 2
    worst = Claim("C is worst", "worst", "c", (KEY,))
    assert judge(worst, rows, ("a", "b", "c")).verdict in ("undecided", "contradicted")  # b is lower than c


def test_without_per_episode_results_the_seeds_alone_decide_or_it_says_so():
    means = {"a": [{KEY: Sample(61.0)}, {KEY: Sample(60.0)}, {KEY: Sample(62.0)}],
             "b": [{KEY: Sample(40.0)}, {KEY: Sample(41.0)}, {KEY: Sample(39.5)}]}  # fmt: skip
    v = judge(BETTER, means, ("a", "b"))
    assert v.verdict == "holds" and "Welch" in v.method and v.interval[0] > 0
    one = judge(BETTER, {"a": means["a"][:1], "b": means["b"][:1]}, ("a", "b"))
    assert one.verdict == NO_EPISODES and one.interval is None and one.gap == pytest.approx(21.0)
    mixed = {"a": synthetic(np.random.default_rng(4), 0.6, 1, 50, 0.0), "b": means["b"][:1]}
    assert judge(BETTER, mixed, ("a", "b")).verdict == NO_EPISODES  # one row lacks episodes: no fake interval


def test_a_missing_row_is_undecided_with_the_reason():
    rng = np.random.default_rng(5)
    v = judge(BETTER, {"a": synthetic(rng, 0.6, 2, 50, 0.0)}, ("a", "b"))
    assert v.verdict == "undecided" and v.gap is None and "b" in v.note
