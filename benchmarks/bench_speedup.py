"""Speed-up of the tiny DAgger iteration against an earlier version of the code, alternating runs (issue 27).

A shared machine's load drifts over minutes, so a speed claim compares two versions measured in turns: each round
runs the baseline and then the current code in fresh processes (``PYTHONPATH`` = that version's ``src``) on the
same generated tiny world, and each process times ``--iterations`` DAgger iterations after a warm-up. The iteration
is the one every ``quick`` table row spends its time on (``bench_train.py``'s ``sizes.tiny.train``): the teacher
(0.2) and sampled (1.0) rollouts of a batch of 16 as one joint rollout, backward, clipping, AdamW; plus a greedy
evaluation batch. Per process the median iteration; per version the median over rounds; ``speedup`` = baseline
median / current median, and the range of the per-round ratios. Both versions produce the same losses (checked:
each process reports its summed losses, which must agree).

``--workload duet_256`` times ``bench_train.py``'s DUET-256 reference step instead (7 teacher-forced navigation
steps of 16 episodes + backward, SAME's ``--moe`` or ``none``), no evaluation batch. ``--compare-dispatch`` runs
the current code against itself with the MoE's sparse dispatch as the baseline and its static one
(``samenav.models.moe.static_dispatch``) as the current side; their dropout masks differ, so losses are not
compared then. Report process CPU time ratios on a loaded machine: wall time there mostly measures the load.

``--profile`` instead prints torch.profiler's top operators of a few iterations (the ``speed.md`` tables).

    python benchmarks/bench_speedup.py [--baseline SRC | --base-commit REV] [--rounds N] [--iterations N]
        [--workload tiny|duet_256] [--moe ROUTING/POSITION] [--compare-dispatch]
        -> benchmarks/results/speedup[_dispatch][_<workload>][_<routing>_<position>].json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
RESULTS = HERE / "results" / "speedup.json"
BASE_COMMIT = "a6fed9b"  # the code before issue 27's speed work
BATCH = 16
WORKLOADS = ("tiny", "duet_256")
DISPATCHES = {"default": None, "sparse": False, "static": True}  # --dispatch -> moe.STATIC_DISPATCH


def parse_moe(text: str) -> dict[str, str] | None:
    """``routing/position`` (bench_train.py's ``--moe``) -> the moe node; ``none`` -> dense."""
    routing, _, position = text.partition("/")
    return None if routing == "none" else {"routing": routing, "position": position or "query"}


def duet_worker(iterations: int, moe: dict[str, str] | None) -> dict[str, Any]:
    """Time the DUET-256 reference step (bench_train.py's) with whatever ``samenav`` this process imports."""
    from bench_train import STEP_MODELS, VIEW_DIM, build, reference_setup, reference_step

    import samenav
    from samenav.train.compute import configure

    configure()
    _, env, episodes = reference_setup()
    config, overrides = STEP_MODELS["duet_256"]
    policy = build(config, overrides, VIEW_DIM, moe)

    def step() -> float:
        policy.zero_grad(set_to_none=True)
        loss = reference_step(policy, env, episodes)
        loss.backward()
        return float(loss.detach())

    step()  # warm-up
    wall, cpu, losses = [], [], []
    for _ in range(iterations):
        t0, c0 = time.perf_counter(), time.process_time()
        losses.append(step())
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return {"samenav": str(Path(samenav.__file__).parent), "train_s": statistics.median(wall),
            "train_cpu_s": statistics.median(cpu), "eval_s": float("nan"), "loss_sum": sum(losses)}  # fmt: skip


def worker(world: Path, iterations: int, threads: int, profile: int, workload: str = "tiny",
           moe: dict[str, str] | None = None, dispatch: str = "default") -> dict[str, Any]:
    """Time (or profile) the tiny DAgger iteration with whatever ``samenav`` this process imports."""
    import numpy as np
    import torch

    torch.set_num_threads(threads)
    if dispatch != "default":
        import samenav.models.moe as moe_module

        if not hasattr(moe_module, "STATIC_DISPATCH"):
            raise RuntimeError(f"--dispatch {dispatch}: this samenav has one MoE dispatch only")
        moe_module.STATIC_DISPATCH = DISPATCHES[dispatch]
    if workload == "duet_256":
        return duet_worker(iterations, moe)
    from bench_rollout import dagger_loss, load_world

    import samenav
    from samenav.agent.rollout import rollout
    from samenav.models import build_policy

    _, env, episodes = load_world(world)
    rng = np.random.default_rng(0)
    batch = [episodes[i] for i in rng.choice(len(episodes), BATCH, replace=len(episodes) < BATCH)]
    torch.manual_seed(0)
    policy = build_policy("tiny", img_feat_dim=env.views.feature_dim, moe=moe).train()
    optim = torch.optim.AdamW(policy.parameters(), lr=1e-5)
    gen = torch.Generator().manual_seed(0)

    def train_iter() -> float:
        loss, _ = dagger_loss(policy, env, batch, gen)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), 2.0)
        optim.step()
        optim.zero_grad(set_to_none=True)
        return float(loss.detach())

    def eval_batch() -> None:
        policy.eval()
        with torch.no_grad():
            rollout(policy, env, batch, mode="argmax")
        policy.train()

    for _ in range(2):  # warm-up: feature cache, allocator, lazy inits
        train_iter()
        eval_batch()
    if profile:
        from torch.profiler import ProfilerActivity
        from torch.profiler import profile as torch_profile

        with torch_profile(activities=[ProfilerActivity.CPU]) as prof:
            for _ in range(profile):
                train_iter()
        table = prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=15, max_name_column_width=40)
        return {"profile": table, "iterations": profile}
    wall, cpu, losses, evals = [], [], [], []
    for _ in range(iterations):
        t0, c0 = time.perf_counter(), time.process_time()
        losses.append(train_iter())
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        t0 = time.perf_counter()
        eval_batch()
        evals.append(time.perf_counter() - t0)
    return {"samenav": str(Path(samenav.__file__).parent), "train_s": statistics.median(wall),
            "train_cpu_s": statistics.median(cpu), "eval_s": statistics.median(evals),
            "loss_sum": sum(losses)}  # fmt: skip


