"""Pretraining runs on the tiny world: pretrain -> fine-tune end to end, exact resume, the config-keyed cache, the
upcycled MoE model equal to the dense one it starts from, and wrong checkpoints refused by init_from."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from samenav.errors import ConfigError, SamenavRunError
from samenav.models.weights import CHECKPOINT_FORMAT, load_checkpoint, load_policy, save_policy
from samenav.pretrain.run import POLICY_FILE, pretrain, pretrained_checkpoint
from samenav.train.config import compose_config

TRAIN_FAST = [
    "profile=smoke", "logger=csv", "~callbacks.progress", "trainer.enable_progress_bar=false",
    "trainer.enable_model_summary=false", "data.val_splits=[val_unseen]", "data.val_max_episodes=2",
    "data.val_batch_size=4", "data.batch_size=2", "eval_splits=[val_unseen]", "eval_max_episodes=2",
    "torch_threads=1", "trainer.max_steps=1", "trainer.val_check_interval=1",
]  # fmt: skip


def weights(path: Path) -> dict[str, torch.Tensor]:
    return torch.load(path, weights_only=False)["state_dict"]


@pytest.mark.slow
def test_pretrain_writes_a_policy_checkpoint_that_fine_tuning_starts_from(pretrained, tiny_world, tmp_path):
    from samenav.pretrain.run import SUMMARY_FILE
    from samenav.train.module import NavLightningModule
    from samenav.train.run import train

    raw = torch.load(pretrained / POLICY_FILE, weights_only=False)
    assert raw["format"] == CHECKPOINT_FORMAT and raw["config"]["moe"] is None
    assert not any(k.startswith(("heads.", "policy.")) for k in raw["state_dict"])  # the policy's own names only
    summary = __import__("json").loads((pretrained / SUMMARY_FILE).read_text())
    assert summary["status"] == "done" and summary["global_step"] == 2
    assert "heldout/score" in summary["heldout_metrics"]
    assert summary["policy_from"].endswith("best.ckpt")
    best = {k.removeprefix("policy."): v for k, v in weights(pretrained / "checkpoints" / "best.ckpt").items()
            if k.startswith("policy.")}  # fmt: skip
    assert all(torch.equal(best[k], v) for k, v in raw["state_dict"].items())

    # the fine-tuning module of a dense row starts exactly from it
    cfg = compose_config("train", [*TRAIN_FAST, f"data.root={tiny_world}", "moe/routing=none",
                                   f"init_from={pretrained / POLICY_FILE}"], tmp_path / "dense")  # fmt: skip
    module = NavLightningModule(model=cfg.model, moe=cfg.moe, algo=cfg.algo, optim=cfg.optim, tasks=cfg.task,
                                lr_schedule=cfg.lr_schedule, init_from=cfg.init_from, init_source="samenav")
    assert all(torch.equal(module.policy.state_dict()[k], v) for k, v in raw["state_dict"].items())

    # end to end: `python -m samenav.train init_from=<run>/policy.pt` (SAME's default MoE upcycles it) trains
    metrics = train(compose_config("train", [*TRAIN_FAST, f"data.root={tiny_world}",
                                             f"init_from={pretrained / POLICY_FILE}"], tmp_path / "same"))  # fmt: skip
    assert metrics["run"]["status"] == "done" and metrics["run"]["global_step"] == 1


def test_upcycled_moe_model_equals_the_dense_one(pretrained, world_data):
    from samenav.agent.rollout import rollout
    from samenav.models import build_policy

    dense = load_policy(pretrained / POLICY_FILE).eval()
    model = torch.load(pretrained / POLICY_FILE, weights_only=False)["config"]["model"]
    sizes = {k: model[k] for k in ("hidden_size", "num_heads", "ffn_size", "num_text_layers", "num_pano_layers",
                                   "num_local_layers", "num_global_layers")}  # fmt: skip
    for position in ("query", "ffn"):
        moe = build_policy("tiny", moe={"routing": "multi", "position": position, "num_experts": 4, "top_k": 2},
                           **sizes).eval()  # fmt: skip
        report = load_checkpoint(moe, pretrained / POLICY_FILE, source="samenav")
        assert report.upcycled and all(("router" in k) or ("routing" in k) for k in report.missing), report.missing
        episodes = world_data.train_episodes["r2r"][:4]
        env = world_data.resources.env("r2r")
        with torch.no_grad():
            a = rollout(dense, env, episodes, mode="teacher", graphs=world_data.resources.graphs)
            b = rollout(moe, env, episodes, mode="teacher", graphs=world_data.resources.graphs)
        torch.testing.assert_close(a.nav_losses, b.nav_losses, rtol=1e-5, atol=1e-5)
        a = rollout(dense, env, episodes, mode="argmax", graphs=world_data.resources.graphs)
        b = rollout(moe, env, episodes, mode="argmax", graphs=world_data.resources.graphs)
        assert a.trajectories == b.trajectories


@pytest.mark.parametrize("change", ["hidden_size=32", "vocab_size=1000"])
def test_init_from_a_checkpoint_of_another_size_names_tensors_and_writes_nothing(change, tiny_world, tmp_path):
    from samenav.models.config import build_policy, load_model_config
    from samenav.train.run import train

    key, value = change.split("=")
    other = build_policy("tiny", **{key: int(value)})
    cfg_model = {**load_model_config("tiny"), key: int(value)}
    path = tmp_path / "other.pt"
    save_policy(path, other, cfg_model, None)
    out = tmp_path / "run"
    tensor = "text_embeddings.word_embeddings.weight"
    with pytest.raises(SamenavRunError, match=rf"{tensor} \[\d+, \d+\] -> {tensor} \[30522, 64\]") as err:
        train(compose_config("train", [*TRAIN_FAST, f"data.root={tiny_world}", "moe/routing=none",
                                       f"init_from={path}"], out))  # fmt: skip
    assert err.value.exit_code == 2 and str(path) in str(err.value)
    assert not out.exists()


@pytest.mark.slow
def test_resume_continues_exactly(pretrain_cfg, tmp_path):
    schedule = ["trainer.val_check_interval=2", "callbacks.last.every_n_train_steps=2", "seed=3",
                "lr_schedule.name=linear", "lr_schedule.total_steps=4", "lr_schedule.warmup_steps=1"]
    whole = pretrain(pretrain_cfg(tmp_path / "whole", "trainer.max_steps=4", *schedule))
    part = tmp_path / "part"
    pretrain(pretrain_cfg(part, "trainer.max_steps=2", *schedule))
    resumed = pretrain(pretrain_cfg(part, "trainer.max_steps=4", "ckpt_path=last", *schedule))
    assert resumed["resumed_from"].endswith("last.ckpt") and resumed["global_step"] == whole["global_step"] == 4
    a, b = weights(tmp_path / "whole" / "checkpoints" / "last.ckpt"), weights(part / "checkpoints" / "last.ckpt")
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    assert resumed["heldout_metrics"] == whole["heldout_metrics"]


def test_a_cached_run_is_reused(pretrain_cfg, tmp_path):
    overrides = ["cache=true", f"paths.data_dir={tmp_path / 'data'}", "trainer.max_steps=1",
                 "trainer.val_check_interval=1"]  # fmt: skip
    first = pretrain(pretrain_cfg(tmp_path / "a", *overrides))
    policy = Path(first["policy"])
    assert policy.parent.parent == tmp_path / "data" / "pretrained" and policy.parent.name == f"smoke-{first['key']}"
    stamp = policy.stat().st_mtime_ns
    second = pretrain(pretrain_cfg(tmp_path / "b", *overrides))
    assert second == first and policy.stat().st_mtime_ns == stamp  # nothing retrained
    assert not (tmp_path / "b").exists()
    other = pretrain_cfg(tmp_path / "c", *overrides, "proxy.mlm_mask_rate=0.2")
    from samenav.pretrain.run import cache_key

    assert cache_key(other) != first["key"]  # another config: another checkpoint


def test_ensure_pretrained_makes_the_checkpoint_once(fast_overrides, tmp_path):
    from samenav.pretrain.run import ensure_pretrained

    overrides = [*fast_overrides, "cache=true", f"paths.data_dir={tmp_path}", "trainer.max_steps=1",
                 "trainer.val_check_interval=1"]  # fmt: skip
    path = ensure_pretrained(overrides)
    assert path == pretrained_checkpoint(overrides) and path.is_file()
    stamp = path.stat().st_mtime_ns
    assert ensure_pretrained(overrides) == path and path.stat().st_mtime_ns == stamp


def test_pretrained_checkpoint_names_the_quick_cache(tmp_path):
    path = pretrained_checkpoint(["profile=quick", f"paths.data_dir={tmp_path}"])
    assert path.name == POLICY_FILE and path.parent.parent == tmp_path / "pretrained"
    assert path.parent.name.startswith("quick-")
    with pytest.raises(ConfigError, match="cache"):
        pretrained_checkpoint(["profile=smoke"])


def test_pretraining_can_start_from_a_checkpoint(pretrained, pretrain_cfg, tmp_path):
    from samenav.pretrain.run import build_pretrain_module

    cfg = pretrain_cfg(tmp_path / "run", f"init_from={pretrained / POLICY_FILE}")
    module = build_pretrain_module(cfg, mrc_classes=60)
    saved = torch.load(pretrained / POLICY_FILE, weights_only=False)["state_dict"]
    assert all(torch.equal(module.policy.state_dict()[k], v) for k, v in saved.items())
    assert module.heads.mlm is not None and module.heads.mrc is not None  # the heads start fresh
