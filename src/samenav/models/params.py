"""Parameter counts per configuration: total, and active per navigation step (only top-k of E experts run).

``python -m samenav.models.params`` prints the table for duet_base / small / tiny x positions x dense / 8 experts.
Models are built on the ``meta`` device, so even the paper size costs no memory.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import nn

from .moe import POSITIONS, MoEConfig, expert_parameters
from .policy import build_policy


@dataclass(frozen=True)
class ParamCount:
    total: int
    active: int  # per sample per step: every non-expert parameter + top_k / E of the experts
    experts: int  # parameters inside expert stacks


def count_parameters(policy: nn.Module) -> ParamCount:
    total = sum(p.numel() for p in policy.parameters())
    experts = sum(p.numel() for _, p in expert_parameters(policy))
    moe: MoEConfig = getattr(policy, "moe_config", MoEConfig())
    inactive = experts * (moe.num_experts - moe.top_k) // moe.num_experts if experts else 0
    return ParamCount(total=total, active=total - inactive, experts=experts)


def count_config(model: str, moe: MoEConfig | None = None) -> ParamCount:
    with torch.device("meta"):
        policy = build_policy(model, moe=moe, text_init=None)
    return count_parameters(policy)


def table(models: Sequence[str] = ("duet_base", "small", "tiny"), num_experts: int = 8, top_k: int = 2,
          routing: str = "multi") -> list[dict[str, object]]:
    rows: list[dict[str, object]] = []
    for model in models:
        dense = count_config(model)
        rows.append(dict(model=model, position="-", experts=0, total=dense.total, active=dense.active, added=0))
        for position in POSITIONS:
            c = count_config(model, MoEConfig(routing=routing, position=position, num_experts=num_experts,
                                              top_k=top_k))
            rows.append(dict(model=model, position=position, experts=num_experts, total=c.total, active=c.active,
                             added=c.total - dense.total))
    return rows


def _m(n: object) -> str:
    return f"{int(n) / 1e6:.2f}M"  # type: ignore[call-overload]


def format_table(rows: list[dict[str, object]]) -> str:
    lines = ["| model | MoE position | experts | total params | active / step | added by MoE |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['model']} | {r['position']} | {r['experts'] or 'dense'} | {_m(r['total'])} | "
                     f"{_m(r['active'])} | {'+' + _m(r['added']) if r['experts'] else '-'} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m samenav.models.params", description=__doc__)
    parser.add_argument("--models", nargs="+", default=["duet_base", "small", "tiny"])
    parser.add_argument("--num-experts", type=int, default=8)
    parser.add_argument("--top-k", type=int, default=2)
    args = parser.parse_args(argv)
    print(format_table(table(args.models, args.num_experts, args.top_k)))


if __name__ == "__main__":
    main()
