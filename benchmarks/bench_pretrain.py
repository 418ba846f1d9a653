"""Pretraining steps/s per proxy task beside the fine-tuning iteration, at tiny, small (and paper) model size.

One pretraining step = one proxy task (``samenav.pretrain.tasks.run_task``) on a batch of 16 episodes of its
source (MLM / MRC / SAP on R2R, OG on REVERIE), backward, AdamW step. ``mix`` is the steps/s of the default task
mix (``proxy.tasks`` 1:1:1:1; OG only on REVERIE batches), from the per-task times weighted by how often each task
runs. The fine-tuning iteration is training's: DAgger's teacher-forced and sampled rollouts as one rollout of both
copies of the batch, backward, AdamW step. All on the generated tiny world (or ``--world``), dense models,
``--threads`` torch threads (1 = one rank of the two-rank ``quick`` profiles). Times are the process's CPU time
(``time.process_time``), so the ratios hold on a machine shared with other jobs.

    python benchmarks/bench_pretrain.py [--world DIR] [--repeats N] [--sizes tiny small paper] [--threads 1]
        -> benchmarks/results/pretrain.json
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results" / "pretrain.json"
BATCH = 16
SIZES = ("tiny", "small", "paper")
CONFIG = {"tiny": "tiny", "small": "small", "paper": "duet_base"}
SOURCE = {"mlm": "r2r", "mrc": "r2r", "sap": "r2r", "og": "reverie"}


def measure(root: Path, mrc_targets: Path, size: str, repeats: int) -> dict[str, Any]:
    from samenav.agent.rollout import rollout
    from samenav.models import build_policy
    from samenav.pretrain.data import PretrainDataModule
    from samenav.pretrain.heads import PretrainHeads
    from samenav.pretrain.tasks import run_task

    dm = PretrainDataModule(sources={"r2r": 1, "reverie": 1}, root=root, heldout_fraction=0.0,
                            mrc_targets=mrc_targets)  # fmt: skip
    dm.setup("fit")
    torch.manual_seed(0)
    policy = build_policy(CONFIG[size], text_init=None, attn_dropout=0.0)
    heads = PretrainHeads(policy, mlm=True, mrc_classes=dm.view_classes.num_classes, num_heads=policy_heads(size),
                          ffn_size=policy.text_layers[0].ffn.fc1.out_features, dropout=0.1, attn_dropout=0.0,
                          eps=1e-12)  # fmt: skip
    params = [*policy.parameters(), *heads.parameters()]
    optimizer = torch.optim.AdamW(params, lr=1e-4)
    graphs = dm.resources.graphs
    rng = np.random.default_rng(0)

    def batch(source: str, i: int) -> list:
        eps = dm.train_episodes[source]
        return [eps[(i * BATCH + j) % len(eps)] for j in range(BATCH)]

    def step(fn) -> float:
        optimizer.zero_grad(set_to_none=True)
        start = time.process_time()  # CPU time of this process: on a shared machine wall time measures the load
        fn().backward()
        optimizer.step()
        return time.process_time() - start

    out: dict[str, Any] = {"params_m": round(sum(p.numel() for p in policy.parameters()) / 1e6, 2)}
    for task, source in SOURCE.items():
        env = dm.resources.env(source)
        times = [step(lambda i=i, t=task, e=env, s=source: run_task(t, policy, heads, e, batch(s, i), rng,
                                                                     graphs=graphs, view_classes=dm.view_classes).loss)
                 for i in range(repeats + 1)][1:]  # fmt: skip  (the first step warms up)
        out[f"{task}_steps_per_s"] = round(1.0 / float(np.median(times)), 3)

    env = dm.resources.env("r2r")

    def dagger(i: int) -> torch.Tensor:
        eps = batch("r2r", i)
        out_ = rollout(policy, env, eps * 2, mode=["teacher"] * BATCH + ["sample"] * BATCH, graphs=graphs)
        teacher, _ = out_.losses(slice(0, BATCH))
        sample, _ = out_.losses(slice(BATCH, 2 * BATCH))
        return 0.5 * teacher + sample

    times = [step(lambda i=i: dagger(i)) for i in range(repeats + 1)][1:]
    out["finetune_it_per_s"] = round(1.0 / float(np.median(times)), 3)
    # the default mix: R2R / ScaleVLN batches draw mlm, mrc, sap; REVERIE batches draw all four
    per_task = {t: 1.0 / out[f"{t}_steps_per_s"] for t in SOURCE}
    mean_s = 0.5 * np.mean([per_task[t] for t in ("mlm", "mrc", "sap")]) + 0.5 * np.mean(list(per_task.values()))
    out["mix_steps_per_s"] = round(1.0 / mean_s, 3)
    out["mix_vs_finetune"] = round(out["mix_steps_per_s"] / out["finetune_it_per_s"], 2)
    return out


def policy_heads(size: str) -> int:
    from samenav.models.config import load_model_config

    return int(load_model_config(CONFIG[size])["num_heads"])


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", type=Path, default=None, help="an existing tiny world root (else generated)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sizes", nargs="*", default=["tiny", "small"], choices=SIZES)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    results: dict[str, Any] = {"torch": torch.__version__, "threads": torch.get_num_threads(), "cpus": os.cpu_count(),
                               "load_avg_1min": os.getloadavg()[0], "batch": BATCH, "repeats": args.repeats,
                               "clock": "process CPU time", "sizes": {}}  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        root = args.world
        if root is None:
            from samenav.world import generate

            root = generate("tiny", Path(tmp) / "world", seed=0)
        from samenav.world.writers.view_classes import write_view_classes

        targets = write_view_classes(root, Path(tmp) / "view_classes.hdf5")  # the world folder stays as it was
        for size in args.sizes:
            results["sizes"][size] = r = measure(Path(root), targets, size, args.repeats)
            print(f"{size}: {json.dumps(r)}", flush=True)
    results["load_avg_1min_end"] = os.getloadavg()[0]
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(results, indent=1) + "\n")
    return results


if __name__ == "__main__":
    main()
