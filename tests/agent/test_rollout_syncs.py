"""Host reads of device tensors on the training step's path, counted on the CPU (issue 27).

On a GPU every read of a device value by the host (``.item()``, ``int()`` / ``bool()`` of a tensor, ``.tolist()``,
``.cpu()`` / ``.numpy()``, ``nonzero`` and other data-dependent shapes) waits for all queued kernels, so a step
that does it per navigation step is bound by launches and syncs. The CPU has no such waits, so the test counts
the operations themselves: the aten ops that read a value on the host (a dispatch mode) and the tensor methods
that hand data to numpy / Python (patched). Each read is attributed to the model (a frame in
``samenav/models``) or to the agent (rollout, graph memory, batching, expert).

Agent side: a teacher-forced training rollout reads nothing per step and its outputs once at the end; a rollout
with sampled elements reads each step's actions once (the environment runs on the host and needs them).
Model side (another module's files, counted and reported, not bounded here): ``readout_index``'s read count and
the MoE's per-expert row counts.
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

from samenav.agent.rollout import rollout
from samenav.models import build_policy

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


@pytest.fixture(scope="module")
def setup(tiny_world: Path) -> tuple[Any, Any, list]:
    from samenav.data.layout import DataLayout
    from samenav.data.readers import read_episodes
    from samenav.sim.env import NavBatchEnv
    from samenav.sim.features import FeatureStore
    from samenav.sim.graph import Connectivity

    layout = DataLayout(tiny_world)
    graphs = Connectivity.load(layout.connectivity)
    env = NavBatchEnv(graphs, FeatureStore(layout.path("view_features")))
    torch.manual_seed(0)
    policy = build_policy("tiny", img_feat_dim=env.views.feature_dim).train()
    return policy, env, read_episodes("r2r", "train", layout, graphs=graphs)[:4]


def test_a_teacher_forced_training_step_reads_the_device_once(setup):
    policy, env, episodes = setup
    with counting() as reads:
        out = rollout(policy, env, episodes, mode="teacher")
        (out.nav_loss + out.balance_loss).backward()
    policy.zero_grad(set_to_none=True)
    assert out.num_steps > 2
    agent = side_total(reads.counts, "agent")
    assert agent == 1, f"agent-side host reads in {out.num_steps} steps: {dict(reads.counts)}"  # the end's one


def test_a_sampled_rollout_reads_each_steps_actions_once(setup):
    policy, env, episodes = setup
    with counting() as reads:
        out = rollout(policy, env, episodes * 2, mode=["teacher"] * 4 + ["sample"] * 4,
                      generator=torch.Generator().manual_seed(0))  # fmt: skip
    assert side_total(reads.counts, "agent") == out.num_steps, dict(reads.counts)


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