def run_worker(src: Path, world: Path, iterations: int, threads: int, profile: int = 0,
               extra: tuple[str, ...] = ()) -> dict[str, Any]:
    """One fresh process importing ``samenav`` from ``src`` (and this folder's benchmark helpers); ``extra``: the
    workload / moe / dispatch arguments."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(src), str(HERE)])}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "--world", str(world),
           "--iterations", str(iterations), "--threads", str(threads), "--profile", str(profile), *extra]  # fmt: skip
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"benchmark worker on {src} failed:\n{done.stderr[-2000:]}")
    result = json.loads(done.stdout.strip().splitlines()[-1])
    if not profile and Path(result["samenav"]).resolve() != (src / "samenav").resolve():
        raise RuntimeError(f"the worker imported samenav from {result['samenav']}, not from {src}")
    return result


def export_base(commit: str, dest: Path) -> Path:
    """``src/`` (and ``conf/``, which the package links to) of ``commit`` exported into ``dest`` (``git archive``);
    returns that ``src``."""
    archive = subprocess.run(["git", "-C", str(REPO), "archive", commit, "src", "conf"], capture_output=True,
                             check=False)  # fmt: skip
    if archive.returncode != 0:
        raise RuntimeError(f"--base-commit {commit}: git archive failed: {archive.stderr.decode().strip()}")
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive.stdout, check=True)
    return dest / "src"


def revision(rev: str) -> str:
    """``rev`` as a short commit hash (``HEAD~1`` -> ``8e67b89``), for the record."""
    done = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", rev], capture_output=True, text=True,
                          check=False)  # fmt: skip
    return done.stdout.strip() or rev


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``), else the machine type."""
    import platform

    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def compare(base: Path, new: Path, world: Path, rounds: int, iterations: int, threads: int,
            extra: dict[str, tuple[str, ...]] | None = None, same_losses: bool = True) -> dict[str, Any]:
    """``rounds`` alternations baseline -> current; medians and per-round ratios. ``extra``: per side, the worker's
    workload / moe / dispatch arguments; ``same_losses``: fail unless both sides give the same losses."""
    runs: dict[str, list[dict[str, Any]]] = {"baseline": [], "current": []}
    extra = extra or {}
    for r in range(rounds):
        for name, src in (("baseline", base), ("current", new)):
            runs[name].append(run_worker(src, world, iterations, threads, extra=extra.get(name, ())))
            last = runs[name][-1]
            print(f"round {r + 1}/{rounds} {name}: {last['train_s']:.4f} s wall, {last['train_cpu_s']:.4f} s CPU",
                  flush=True)
    losses = {name: {round(x["loss_sum"], 5) for x in rs} for name, rs in runs.items()}
    if same_losses and losses["baseline"] != losses["current"]:
        raise RuntimeError(f"the versions' losses differ: {losses}")

    def med(name: str, key: str) -> float:
        return statistics.median(x[key] for x in runs[name])

    ratios = [b["train_s"] / c["train_s"] for b, c in zip(runs["baseline"], runs["current"])]
    cpu_ratios = [b["train_cpu_s"] / c["train_cpu_s"] for b, c in zip(runs["baseline"], runs["current"])]
    out: dict[str, Any] = {"rounds": rounds, "iterations_per_process": iterations, "threads": threads,
                           "loss_sum": runs["current"][0]["loss_sum"]}  # fmt: skip
    for name in runs:
        out[name] = {"src": str(base if name == "baseline" else new),
                     "train_s": round(med(name, "train_s"), 4), "train_cpu_s": round(med(name, "train_cpu_s"), 4),
                     "iterations_per_s": round(1 / med(name, "train_s"), 3),
                     "eval_s": round(med(name, "eval_s"), 4),
                     "per_round_train_s": [round(x["train_s"], 4) for x in runs[name]],
                     "per_round_train_cpu_s": [round(x["train_cpu_s"], 4) for x in runs[name]]}  # fmt: skip
    out["speedup"] = round(out["baseline"]["train_s"] / out["current"]["train_s"], 3)
    out["speedup_cpu"] = round(out["baseline"]["train_cpu_s"] / out["current"]["train_cpu_s"], 3)
    out["speedup_eval"] = round(out["baseline"]["eval_s"] / out["current"]["eval_s"], 3)
    out["per_round_speedup"] = [round(x, 3) for x in ratios]
    out["per_round_speedup_cpu"] = [round(x, 3) for x in cpu_ratios]
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", type=Path, default=None, help="the baseline's src folder (else --base-commit)")
    parser.add_argument("--base-commit", default=BASE_COMMIT, help="git revision exported as the baseline")
    parser.add_argument("--current", type=Path, default=REPO / "src", help="the current code's src folder")
    parser.add_argument("--world", type=Path, default=None, help="an existing tiny world root (else generated)")
    parser.add_argument("--rounds", type=int, default=5, help="baseline/current alternations (>= 5 for a claim)")
    parser.add_argument("--iterations", type=int, default=8, help="timed iterations per process")
    parser.add_argument("--threads", type=int, default=1, help="torch threads per process")
    parser.add_argument("--profile", type=int, default=0, help="print the top operators of N iterations instead")
    parser.add_argument("--workload", default="tiny", choices=WORKLOADS,
                        help="tiny DAgger iteration, or bench_train.py's DUET-256 reference step")
    parser.add_argument("--moe", default=None,
                        help="routing/position or 'none' (default: dense for tiny, multi/query for duet_256)")
    parser.add_argument("--compare-dispatch", action="store_true",
                        help="the current code's sparse MoE dispatch (baseline) against its static one")
    parser.add_argument("--dispatch", default="default", choices=DISPATCHES, help=argparse.SUPPRESS)
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    moe_text = args.moe or ("none" if args.workload == "tiny" else "multi/query")
    if args.worker:
        print(json.dumps(worker(args.world, args.iterations, args.threads, args.profile, args.workload,
                                parse_moe(moe_text), args.dispatch)))
        return {}
    if args.rounds < 1 or args.iterations < 1:
        parser.error("--rounds and --iterations must be >= 1")

    with tempfile.TemporaryDirectory() as tmp:
        world = args.world
        if world is None:
            from samenav.world import generate

            world = generate("tiny", Path(tmp) / "world", seed=0)
        if args.compare_dispatch:
            base = args.current
        else:
            base = args.baseline if args.baseline is not None else export_base(args.base_commit, Path(tmp))
        common = ("--workload", args.workload, "--moe", moe_text)
        extra = {"baseline": common, "current": common}
        if args.compare_dispatch:
            extra = {"baseline": (*common, "--dispatch", "sparse"), "current": (*common, "--dispatch", "static")}
        if args.profile:
            for name, src in (("baseline", base), ("current", args.current)):
                table = run_worker(src, world, 0, args.threads, args.profile, extra[name])["profile"]
                print(f"== {name} ({src}): top-15 operators by self CPU time, {args.profile} iterations ==\n{table}")
            return {}
        result = compare(base, args.current, world, args.rounds, args.iterations, args.threads, extra,
                         same_losses=not args.compare_dispatch)
    import torch

    result = {"torch": torch.__version__, "cpu": cpu_model(), "cpus": os.cpu_count(),
              "load_avg_1min": round(os.getloadavg()[0], 2),
              "workload": args.workload, "moe": moe_text,
              "baseline_commit": None if args.baseline or args.compare_dispatch else revision(args.base_commit),
              "baseline_dispatch": "sparse" if args.compare_dispatch else "default",
              "current_dispatch": "static" if args.compare_dispatch else "default", **result}  # fmt: skip
    stem = RESULTS.stem + ("_dispatch" if args.compare_dispatch else "")
    stem += "" if args.workload == "tiny" and not args.compare_dispatch else f"_{args.workload}"
    stem += "" if args.moe is None else "_" + moe_text.replace("/", "_")  # one file per non-default MoE
    path = RESULTS.with_name(stem + RESULTS.suffix)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2) + "\n")
    print(f"{args.workload}: {result['baseline']['train_cpu_s']:.4f} s -> {result['current']['train_cpu_s']:.4f} s "
          f"process CPU, x{result['speedup_cpu']} (rounds {result['per_round_speedup_cpu']}); wall "
          f"x{result['speedup']} -> {path}")  # fmt: skip
    return result


if __name__ == "__main__":
    main()
