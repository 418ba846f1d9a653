"""Policy speed: forward + backward of one navigation step at batch 16, dense DUET vs every MoE position.

One navigation step = ``encode_panorama`` (36 views + 8 objects) + ``navigate`` (global branch over a 12-node
map, local branch over [stop] + the panorama, fusion, object grounding), then backward of the summed scores and
the balance loss. The instruction (40 tokens) is encoded once beforehand, as the agent does per episode; its
keys / values are projected inside the step (the first step of an episode: no ``TextState.cache`` hit).
Inputs come from ``samenav.models.synthetic`` (contract-valid, random). Best of ``--repeats`` after warm-up,
CPU, one torch thread by default (``--threads``); variants are timed in interleaved rounds; the ratio uses process
CPU time (robust on a shared machine), wall time is recorded too.

Rows: for ``tiny`` and ``small`` the dense model, SAME routing (``multi``) at query / kv / ffn with 8 experts
top-2, token routing at ffn, and query experts with 4 / 8 / 16 experts (the cost must not grow with E at fixed k).
``ratio`` = time / dense time of the same model. Goal (issue 4): SAME query 8x top-2 <= 1.15x dense.

    python benchmarks/bench_model.py [--repeats N] [--models tiny small]   -> benchmarks/results/model.json
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import torch

from samenav.models import MoEConfig, build_policy
from samenav.models.synthetic import nav_inputs_from_panorama, random_panorama, random_text

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results" / "model.json"
BATCH = 16
GOAL = 1.15
# (label, moe) rows; None = dense DUET
VARIANTS: list[tuple[str, MoEConfig | None]] = [
    ("dense", None),
    ("multi/query E=4", MoEConfig(routing="multi", position="query", num_experts=4)),
    ("multi/query E=8", MoEConfig(routing="multi", position="query", num_experts=8)),
    ("multi/query E=16", MoEConfig(routing="multi", position="query", num_experts=16)),
    ("multi/kv E=8", MoEConfig(routing="multi", position="kv", num_experts=8)),
    ("multi/ffn E=8", MoEConfig(routing="multi", position="ffn", num_experts=8)),
    ("token/ffn E=8", MoEConfig(routing="token", position="ffn", num_experts=8)),
]


def make_step(model: str, moe: MoEConfig | None) -> Callable[[], None]:
    """One navigation step of a freshly built policy (fixed inputs), forward + backward."""
    torch.manual_seed(0)
    policy = build_policy(model, moe=moe, text_init=None)
    policy.train()
    text_in = random_text(BATCH, max_len=40, seed=1)
    pano_in = random_panorama(BATCH, img_dim=policy.pano_embeddings.img_linear.in_features, num_objects=8, seed=2)
    with torch.no_grad():
        text = policy.encode_text(text_in)
        nav = nav_inputs_from_panorama(pano_in, policy.encode_panorama(pano_in), num_nodes=12, seed=3)

    def one_step() -> None:
        pano = policy.encode_panorama(pano_in)
        nav.local_embeds = torch.cat([pano.embeds.new_zeros(BATCH, 1, pano.embeds.shape[-1]), pano.embeds], dim=1)
        # a fresh TextState: the text keys / values are projected inside the step (TextState.cache is per episode
        # and its graph is freed by this step's backward)
        out = policy.navigate(replace(text, cache={}), pano, nav)
        loss = out.fused_logits.where(out.fused_logits.isfinite(), 0.0).sum() + out.balance_loss
        if out.obj_logits is not None:
            loss = loss + out.obj_logits.where(out.obj_logits.isfinite(), 0.0).sum()
        loss.backward()
        policy.zero_grad(set_to_none=True)

    return one_step


def best_times(steps: list[Callable[[], None]], repeats: int, warmup: int = 2) -> list[tuple[float, float]]:
    """Best (wall, process CPU) seconds of each step; rounds interleave the variants so load hits them alike.

    With one torch thread the process CPU time is the compute itself, nearly free of the waits a shared machine
    adds to wall time, so the ratios use it.
    """
    for step in steps:
        for _ in range(warmup):
            step()
    best = [(float("inf"), float("inf"))] * len(steps)
    for _ in range(repeats):
        for i, step in enumerate(steps):
            wall, cpu = time.perf_counter(), time.process_time()
            step()
            wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
            best[i] = (min(best[i][0], wall), min(best[i][1], cpu))
    return best


def run(models: list[str], repeats: int) -> dict[str, Any]:
    rows = []
    for model in models:
        times = best_times([make_step(model, moe) for _, moe in VARIANTS], repeats)
        dense_cpu = times[0][1]
        for (label, _), (wall, cpu) in zip(VARIANTS, times, strict=True):
            rows.append({"model": model, "variant": label, "cpu_ms": round(1000 * cpu, 2),
                         "wall_ms": round(1000 * wall, 2), "ratio": round(cpu / dense_cpu, 3)})
            print(f"{model:6s} {label:18s} cpu {1000 * cpu:8.2f} ms  wall {1000 * wall:8.2f} ms  "
                  f"x{cpu / dense_cpu:.3f}", flush=True)
    same = {r["model"]: r["ratio"] for r in rows if r["variant"] == "multi/query E=8"}
    return {
        "benchmark": "model step (encode_panorama + navigate, forward + backward)",
        "batch": BATCH,
        "repeats": repeats,
        "device": "cpu",
        "torch_threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "machine": platform.processor() or platform.machine(),
        "ratio": "best process CPU time / dense best process CPU time, same model",
        "goal": f"SAME multi/query E=8 top-2 <= {GOAL}x dense",
        "goal_met": {m: r <= GOAL for m, r in same.items()},
        "rows": rows,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--models", nargs="+", default=["tiny", "small"])
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1: steadier on a shared machine)")
    args = parser.parse_args(argv if argv is not None else [])
    torch.set_num_threads(args.threads)
    result = run(args.models, args.repeats)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    import sys

    main(sys.argv[1:])
