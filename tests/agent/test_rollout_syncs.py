"""Host reads of device tensors on the training step's path, counted on the CPU (issue 27).

On a GPU every read of a device value by the host (``.item()``, ``int()`` / ``bool()`` of a tensor, ``.tolist()``,
``.cpu()`` / ``.numpy()``, ``nonzero`` and other data-dependent shapes) waits for all queued kernels, so a step
that does it per navigation step is bound by launches and syncs. The CPU has no such waits, so the test counts
the operations themselves: the aten ops that read a value on the host (a dispatch mode) and the tensor methods
that hand data to numpy / Python (patched). Each read is attributed to the model (a frame in
``samenav/models``) or to the agent (rollout, graph memory, batching, expert).

Agent side: a teacher-forced training rollout reads nothing per step and its outputs once at the end; a rollout
with sampled elements reads each step's actions once (the environment runs on the host and needs them).
Model side: nothing, on the path a GPU takes — forward and backward, dense and with each kind of MoE dispatch
(``moe.static_dispatch``, forced here; the CPU's default sparse dispatch reads its row counts, free there). The
readout widths come from the graph memory's host counts (``NavInputs.read_sizes``), checked against the masks.
Where CUDA exists, ``torch.cuda.set_sync_debug_mode("error")`` makes any sync of the model's step an error.
"""

from __future__ import annotations

import sys
import weakref
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
import torch
from torch.utils._python_dispatch import TorchDispatchMode

import samenav.models.moe as moe
from samenav.agent.rollout import rollout
from samenav.models import SAMEPolicy, build_policy
from samenav.models.policy import head_reads

# aten ops whose result the host must read (a value, or a data-dependent shape)
HOST_READ_OPS = frozenset({"_local_scalar_dense", "nonzero", "masked_select", "unique_dim", "_unique2",
                           "unique_consecutive", "repeat_interleave"})  # fmt: skip
MODEL_DIR = f"{Path('samenav') / 'models'}"


def _side() -> str:
    """"model" when a policy frame is on the Python stack, else "agent"."""
    frame = sys._getframe(2)
    while frame is not None:
        if MODEL_DIR in frame.f_code.co_filename:
            return "model"
        frame = frame.f_back
    return "agent"


class HostReads(TorchDispatchMode):
    """Counts host reads per (side, what) while active."""

    def __init__(self) -> None:
        super().__init__()
        self.counts: Counter[tuple[str, str]] = Counter()

    def __torch_dispatch__(self, func: Any, types: Any, args: tuple = (), kwargs: dict | None = None) -> Any:
        name = func.overloadpacket.__name__
        if name in HOST_READ_OPS:
            self.counts[(_side(), name)] += 1
        return func(*args, **(kwargs or {}))


@contextmanager
def counting() -> Iterator[HostReads]:
    """Count host reads: the dispatch mode plus patched ``cpu`` / ``numpy`` / ``tolist`` (``x.cpu().numpy()``
    counts once)."""
    mode = HostReads()
    moved: dict[int, weakref.ref] = {}  # id -> the tensor ``cpu`` returned (tensors compare elementwise)
    saved = {name: getattr(torch.Tensor, name) for name in ("cpu", "numpy", "tolist")}

    def wrap(name: str) -> Any:
        method = saved[name]

        def counted(self: torch.Tensor, *args: Any, **kwargs: Any) -> Any:
            if not (name == "numpy" and id(self) in moved and moved[id(self)]() is self):
                mode.counts[(_side(), name)] += 1
            out = method(self, *args, **kwargs)
            if name == "cpu":
                moved[id(out)] = weakref.ref(out)
            return out

        return counted

    for name in saved:
        setattr(torch.Tensor, name, wrap(name))
    try:
        with mode:
            yield mode
    finally:
        for name, method in saved.items():
            setattr(torch.Tensor, name, method)


def side_total(counts: Counter, side: str) -> int:
    return sum(n for (s, _), n in counts.items() if s == side)


# dense DUET and one configuration per MoE code path: per-sample projections, per-sample FFN experts, token routing
# of a projection and of the FFN
CONFIGS = [None, ("multi", "query"), ("multi", "ffn"), ("token", "query"), ("token", "ffn")]
STEPS = 4  # every step takes the same code path: a few show it


pytestmark = pytest.mark.usefixtures("one_torch_thread")  # the counter dispatches every op through Python


@pytest.fixture(scope="module")
def world(tiny_world: Path) -> tuple[Any, dict[str, list]]:
    """The tiny world's environment (REVERIE objects included) and a few training episodes per task."""
    from samenav.data.layout import DataLayout
    from samenav.data.readers import read_episodes
    from samenav.sim.env import NavBatchEnv
    from samenav.sim.features import FeatureStore, ObjectStore
    from samenav.sim.graph import Connectivity

    layout = DataLayout(tiny_world)
    graphs = Connectivity.load(layout.connectivity)
    env = NavBatchEnv(graphs, FeatureStore(layout.path("view_features")),
                      objects={"reverie": ObjectStore(layout.object_features("reverie"))})
    episodes = {task: read_episodes(task, "train", layout, graphs=graphs)[:4] for task in ("r2r", "reverie")}
    return env, episodes


