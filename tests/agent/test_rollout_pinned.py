"""The numbers of seeded tiny rollouts are pinned: speed work on the rollout path must not move them.

``rollout_pinned.json`` was recorded with the code before the speed work of issue 27 (commit a6fed9b). Each case
runs the tiny policy (seeded, dropout on) on the generated tiny world: the first navigation steps' fused / object
logits, every element's losses, the balance loss, the trajectories and the gradient norm after backward must
match within 1e-6. Re-record (only for a change that is meant to alter numbers, said so in its commit):

    PYTHONPATH=src python tests/agent/test_rollout_pinned.py --record
"""

from __future__ import annotations

import json
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

FIXTURE = Path(__file__).with_name("rollout_pinned.json")
PINNED_STEPS = 3  # navigation steps whose logits are pinned
BATCH = 6
# (case, task, split, modes): DAgger's joint teacher + sample rollout (R2R, REVERIE with objects) and greedy eval
CASES = (
    ("dagger_r2r", "r2r", "train", ("teacher", "sample")),
    ("dagger_reverie", "reverie", "train", ("teacher", "sample")),
    ("argmax_r2r", "r2r", "val_seen", ("argmax",)),
)


@contextmanager
def one_thread() -> Iterator[None]:
    """One torch thread: reductions then do not depend on how many cores the machine lends."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def run_case(root: Path, task: str, split: str, modes: tuple[str, ...]) -> dict[str, Any]:
    """One seeded rollout (+ backward when training) and the numbers it produced."""
    from samenav.agent.rollout import rollout
    from samenav.data.layout import DataLayout
    from samenav.data.readers import read_episodes
    from samenav.models import build_policy
    from samenav.sim.env import NavBatchEnv
    from samenav.sim.features import FeatureStore, ObjectStore
    from samenav.sim.graph import Connectivity

    layout = DataLayout(root)
    graphs = Connectivity.load(layout.connectivity)
    objects = {t: ObjectStore(layout.object_features(t)) for t in ("reverie",)}
    env = NavBatchEnv(graphs, FeatureStore(layout.path("view_features")), objects=objects)
    episodes = read_episodes(task, split, layout, graphs=graphs)[:BATCH]
    torch.manual_seed(0)
    policy = build_policy("tiny", img_feat_dim=env.views.feature_dim)
    train = modes != ("argmax",)
    policy.train(train)

    logits: list[dict[str, Any]] = []
    navigate = policy.navigate

    def recording(text: Any, pano: Any, nav: Any) -> Any:
        out = navigate(text, pano, nav)
        if len(logits) < PINNED_STEPS:
            step = {"fused": out.fused_logits.detach().tolist()}
            if out.obj_logits is not None:
                step["obj"] = out.obj_logits.detach().tolist()
            logits.append(step)
        return out

    policy.navigate = recording  # an instance attribute shadowing the method for this policy only
    batch = [ep for _ in modes for ep in episodes]
    mode = [m for m in modes for _ in episodes]
    torch.manual_seed(1)
    out = rollout(policy, env, batch, mode=mode, generator=torch.Generator().manual_seed(2))
    result: dict[str, Any] = {
        "logits": logits,
        "nav_losses": out.nav_losses.detach().tolist(),
        "obj_losses": out.obj_losses.detach().tolist(),
        "balance_loss": float(out.balance_loss),
        "num_steps": out.num_steps,
        "num_labels": out.num_labels,
        "trajectories": [[p[0] for p in traj] for traj in out.trajectories],
        "final_viewpoints": out.final_viewpoints,
        "pred_obj_ids": out.pred_obj_ids,
    }
    if train:
        loss = out.nav_loss + out.obj_loss + 0.8 * out.balance_loss
        loss.backward()
        grads = [p.grad.norm() for p in policy.parameters() if p.grad is not None]
        result["grad_norm"] = float(torch.stack(grads).norm())
        result["params_with_grad"] = len(grads)
    return result


def run_all(root: Path) -> dict[str, Any]:
    with one_thread():
        return {name: run_case(root, task, split, modes) for name, task, split, modes in CASES}


def numeric(x: Any) -> bool:
    """True for a number or a (nested) non-empty list of numbers."""
    if isinstance(x, list):
        return bool(x) and all(numeric(v) for v in x)
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def assert_same(got: Any, want: Any, where: str) -> None:
    """Nested equality: floats within 1e-6 (absolute or relative), everything else exactly."""
    if isinstance(want, dict):
        assert isinstance(got, dict) and got.keys() == want.keys(), f"{where}: keys {sorted(got)} != {sorted(want)}"
        for k in want:
            assert_same(got[k], want[k], f"{where}.{k}")
    elif isinstance(want, list) and want and numeric(want):
        g, w = np.asarray(got, dtype=np.float64), np.asarray(want, dtype=np.float64)
        assert g.shape == w.shape, f"{where}: shape {g.shape} != {w.shape}"
        np.testing.assert_allclose(g, w, rtol=1e-6, atol=1e-6, err_msg=where)
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), f"{where}: length {len(got)} != {len(want)}"
        for i, (g, w) in enumerate(zip(got, want)):
            assert_same(g, w, f"{where}[{i}]")
    elif isinstance(want, float):
        assert got == pytest.approx(want, rel=1e-6, abs=1e-6), f"{where}: {got} != {want}"
    else:
        assert got == want, f"{where}: {got!r} != {want!r}"


def test_seeded_rollouts_match_the_pinned_numbers(tiny_world: Path):
    want = json.loads(FIXTURE.read_text())
    got = run_all(tiny_world)
    for name, _, _, _ in CASES:
        assert got[name]["logits"], f"{name}: no navigation step recorded"
    assert_same(got, want, "rollout")


def test_the_pin_catches_a_changed_loss(tiny_world: Path):
    """A perturbed number fails the comparison (the pin is not vacuous)."""
    want = json.loads(FIXTURE.read_text())
    changed = json.loads(json.dumps(want))
    changed["dagger_r2r"]["nav_losses"][0] += 1e-4
    with pytest.raises(AssertionError):
        assert_same(changed, want, "rollout")


if __name__ == "__main__":
    if sys.argv[1:] != ["--record"]:
        sys.exit("usage: python tests/agent/test_rollout_pinned.py --record")
    from samenav.world import generate

    with tempfile.TemporaryDirectory() as tmp:
        numbers = run_all(generate("tiny", Path(tmp) / "world", seed=0))
    FIXTURE.write_text(json.dumps(numbers) + "\n")
    steps = ", ".join(f"{k}: {v['num_steps']} steps" for k, v in numbers.items())
    print(f"wrote {FIXTURE}: {steps}")
