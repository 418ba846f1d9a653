"""Training-step speed against the CPU's FLOP bound, training iterations/s, evaluation episodes/s, time shares.

Issue 5's reference measure, ``step``: language encoding + 7 navigation steps, forward and backward, batch 16,
40-token instructions, 36 views, teacher forcing with the "spl" expert toward a far goal (so every element takes all
7 steps), on synthetic grid scans with 768-d view features (DUET's ViT-B/16 features). Models:

- ``duet_256``: DUET's public 256-hidden model (2 text, 1 panorama, 2 + 2 cross-modal layers); its public code needs
  1.46 s on this machine; goal <= 0.5 s;
- ``paper``: the 768-hidden paper-size model (``conf/model/duet_base``); goal within 1.25x of its FLOP bound.

The FLOP bound = the step's FLOPs (``torch.utils.flop_counter`` over forward + backward: matmuls and attention)
divided by the fp32 matmul throughput measured in the same run (best of ten 2048^3 products, torch's threads; the
better of the measurements before and after the steps).
Our step computes only the outputs the heads read in the last cross-modal layer of each branch, so it does fewer
FLOPs than DUET's step: ``duet_gflop`` / ``duet_flop_bound_s`` / ``ratio_to_duet_bound`` count DUET's step.
``dense_medium``: the dense step with ``matmul_precision=medium`` (bf16 products, fp32 sums: AMX on CPUs that have
it), against the same fp32 bound.

``iterations`` (tiny, small, paper): one DAgger iteration on the generated tiny world — teacher rollout (0.2) +
sampled rollout (1.0), run as one rollout of both copies of the batch as training does, backward, AdamW step —
per second (``nav_steps``: the joint rollout's steps); ``eval``: greedy (argmax) episodes per second at batch 16.
Each with the share of time in the environment + observation batching + graph memory + expert ("agent") versus the
policy's calls and backward ("model").

    python benchmarks/bench_train.py [--world DIR] [--repeats N] [--skip-paper]  -> benchmarks/results/train.json
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from bench_rollout import Timers, dagger_loss, instrumented, load_world

from samenav.train.compute import configure, matmul_precision

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results" / "train.json"
BATCH = 16
TOKENS = 40
STEPS = 7
VIEW_DIM = 768
DUET_256 = {"hidden_size": 256, "num_heads": 8, "ffn_size": 1024, "num_text_layers": 2, "num_pano_layers": 1,
            "num_local_layers": 2, "num_global_layers": 2}  # fmt: skip
STEP_MODELS: dict[str, tuple[str, dict[str, Any]]] = {"duet_256": ("small", DUET_256), "paper": ("duet_base", {})}
SIZES = ("tiny", "small", "paper")
CONFIG = {"tiny": "tiny", "small": "small", "paper": "duet_base"}
AGENT_PARTS = ("env", "batching", "graph_memory", "expert")


def matmul_gflops(n: int = 2048, repeats: int = 10) -> float:
    """Best fp32 ``n x n @ n x n`` throughput, GFLOP/s, with torch's current thread count."""
    a, b = torch.randn(n, n), torch.randn(n, n)
    a @ b
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - start)
    return 2 * n**3 / best / 1e9


# -- synthetic scans for the reference step ----------------------------------------------------------------------
def grid_scans(num_scans: int = 4, side: int = 8, spacing: float = 2.0, seed: int = 0) -> Any:
    """``side x side`` grids (4- and diagonal neighbours, jittered positions): deep enough for 7 one-hop steps."""
    from samenav.sim.graph import Connectivity, NavGraph

    rng = np.random.default_rng(seed)
    n = side * side
    xy = np.stack(np.divmod(np.arange(n), side)[::-1], 1) * spacing
    adj = np.zeros((n, n), dtype=bool)
    for i in range(n):
        x, y = i % side, i // side
        for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):
            if 0 <= x + dx < side and 0 <= y + dy < side:
                adj[i, (y + dy) * side + x + dx] = adj[(y + dy) * side + x + dx, i] = True
    graphs = []
    for s in range(num_scans):
        pos = np.concatenate([xy + rng.normal(0, 0.2, (n, 2)), np.zeros((n, 1))], 1)
        graphs.append(NavGraph(f"grid{s}", [f"grid{s}_{i:02d}" for i in range(n)], pos, adj))
    return Connectivity.from_graphs(graphs)