def tiny(env: Any, config: tuple[str, str] | None) -> SAMEPolicy:
    torch.manual_seed(0)
    node = None if config is None else {"routing": config[0], "position": config[1]}
    return build_policy("tiny", img_feat_dim=env.views.feature_dim, moe=node).train()


@pytest.fixture
def gpu_path(monkeypatch: pytest.MonkeyPatch) -> None:
    """The MoE dispatch a GPU takes (``moe.static_dispatch``), on this CPU."""
    monkeypatch.setattr(moe, "STATIC_DISPATCH", True)


@pytest.mark.parametrize("config", CONFIGS, ids=str)
def test_a_teacher_forced_training_step_reads_the_device_once(world, config, gpu_path):
    env, episodes = world
    policy = tiny(env, config)
    with counting() as reads:
        out = rollout(policy, env, episodes["r2r"][:3], mode="teacher", max_steps=STEPS)
        (out.nav_loss + out.balance_loss).backward()
    assert out.num_steps >= 3
    assert side_total(reads.counts, "agent") == 1, f"agent-side reads in {out.num_steps} steps: {dict(reads.counts)}"
    assert side_total(reads.counts, "model") == 0, f"model-side reads in {out.num_steps} steps: {dict(reads.counts)}"


@pytest.mark.parametrize("config", [None, ("token", "ffn")], ids=str)
def test_a_sampled_rollout_reads_each_steps_actions_once(world, config, gpu_path):
    env, episodes = world
    policy, batch = tiny(env, config), episodes["reverie"][:2] * 2  # with objects
    with counting() as reads:
        out = rollout(policy, env, batch, mode=["teacher"] * 2 + ["sample"] * 2, max_steps=STEPS,
                      generator=torch.Generator().manual_seed(0))  # fmt: skip
        (out.nav_loss + out.obj_loss + out.balance_loss).backward()
    assert side_total(reads.counts, "agent") == out.num_steps, dict(reads.counts)
    assert side_total(reads.counts, "model") == 0, dict(reads.counts)


def test_the_cpu_default_dispatch_reads_row_counts_the_gpu_path_does_not(world, monkeypatch):
    """The counter tells the two dispatches apart: the sparse one reads per-expert row counts (and the rows kept)."""
    env, episodes = world
    policy = tiny(env, ("token", "ffn"))
    found = {}
    for static in (False, True):
        monkeypatch.setattr(moe, "STATIC_DISPATCH", static)
        with counting() as reads:
            rollout(policy, env, episodes["r2r"][:2], mode="teacher", max_steps=2)
        found[static] = side_total(reads.counts, "model")
    assert found[True] == 0 and found[False] > 0, found


@pytest.mark.parametrize("task", ["r2r", "reverie"])
def test_the_graph_memorys_read_sizes_are_the_masks_counts(world, task):
    """``NavInputs.read_sizes`` (host counts) equal what the policy's masks give: a smaller count would drop
    tokens the heads read."""
    env, episodes = world
    policy = tiny(env, None)
    navigate, seen = policy.navigate, []

    def checking(text: Any, pano: Any, nav: Any) -> Any:
        reads = head_reads(nav.gmap_mask, nav.gmap_visited, nav.local_nav_mask, nav.local_mask, nav.num_views)
        seen.append((nav.read_sizes, tuple(int(r.sum(1).max()) for r in reads)))
        return navigate(text, pano, nav)

    policy.navigate = checking  # an instance attribute shadowing the method for this policy only
    with torch.no_grad():
        rollout(policy, env, episodes[task][:3] * 2, mode=["teacher"] * 3 + ["sample"] * 3, max_steps=8,
                generator=torch.Generator().manual_seed(1))  # fmt: skip
    assert len(seen) > 2
    assert all(host == device for host, device in seen), seen


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
@pytest.mark.parametrize("config", CONFIGS, ids=str)
def test_the_models_step_does_not_synchronise_cuda(world, config):
    """On a GPU, the policy's calls of a training step and its backward run with syncs made errors."""
    env, episodes = world
    policy = tiny(env, config).cuda()
    for name in ("encode_text", "encode_panorama", "navigate"):
        setattr(policy, name, _no_sync(getattr(policy, name)))
    out = rollout(policy, env, episodes["reverie"], mode="teacher")
    loss = out.nav_loss + out.obj_loss + out.balance_loss
    with sync_errors():
        loss.backward()
    assert out.num_steps > 2


@contextmanager
def sync_errors() -> Iterator[None]:
    torch.cuda.synchronize()  # what was queued before may sync; inside, nothing may
    torch.cuda.set_sync_debug_mode("error")
    try:
        yield
    finally:
        torch.cuda.set_sync_debug_mode("default")


def _no_sync(method: Any) -> Any:
    def call(*args: Any) -> Any:
        with sync_errors():
            return method(*args)

    return call


def test_the_counter_sees_item_int_and_nonzero():
    """The counter is not blind: the reads it is meant to catch are counted."""
    x = torch.arange(4.0)
    with counting() as reads:
        x.sum().item()
        int(x.max())
        bool(x.any())
        x.nonzero()
        x.cpu().numpy()
        x.tolist()
    assert reads.counts[("agent", "_local_scalar_dense")] == 3
    assert reads.counts[("agent", "nonzero")] == 1
    assert reads.counts[("agent", "cpu")] == 1 and ("agent", "numpy") not in reads.counts
    assert reads.counts[("agent", "tolist")] == 1
