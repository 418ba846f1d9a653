"""Rollout speed: one training iteration at batch 16 on the tiny world, and where its time goes.

Measured (best of ``--repeats`` after a warm-up, CPU, the machine's default torch threads):
- ``step``: issue 5's reference measure — language encoding + 7 navigation steps (teacher forcing with the
  "spl" expert and no forced stop, so every element takes all 7 steps), forward and backward;
- ``dagger``: a full DAgger iteration, teacher rollout (weight 0.2) + sampled rollout (1.0), forward + backward.
Both for the small config and for the shape of DUET's 256-hidden reference model (2 text, 1 panorama, 2 + 2
cross-modal layers), whose public code needs 1.46 s for ``step`` on this machine (issue 5); goal <= 0.5 s.

The breakdown times the environment, observation batching, graph memory, expert and the policy's three calls
(forward), plus backward; ``agent_share`` = (env + batching + graph memory + expert) / total.

    python benchmarks/bench_rollout.py [--world DIR] [--repeats N]   -> benchmarks/results/rollout.json
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import torch

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results" / "rollout.json"
BATCH = 16
# (config name, overrides): the small config, and DUET's public 256-hidden reference model of issue 5
MODELS: dict[str, tuple[str, dict[str, Any]]] = {
    "small": ("small", {"text_init": None}),
    "duet_ref_256": (
        "small",
        {"text_init": None, "hidden_size": 256, "num_heads": 8, "ffn_size": 1024, "num_text_layers": 2,
         "num_pano_layers": 1, "num_local_layers": 2, "num_global_layers": 2},
    ),
}  # fmt: skip


class Timers:
    """Accumulated wall time per component while patched in."""

    def __init__(self) -> None:
        self.total: dict[str, float] = defaultdict(float)

    def wrap(self, name: str, fn: Callable) -> Callable:
        @functools.wraps(fn)
        def timed(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.total[name] += time.perf_counter() - start

        return timed


@contextmanager
def instrumented(timers: Timers, policy: torch.nn.Module, env: Any) -> Iterator[None]:
    """Time the rollout's components by wrapping them (instance attributes shadow the methods)."""
    from samenav.agent import expert as expert_mod
    from samenav.agent import graph_memory, rollout

    patches = [
        (policy, "encode_text", "model.text"),
        (policy, "encode_panorama", "model.panorama"),
        (policy, "navigate", "model.navigate"),
        (env, "reset", "env"),
        (env, "step", "env"),
        (rollout, "batch_observations", "batching"),
        (graph_memory.GraphMemory, "update", "graph_memory"),
        (graph_memory.GraphMemory, "nav_inputs", "graph_memory"),
        (expert_mod.Expert, "spl", "expert"),
        (expert_mod.Expert, "follow_path", "expert"),
        (expert_mod.Expert, "__init__", "expert"),
    ]
    saved = []
    for owner, attr, name in patches:
        own = vars(owner).get(attr)  # classes and modules: the attribute itself; instances: normally absent
        saved.append((owner, attr, own))
        setattr(owner, attr, timers.wrap(name, getattr(owner, attr)))
    try:
        yield
    finally:
        for owner, attr, own in reversed(saved):
            if own is None:
                delattr(owner, attr)  # an instance attribute shadowing its class's method
            else:
                setattr(owner, attr, own)


def dagger_loss(policy: Any, env: Any, batch: list, generator: torch.Generator | None = None) -> tuple[Any, Any]:
    """The loss of one DAgger iteration as training computes it, and the rollout: the teacher-forced (0.2) and
    sampled (1.0) rollouts of ``batch`` as one joint rollout of both copies, plus the balance loss at lambda 0.8."""
    from samenav.agent.rollout import rollout

    n = len(batch)
    out = rollout(policy, env, batch * 2, mode=["teacher"] * n + ["sample"] * n, generator=generator)
    return 0.2 * out.losses(slice(0, n))[0] + out.losses(slice(n, None))[0] + 0.8 * out.balance_loss, out


def load_world(root: Path) -> tuple[Any, Any, list]:
    from samenav.data.layout import DataLayout
    from samenav.data.readers import read_episodes
    from samenav.sim.env import NavBatchEnv
    from samenav.sim.features import FeatureStore
    from samenav.sim.graph import Connectivity

    layout = DataLayout(root)
    graphs = Connectivity.load(layout.connectivity)
    env = NavBatchEnv(graphs, FeatureStore(layout.root / layout.view_features))
    episodes = read_episodes("r2r", "train", layout, graphs=graphs)
    return graphs, env, episodes