def reference_setup(seed: int = 0) -> tuple[Any, Any, list]:
    """Grid scans, random 768-d view features, 16 episodes with 40-token instructions and a far goal each."""
    from samenav.data.episode import Episode
    from samenav.sim.env import NavBatchEnv

    graphs = grid_scans(seed=seed)
    rng = np.random.default_rng(seed)
    views = {(s, vp): rng.standard_normal((36, VIEW_DIM)).astype(np.float32)
             for s in graphs for vp in graphs[s].viewpoints}  # fmt: skip
    episodes = []
    for b in range(BATCH):
        scan = f"grid{b % len(graphs)}"
        vps = graphs[scan].viewpoints
        start, goal = vps[b % 8], vps[-1 - b % 8]  # opposite corners: >= 7 hops apart
        ids = (101, *rng.integers(1000, 30000, TOKENS - 2).tolist(), 102)
        episodes.append(Episode(task="r2r", instr_id=f"ref_{b}", scan=scan, start_vp=start, heading=0.0,
                                instruction="", instr_encoding=ids, path=(start, goal), goal_vps=(goal,)))  # fmt: skip
    return graphs, NavBatchEnv(graphs, views), episodes


# -- measurements -------------------------------------------------------------------------------------------------
def build(config: str, overrides: dict[str, Any], img_dim: int, moe: dict[str, Any] | None) -> torch.nn.Module:
    from samenav.models import build_policy

    torch.manual_seed(0)
    policy = build_policy(config, moe=moe, img_feat_dim=img_dim, text_init=None, **overrides)
    return policy.train()


def reference_step(policy: torch.nn.Module, env: Any, episodes: list) -> torch.Tensor:
    """The step's loss (navigation + balance); raises unless the walk took its ``STEPS`` navigation steps."""
    from samenav.agent.rollout import rollout

    out = rollout(policy, env, episodes, mode="teacher", teacher="spl", max_steps=STEPS)
    if out.num_steps != STEPS:
        raise RuntimeError(f"the reference step took {out.num_steps} navigation steps, expected {STEPS}")
    return out.nav_loss + out.balance_loss


def count_flops(fn: Callable[[], torch.Tensor]) -> float:
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as counter:
        fn().backward()
    return float(counter.get_total_flops())


def step_flops(policy: torch.nn.Module, step: Callable[[], torch.Tensor]) -> dict[str, float]:
    """GFLOP of ``step`` (forward and backward) as we run it, and as DUET's own step: ``readout`` off computes every
    token's output in the last cross-modal layers, as DUET does, where we compute only the rows the heads read."""
    policy.zero_grad(set_to_none=True)
    flops = count_flops(step)
    policy.zero_grad(set_to_none=True)
    policy.readout = False
    try:
        duet_flops = count_flops(step)
    finally:
        policy.readout = True
        policy.zero_grad(set_to_none=True)
    return {"gflop": round(flops / 1e9, 2), "duet_gflop": round(duet_flops / 1e9, 2)}


def timed(fn: Callable[[Timers], float], repeats: int) -> tuple[float, dict[str, float]]:
    """Best of ``repeats`` (after one warm-up) with that run's component times."""
    fn(Timers())
    best, parts = float("inf"), {}
    for _ in range(repeats):
        timers = Timers()
        elapsed = fn(timers)
        if elapsed < best:
            best, parts = elapsed, dict(timers.total)
    return best, parts


def shares(total: float, parts: dict[str, float]) -> dict[str, Any]:
    agent = sum(parts.get(k, 0.0) for k in AGENT_PARTS)
    model = sum(v for k, v in parts.items() if k.startswith("model."))
    return {"breakdown_s": {k: round(v, 4) for k, v in sorted(parts.items())},
            "agent_share": round(agent / total, 3), "model_share": round(model / total, 3),
            "other_share": round(1 - (agent + model) / total, 3)}  # fmt: skip


