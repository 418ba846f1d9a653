"""Rollouts on the generated tiny world, every task: the teacher reproduces the references, greedy decoding yields
valid submissions, and the losses the trainer needs are there."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from samenav.agent.expert import IGNORE_INDEX
from samenav.agent.rollout import grounding_loss, max_steps_for, rollout
from samenav.data.layout import DataLayout
from samenav.data.readers import read_episodes
from samenav.metrics.evaluate import evaluate
from samenav.models import build_policy
from samenav.sim.env import NavBatchEnv, validate_trajectory
from samenav.sim.features import FeatureStore, ObjectStore
from samenav.sim.graph import Connectivity

TASKS = ("r2r", "rxr_en", "reverie", "cvdn", "soon", "objnav")
OBJECT_TASKS = ("reverie", "soon")


@pytest.fixture(scope="module")
def world(tiny_world: Path) -> tuple[DataLayout, Connectivity, NavBatchEnv]:
    layout = DataLayout(tiny_world)
    graphs = Connectivity.load(layout.connectivity)
    objects = {t: ObjectStore(layout.object_features(t)) for t in OBJECT_TASKS}
    return layout, graphs, NavBatchEnv(graphs, FeatureStore(layout.path("view_features")), objects=objects)


@pytest.fixture(scope="module")
def policy(world) -> torch.nn.Module:
    _, _, env = world
    torch.manual_seed(0)
    return build_policy("tiny", img_feat_dim=env.views.feature_dim).eval()


def episodes(world, task: str, split: str = "val_seen", n: int = 8) -> list:
    layout, graphs, _ = world
    return read_episodes(task, split, layout, graphs=graphs)[:n]


def predictions(episodes, out) -> list[dict]:
    return [
        {"instr_id": ep.instr_id, "trajectory": traj, "predObjId": obj}
        for ep, traj, obj in zip(episodes, out.trajectories, out.pred_obj_ids)
    ]


@pytest.mark.parametrize("task", TASKS)
def test_teacher_rollout_walks_the_reference_path(world, policy, task):
    _, graphs, env = world
    eps = episodes(world, task)
    budget = max(len(e.path) for e in eps)  # long demonstrations exceed the training budget; give them room
    out = rollout(policy, env, eps, mode="teacher", max_steps=budget)
    for ep, traj in zip(eps, out.trajectories):
        walked = validate_trajectory(graphs[ep.scan], traj, ep.start_vp)
        assert walked == list(ep.path), ep.instr_id
    assert out.final_viewpoints == [e.path[-1] for e in eps]
    metrics = evaluate(task, eps, predictions(eps, out), graphs)
    assert metrics["missing"] == 0
    if task == "cvdn":
        assert metrics["gp"] > 0
    else:
        assert metrics["sr"] == pytest.approx(100.0)
    assert torch.isfinite(out.nav_loss) and out.nav_loss > 0
    # one label per move plus the final stop; a path that loops back is one multi-hop move per loop
    if all(len(set(e.path)) == len(e.path) for e in eps):
        assert out.num_labels == sum(len(e.path) for e in eps)
    else:
        assert len(eps) < out.num_labels < sum(len(e.path) for e in eps)


@pytest.mark.parametrize("task", OBJECT_TASKS)
def test_object_grounding_is_supervised_and_predicted(world, policy, task):
    eps = episodes(world, task)
    _, _, env = world
    out = rollout(policy, env, eps, mode="teacher", max_steps=max(len(e.path) for e in eps))
    assert torch.isfinite(out.obj_loss) and out.obj_loss > 0
    assert all(obj is not None for obj in out.pred_obj_ids)  # every episode ends where objects are visible


@pytest.mark.parametrize("task", OBJECT_TASKS)
def test_a_step_without_a_target_object_still_gives_the_grounding_head_a_gradient(world, task):
    """Under DDP every rank must give every parameter a gradient at every step. When no episode of a rank's shard
    stands where its target object is visible (here a one-step budget ends each rollout at its start), the object
    loss is zero, yet the grounding head gets a zero gradient: otherwise the other rank's all-reduce of it waits
    forever (the hang of mixed seven-task batches at step 157)."""
    _, _, env = world
    torch.manual_seed(0)
    policy = build_policy("tiny", img_feat_dim=env.views.feature_dim).train()
    eps = [e for e in episodes(world, task, split="train", n=40) if e.start_vp not in e.goal_vps][:4]
    assert eps
    out = rollout(policy, env, eps, mode="teacher", max_steps=1)
    assert out.obj_loss.item() == 0.0
    (out.nav_loss + out.obj_loss + out.balance_loss).backward()
    assert [n for n, p in policy.named_parameters() if p.grad is None] == []
    assert all(p.grad.abs().sum() == 0 for p in policy.obj_head.parameters())


def test_grounding_loss_is_the_cross_entropy_of_the_rows_with_a_target():
    logits = torch.tensor([[2.0, 0.5, float("-inf")], [float("-inf")] * 3, [0.1, 0.2, 0.3]], requires_grad=True)
    targets = np.array([0, IGNORE_INDEX, 2])
    loss = grounding_loss(logits, targets)
    expected = torch.nn.functional.cross_entropy(logits[[0, 2]].detach(), torch.tensor([0, 2]), reduction="none")
    assert loss.detach().tolist() == pytest.approx([expected[0].item(), 0.0, expected[1].item()])
    loss.sum().backward()
    assert torch.isfinite(logits.grad).all() and logits.grad[1].abs().sum() == 0  # a row without objects: no NaN


@pytest.mark.parametrize("task", TASKS)
def test_argmax_rollout_gives_valid_submissions(world, policy, task):
    _, graphs, env = world
    eps = episodes(world, task, split="val_unseen")
    out = rollout(policy, env, eps, mode="argmax")
    limits = max_steps_for(eps, train=False)
    assert out.num_steps <= limits.max()
    for ep, traj, final in zip(eps, out.trajectories, out.final_viewpoints):
        walked = validate_trajectory(graphs[ep.scan], traj, ep.start_vp)  # every move along an edge
        assert walked[-1] == final
        assert all(isinstance(h, float) and isinstance(e, float) for _, h, e in traj)
    metrics = evaluate(task, eps, predictions(eps, out), graphs)
    assert metrics["missing"] == 0 and metrics["num_episodes"] == len(eps)
    assert out.nav_loss == 0 and not out.nav_loss.requires_grad


@pytest.mark.slow
def test_sampled_dagger_iteration_trains(world):
    """A DAgger iteration (teacher 0.2 + sample 1.0, one joint rollout) back-propagates into the text, panorama and
    both branches."""
    _, _, env = world
    torch.manual_seed(0)
    policy = build_policy("tiny", img_feat_dim=env.views.feature_dim, moe={"routing": "multi", "position": "query"})
    eps = episodes(world, "r2r", split="train", n=4)
    sample = rollout(policy, env, eps * 2, mode=["teacher"] * 4 + ["sample"] * 4, max_steps=6,
                     generator=torch.Generator().manual_seed(0))  # fmt: skip
    loss = 0.2 * sample.losses(slice(0, 4))[0] + sample.losses(slice(4, None))[0] + 0.8 * sample.balance_loss
    loss.backward()
    for name in ("text_layers.0", "pano_layers.0", "local_branch.layers.0", "global_branch.layers.0",
                 "global_branch.router"):  # fmt: skip
        grads = [p.grad for n, p in policy.named_parameters() if n.startswith(name)]
        assert grads and all(g is not None for g in grads), name
        assert any(g.abs().sum() > 0 for g in grads), name
    assert sample.num_steps <= 6 and len(sample.routing) == sample.num_steps
    assert np.all([a.shape == (2 * len(eps),) for a in sample.routing_active])


@pytest.mark.parametrize("task", ("r2r", "reverie"))
def test_one_joint_dagger_rollout_equals_the_teacher_and_the_sample_rollout(world, task):
    """Teacher and sample elements in one rollout walk, label and score exactly as the two rollouts DUET runs one
    after the other (same sampled actions from the same generator; dropout off)."""
    _, _, env = world
    torch.manual_seed(0)
    policy = build_policy("tiny", img_feat_dim=env.views.feature_dim, moe={"routing": "multi", "position": "query"})
    policy.eval()
    eps = episodes(world, task, split="train", n=5)
    n = len(eps)
    joint = rollout(policy, env, eps * 2, mode=["teacher"] * n + ["sample"] * n, max_steps=8,
                    generator=torch.Generator().manual_seed(1))  # fmt: skip
    teacher = rollout(policy, env, eps, mode="teacher", max_steps=8)
    sample = rollout(policy, env, eps, mode="sample", max_steps=8, generator=torch.Generator().manual_seed(1))
    assert joint.trajectories == teacher.trajectories + sample.trajectories
    assert joint.final_viewpoints == teacher.final_viewpoints + sample.final_viewpoints
    assert joint.num_labels == teacher.num_labels + sample.num_labels
    assert joint.num_steps == max(teacher.num_steps, sample.num_steps)
    for part, alone in ((slice(0, n), teacher), (slice(n, None), sample)):
        for got, want in zip(joint.losses(part), (alone.nav_loss, alone.obj_loss)):
            assert got.item() == pytest.approx(want.item(), rel=1e-5)
    assert teacher.nav_loss > 0 and sample.nav_loss > 0


def test_rollout_modes_are_checked():
    """One mode per element, known modes only, and evaluation never shares a rollout with training."""
    fake_env = object()
    eps = [object(), object()]
    with pytest.raises(ValueError, match="rollout got 3 modes for 2 episodes"):
        rollout(None, fake_env, eps, mode=["teacher"] * 3)
    with pytest.raises(ValueError, match="unknown rollout mode 'greedy'"):
        rollout(None, fake_env, eps, mode=["teacher", "greedy"])
    with pytest.raises(ValueError, match=r"argmax \(evaluation\) elements cannot share a rollout"):
        rollout(None, fake_env, eps, mode=["argmax", "sample"])


@pytest.mark.parametrize("task", ("r2r", "reverie", "soon"))
@pytest.mark.parametrize("moe", [{"routing": "multi", "position": "query"}, {"routing": "token", "position": "ffn"}],
                         ids=("multi", "token"))  # fmt: skip
def test_finished_episodes_cost_nothing_and_change_nothing(world, task, moe):
    """Each step encodes only the episodes still navigating, and a batched rollout equals each episode run
    alone: same trajectory, stop, grounded object, routing and (batch-mean) loss."""
    _, _, env = world
    torch.manual_seed(0)
    policy = build_policy("tiny", img_feat_dim=env.views.feature_dim, moe=moe).eval()
    by_length: dict[int, list] = {}
    for e in episodes(world, task, split="val_unseen", n=60):
        by_length.setdefault(len(e.path), []).append(e)
    assert len(by_length) > 1  # reference paths of different lengths: teacher rollouts end apart
    eps = [e for group in by_length.values() for e in group[:3]]
    encoded: list[int] = []
    encode = policy.encode_panorama

    def counting(inputs):
        encoded.append(inputs.view_feats.shape[0])
        return encode(inputs)

    policy.encode_panorama = counting
    for mode in ("argmax", "teacher"):
        encoded.clear()
        batched = rollout(policy, env, eps, mode=mode)
        active = torch.stack(batched.routing_active)  # (steps, B)
        assert encoded == active.sum(1).tolist()
        if mode == "teacher":
            assert active[-1].sum() < len(eps)
        alone = [rollout(policy, env, [ep], mode=mode) for ep in eps]
        assert batched.trajectories == [a.trajectories[0] for a in alone]
        assert batched.pred_obj_ids == [a.pred_obj_ids[0] for a in alone]
        assert batched.nav_loss.item() == pytest.approx(np.mean([a.nav_loss.item() for a in alone]), rel=1e-5)
        for b, a in enumerate(alone):
            steps = int(active[:, b].sum())
            assert steps == a.num_steps
            for t in range(steps):
                for name, info in batched.routing[t].items():
                    assert torch.equal(element_experts(info, b, len(eps)), element_experts(a.routing[t][name], 0, 1))


def element_experts(info, b: int, b_size: int) -> torch.Tensor:
    """The experts chosen for element b: its row, or under token routing its real (unpadded) tokens' rows."""
    rows = info.topk_idx.shape[0] // b_size
    chosen = info.topk_idx[b * rows : (b + 1) * rows]
    return chosen if info.mask is None else chosen[info.mask[b * rows : (b + 1) * rows]]
