"""Rollout behaviours on the hand-made graph: backtracking teacher, forced stop, DUET's stop relocation, grounding."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from samenav.agent.rollout import MAX_STEPS, max_steps_for, rollout
from samenav.models import build_policy
from samenav.models.inputs import NavInputs, NavOutput, PanoramaInputs, PanoramaState, TextInputs, TextState
from samenav.sim.env import NavBatchEnv, validate_trajectory
from samenav.sim.features import ObjectFeatures


@pytest.fixture(scope="module")
def tiny_policy() -> nn.Module:
    torch.manual_seed(0)
    return build_policy("tiny", img_feat_dim=8)


class NoStop(nn.Module):
    """Wraps a policy so that it never chooses stop: only forced stops and budgets end episodes."""

    def __init__(self, inner: nn.Module) -> None:
        super().__init__()
        self.inner = inner

    def encode_text(self, text: TextInputs) -> TextState:
        return self.inner.encode_text(text)

    def encode_panorama(self, pano: PanoramaInputs) -> PanoramaState:
        return self.inner.encode_panorama(pano)

    def navigate(self, text: TextState, pano: PanoramaState, nav: NavInputs) -> NavOutput:
        out = self.inner.navigate(text, pano, nav)
        out.fused_logits = torch.cat([torch.full_like(out.fused_logits[:, :1], -1e9), out.fused_logits[:, 1:]], 1)
        return out


class Scripted(nn.Module):
    """A policy with fixed scores: stop logit ``stop_logits[t]``, 2 for the first frontier node, 0 for the others."""

    def __init__(self, stop_logits: list[float]) -> None:
        super().__init__()
        self.dummy = nn.Parameter(torch.zeros(()))
        self.stop_logits = stop_logits
        self.t = 0

    def encode_text(self, text: TextInputs) -> TextState:
        return TextState(torch.zeros(*text.ids.shape, 4), text.mask, text.task_ids)

    def encode_panorama(self, pano: PanoramaInputs) -> PanoramaState:
        b, v = pano.view_mask.shape
        return PanoramaState(torch.zeros(b, v, 4), pano.view_mask, v)

    def navigate(self, text: TextState, pano: PanoramaState, nav: NavInputs) -> NavOutput:
        open_nodes = nav.gmap_mask & ~nav.gmap_visited
        open_nodes[:, 0] = False
        first = open_nodes.long().argmax(1, keepdim=True)
        logits = torch.zeros(open_nodes.shape).scatter(1, first, 2.0).masked_fill(~open_nodes, float("-inf"))
        logits[:, 0] = self.stop_logits[min(self.t, len(self.stop_logits) - 1)]
        self.t += 1
        return NavOutput(logits, logits, logits, torch.ones(len(logits)), None, self.dummy * 0, {})


def test_teacher_backtracks_along_a_looping_path(toy_env, toy_graphs, toy_episode, tiny_policy):
    ep = toy_episode("s1", ("A", "B", "A", "E"))
    out = rollout(tiny_policy, toy_env, [ep], mode="teacher")
    assert [p[0] for p in out.trajectories[0]] == ["A", "B", "A", "E"]  # B -> E is one two-hop action
    assert out.num_steps == 3 and out.num_labels == 3 and out.final_viewpoints == ["E"]
    assert torch.isfinite(out.nav_loss) and out.nav_loss > 0
    out.nav_loss.backward()
    assert all(torch.isfinite(p.grad).all() for p in tiny_policy.parameters() if p.grad is not None)
    tiny_policy.zero_grad()


def test_training_rollouts_stop_at_the_goal(toy_env, toy_graphs, toy_episode, tiny_policy):
    # the policy never stops by itself; exploring every node must hit the goal, and the forced stop ends there
    episodes = [
        toy_episode("s1", ("A", "B", "C")),
        toy_episode("s1", ("E", "A", "B", "D")),
        toy_episode("s2", ("P0", "P1")),
    ]
    out = rollout(
        NoStop(tiny_policy), toy_env, episodes, mode="sample", max_steps=10, generator=torch.Generator().manual_seed(0)
    )
    assert out.final_viewpoints == ["C", "D", "P1"]
    for ep, traj in zip(episodes, out.trajectories):
        assert validate_trajectory(toy_graphs[ep.scan], traj, ep.start_vp)[-1] == ep.path[-1]
    # evaluation has no forced stop: without a stop action the agent explores until nothing is left
    out = rollout(NoStop(tiny_policy), toy_env, episodes[2:], mode="argmax", relocate_on_stop=False)
    assert out.final_viewpoints == ["P2"]


def test_eval_stop_moves_to_the_best_stop_node(toy_env, toy_episode):
    # step 1 at A: P(stop) = e / (e + e^2 + 1) ~ 0.25 but B scores higher; step 2 at B: P(stop) tiny, budget over
    policy = Scripted([1.0, -5.0])
    out = rollout(policy, toy_env, [toy_episode("s1", ("A", "B", "D"))], mode="argmax", max_steps=2)
    assert out.final_viewpoints == ["A"]
    assert [p[0] for p in out.trajectories[0]] == ["A", "B", "A"]
    policy.t = 0
    out = rollout(
        policy, toy_env, [toy_episode("s1", ("A", "B", "D"))], mode="argmax", max_steps=2, relocate_on_stop=False
    )
    assert out.final_viewpoints == ["B"]


def test_object_grounding_loss_and_prediction(toy_graphs, toy_views, toy_episode, tiny_policy):
    rng = np.random.default_rng(1)
    objects = {}
    for vp in toy_graphs["s1"].viewpoints:
        ids = ("o3", "o7") if vp == "D" else ("o1",)
        objects["s1", vp] = ObjectFeatures(
            rng.standard_normal((len(ids), 8)).astype(np.float32), np.zeros((len(ids), 2)),
            np.full((len(ids), 3), 0.1, dtype=np.float32), ids,
        )  # fmt: skip
    env = NavBatchEnv(toy_graphs, toy_views, objects={"reverie": objects})
    ep = toy_episode("s1", ("A", "B", "D"), task="reverie", goal_vps=("D",))
    ep = type(ep)(**{**ep.__dict__, "obj_id": "o7"})
    out = rollout(tiny_policy, env, [ep], mode="teacher")
    assert torch.isfinite(out.obj_loss) and out.obj_loss > 0  # one labelled step: at D
    assert out.pred_obj_ids[0] in ("o3", "o7")
    out = rollout(tiny_policy, env, [ep], mode="argmax")
    final = out.final_viewpoints[0]
    assert out.pred_obj_ids[0] in {o for o in objects["s1", final].ids}
    assert out.obj_loss == 0 and out.nav_loss == 0


def test_max_steps_per_task(toy_episode):
    eps = [toy_episode("s1", ("A",)), toy_episode("s1", ("A",), task="rxr_en"), toy_episode("s1", ("A",), task="soon")]
    assert max_steps_for(eps, train=True).tolist() == [15, 20, 15]
    assert max_steps_for(eps, train=False).tolist() == [15, 30, 20]
    assert set(MAX_STEPS["train"]) == set(MAX_STEPS["eval"])
    with pytest.raises(ValueError, match="valid modes"):
        rollout(None, None, eps, mode="greedy")  # type: ignore[arg-type]


def test_a_chosen_stop_away_from_the_goal_only_ends_evaluation_rollouts(toy_env, toy_episode):
    # the policy always wants to stop (P(stop) ~ 1); in training that keeps the agent in place until the budget
    ep = toy_episode("s1", ("A", "B", "D"))
    out = rollout(Scripted([30.0]), toy_env, [ep], mode="sample", max_steps=3,
                  generator=torch.Generator().manual_seed(0))  # fmt: skip
    assert out.num_steps == 3 and out.num_labels == 3
    assert [p[0] for p in out.trajectories[0]] == ["A"] and out.final_viewpoints == ["A"]
    out = rollout(Scripted([30.0]), toy_env, [ep], mode="argmax", max_steps=3)
    assert out.num_steps == 1 and out.final_viewpoints == ["A"]