def measure_step(name: str, moe: dict[str, Any] | None, repeats: int) -> dict[str, Any]:
    config, overrides = STEP_MODELS[name]
    _, env, episodes = reference_setup()
    policy = build(config, overrides, VIEW_DIM, moe)

    def run(timers: Timers) -> float:
        policy.zero_grad(set_to_none=True)
        with instrumented(timers, policy, env):
            start = time.perf_counter()
            loss = reference_step(policy, env, episodes)
            t0 = time.perf_counter()
            loss.backward()
            timers.total["model.backward"] += time.perf_counter() - t0
            return time.perf_counter() - start

    seconds, parts = timed(run, repeats)
    flops = step_flops(policy, lambda: reference_step(policy, env, episodes))
    return {"config": config, "overrides": overrides, "moe": moe, "seconds": round(seconds, 4), **flops,
            "achieved_gflops": round(flops["gflop"] / seconds, 1), **shares(seconds, parts)}  # fmt: skip


def with_bounds(row: dict[str, Any], gflops: float) -> dict[str, Any]:
    """The FLOP bounds of a step row at ``gflops`` fp32 matmul throughput (ours and DUET's step)."""
    bound, duet_bound = row["gflop"] / gflops, row["duet_gflop"] / gflops
    return {**row, "matmul_gflops": gflops, "flop_bound_s": round(bound, 6),
            "ratio_to_bound": round(row["seconds"] / bound, 3), "duet_flop_bound_s": round(duet_bound, 6),
            "ratio_to_duet_bound": round(row["seconds"] / duet_bound, 3)}  # fmt: skip