def iteration(kind: str, policy: torch.nn.Module, env: Any, episodes: list, timers: Timers) -> float:
    from samenav.agent.rollout import rollout

    policy.zero_grad(set_to_none=True)
    start = time.perf_counter()
    if kind == "step":
        out = rollout(policy, env, episodes, mode="teacher", teacher="spl", max_steps=7)
        loss = out.nav_loss + out.balance_loss
        timers.total["num_steps"] = out.num_steps
    else:
        teacher = rollout(policy, env, episodes, mode="teacher")
        sample = rollout(policy, env, episodes, mode="sample")
        timers.total["num_steps"] = teacher.num_steps + sample.num_steps
        loss = 0.2 * teacher.nav_loss + sample.nav_loss + 0.8 * (teacher.balance_loss + sample.balance_loss) / 2
    t0 = time.perf_counter()
    loss.backward()
    timers.total["model.backward"] += time.perf_counter() - t0
    return time.perf_counter() - start


def far_episodes(episodes: list, graphs: Any) -> list:
    """The same episodes with the goal moved to the viewpoint most hops from the start, so the "spl" teacher
    walks one hop per step and takes all 7 steps wherever the scan is deep enough (``num_steps`` reports it)."""
    from dataclasses import replace

    from samenav.agent.graph_memory import scan_hops

    out = []
    for ep in episodes:
        g = graphs[ep.scan]
        hops = np.where(np.isfinite(g.dist[g.index[ep.start_vp]]), scan_hops(g)[g.index[ep.start_vp]], -1)
        far = g.viewpoints[int(np.argmax(hops))]
        out.append(replace(ep, path=(ep.start_vp, far), goal_vps=(far,)))
    return out


def measure(model: str, root: Path, repeats: int) -> dict[str, Any]:
    from samenav.models import build_policy

    graphs, env, episodes = load_world(root)
    rng = np.random.default_rng(0)
    batch = [episodes[i] for i in rng.choice(len(episodes), BATCH, replace=len(episodes) < BATCH)]
    config, overrides = MODELS[model]
    torch.manual_seed(0)
    policy = build_policy(config, img_feat_dim=env.views.feature_dim, **overrides)
    policy.train()
    result: dict[str, Any] = {"config": config, "overrides": overrides, "batch": BATCH,
                              "parameters": sum(p.numel() for p in policy.parameters()),
                              "text_tokens_mean": float(np.mean([len(e.instr_encoding) for e in batch]))}  # fmt: skip
    for kind, eps in (("step", far_episodes(batch, graphs)), ("dagger", batch)):
        iteration(kind, policy, env, eps, Timers())  # warm-up (feature cache, allocator)
        best, best_timers = float("inf"), Timers()
        for _ in range(repeats):
            timers = Timers()
            with instrumented(timers, policy, env):
                elapsed = iteration(kind, policy, env, eps, timers)
            if elapsed < best:
                best, best_timers = elapsed, timers
        parts = dict(best_timers.total)
        steps = int(parts.pop("num_steps", 0))
        agent = sum(parts.get(k, 0.0) for k in ("env", "batching", "graph_memory", "expert"))
        model_time = sum(v for k, v in parts.items() if k.startswith("model."))
        result[kind] = {
            "seconds": round(best, 4),
            "num_steps": steps,
            "breakdown_s": {k: round(v, 4) for k, v in sorted(parts.items())},
            "other_s": round(best - agent - model_time, 4),
            "agent_share": round(agent / best, 3),
            "model_share": round(model_time / best, 3),
        }
    return result


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", type=Path, default=None, help="an existing tiny world root (else generated)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--models", nargs="*", default=list(MODELS))
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory() as tmp:
        root = args.world
        if root is None:
            from samenav.world import generate

            root = generate("tiny", Path(tmp) / "world", seed=0)
        results = {
            "torch": torch.__version__,
            "threads": torch.get_num_threads(),
            "cpus": os.cpu_count(),
            "goal_step_s": 0.5,
            "duet_public_step_s": 1.46,
            "models": {m: measure(m, Path(root), args.repeats) for m in args.models},
        }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    tmp_path = RESULTS.with_suffix(".json.tmp")
    tmp_path.write_text(json.dumps(results, indent=2) + "\n")
    tmp_path.replace(RESULTS)
    for name, r in results["models"].items():
        print(f"{name}: step {r['step']['seconds']:.3f} s (agent {r['step']['agent_share']:.0%}), "
              f"dagger {r['dagger']['seconds']:.3f} s (agent {r['dagger']['agent_share']:.0%})")  # fmt: skip
    return results


if __name__ == "__main__":
    main()