def measure_training(size: str, world: Path, moe: dict[str, Any] | None, repeats: int) -> dict[str, Any]:
    """DAgger iterations/s and greedy evaluation episodes/s on the tiny world's R2R episodes."""
    from samenav.agent.rollout import rollout

    _, env, episodes = load_world(world)
    rng = np.random.default_rng(0)
    batch = [episodes[i] for i in rng.choice(len(episodes), BATCH, replace=len(episodes) < BATCH)]
    policy = build(CONFIG[size], {}, env.views.feature_dim, moe)
    optim = torch.optim.AdamW(policy.parameters(), lr=1e-5)
    gen = torch.Generator().manual_seed(0)

    def train_iter(timers: Timers) -> float:
        with instrumented(timers, policy, env):
            start = time.perf_counter()
            loss, out = dagger_loss(policy, env, batch, gen)
            t0 = time.perf_counter()
            loss.backward()
            timers.total["model.backward"] += time.perf_counter() - t0
            t0 = time.perf_counter()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), 2.0)
            optim.step()
            optim.zero_grad(set_to_none=True)
            timers.total["model.optimizer"] += time.perf_counter() - t0
            timers.total["num_steps"] += out.num_steps
            return time.perf_counter() - start

    def eval_batch(timers: Timers) -> float:
        policy.eval()
        try:
            with instrumented(timers, policy, env):
                start = time.perf_counter()
                out = rollout(policy, env, batch, mode="argmax")
                timers.total["num_steps"] += out.num_steps
                return time.perf_counter() - start
        finally:
            policy.train()

    result: dict[str, Any] = {"config": CONFIG[size], "moe": moe,
                              "parameters": sum(p.numel() for p in policy.parameters())}  # fmt: skip
    for key, fn in (("train", train_iter), ("eval", eval_batch)):
        seconds, parts = timed(fn, repeats)
        steps = int(parts.pop("num_steps", 0))
        rate = {"iterations_per_s": round(1 / seconds, 3)} if key == "train" else {
            "episodes_per_s": round(BATCH / seconds, 2)}  # fmt: skip
        result[key] = {"seconds": round(seconds, 4), "nav_steps": steps, **rate, **shares(seconds, parts)}
    return result


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", type=Path, default=None, help="an existing tiny world root (else generated)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--skip-paper", action="store_true", help="leave out the paper-size model (slow on CPU)")
    parser.add_argument("--sizes", nargs="*", default=list(SIZES), choices=SIZES, help="models of the it/s table")
    parser.add_argument("--steps", nargs="*", default=list(STEP_MODELS), choices=list(STEP_MODELS),
                        help="models of the reference-step table")
    parser.add_argument("--moe", default="multi/query", help="routing/position of the SAME MoE, or 'none' (dense)")
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's own choice)")
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    routing, _, position = args.moe.partition("/")
    moe = None if routing == "none" else {"routing": routing, "position": position or "query"}

    results: dict[str, Any] = {"torch": torch.__version__, "threads": torch.get_num_threads(), "cpus": os.cpu_count(),
                               "load_avg_1min": os.getloadavg()[0], "batch": BATCH, "tokens": TOKENS,
                               "nav_steps": STEPS, "goals": {"duet_256_s": 0.5, "paper_ratio_to_bound": 1.25},
                               "duet_public_s": {"duet_256": 1.46, "paper": 13.8}, "step": {}, "sizes": {}}  # fmt: skip
    configure()  # what samenav.train does first (glibc keeps freed memory); fp32 matmuls in fp32
    results["matmul_gflops"] = round(matmul_gflops(), 1)
    with matmul_precision("medium"):
        results["matmul_gflops_medium"] = round(matmul_gflops(), 1)
    for name in args.steps:
        if name == "paper" and args.skip_paper:
            continue
        variants = (("dense", None, "highest"), ("same", moe, "highest"), ("dense_medium", None, "medium"))
        for variant, m, precision in variants:
            with matmul_precision(precision):
                r = measure_step(name, m, args.repeats)
            r["matmul_precision"] = precision  # the bound stays the fp32 one: "medium" may go below it
            results["step"][f"{name}/{variant}"] = r
            print(f"step {name}/{variant}: {r['seconds']:.3f} s, {r['gflop']} GFLOP (DUET's step {r['duet_gflop']}), "
                  f"agent {r['agent_share']:.0%}", flush=True)  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        root = args.world
        if root is None:
            from samenav.world import generate

            root = generate("tiny", Path(tmp) / "world", seed=0)
        for size in args.sizes:
            if size == "paper" and args.skip_paper:
                continue
            results["sizes"][size] = r = measure_training(size, Path(root), moe, max(1, args.repeats - 1))
            print(f"{size}: {r['train']['iterations_per_s']} it/s (agent {r['train']['agent_share']:.0%}), "
                  f"eval {r['eval']['episodes_per_s']} episodes/s (agent {r['eval']['agent_share']:.0%})", flush=True)
    results["matmul_gflops_after"] = round(matmul_gflops(), 1)  # contention check: both should agree
    # the bound takes the better measurement: a product slowed by a busy moment would flatter every ratio
    peak = max(results["matmul_gflops"], results["matmul_gflops_after"])
    for key, row in results["step"].items():
        results["step"][key] = r = with_bounds(row, peak)
        print(f"step {key}: {r['seconds']:.3f} s, bound {r['flop_bound_s']:.3f} s (x{r['ratio_to_bound']}); "
              f"DUET's step: bound {r['duet_flop_bound_s']:.3f} s (x{r['ratio_to_duet_bound']})", flush=True)
    write(results)
    return results


def write(results: dict[str, Any]) -> None:
    """Atomically update ``results/train.json``: rows not measured this time keep their earlier values."""
    if RESULTS.exists():
        old = json.loads(RESULTS.read_text())
        for table in ("step", "sizes"):
            results[table] = {**old.get(table, {}), **results[table]}
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    tmp_path = RESULTS.with_suffix(".json.tmp")
    tmp_path.write_text(json.dumps(results, indent=2) + "\n")
    tmp_path.replace(RESULTS)


if __name__ == "__main__":
    main()
