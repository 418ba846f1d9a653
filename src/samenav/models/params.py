"""Parameter counts per configuration: total, and active per navigation step (only top-k of E experts run).

    python -m samenav.models.params                                   # table: duet_base / small / tiny x positions
    python -m samenav.models.params model=small moe/position=query    # one configuration, trainer override syntax
    python -m samenav.models.params model=duet_base moe/routing=token moe/position=ffn moe.num_experts=16

"Active" counts what one sample uses at one step: every non-expert parameter plus ``top_k / E`` of each expert
stack (a routed sample runs k of the E experts). Models are built on the ``meta`` device, so even the paper size
costs no memory.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import nn

from .config import build_policy
from .moe import POSITIONS, MoEConfig, expert_parameters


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


def count_composed(overrides: Sequence[str]) -> tuple[str, MoEConfig, ParamCount, ParamCount]:
    """Count the configuration the overrides compose (default model ``small``) and its dense counterpart."""
    from .config import compose_config, split_model_override

    model, rest = split_model_override(overrides, default="small")
    cfg = compose_config(model, rest)
    with torch.device("meta"):
        policy = build_policy(cfg.model, cfg.moe, text_init=None)
    return model, policy.moe_config, count_parameters(policy), count_config(model)


def describe(model: str, moe: MoEConfig, count: ParamCount, dense: ParamCount) -> str:
    what = (f"routing={moe.routing} position={moe.position} experts={moe.num_experts} top_k={moe.top_k}"
            if moe.enabled else "dense (moe/routing=none)")
    return (f"model={model} {what}\n"
            f"  total params     {count.total:>12,d}  ({_m(count.total)})\n"
            f"  active per step  {count.active:>12,d}  ({_m(count.active)})\n"
            f"  in expert stacks {count.experts:>12,d}  ({_m(count.experts)})\n"
            f"  dense {model:9s}  {dense.total:>12,d}  ({_m(dense.total)}); MoE adds {_m(count.total - dense.total)}")


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m samenav.models.params", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("overrides", nargs="*", help="model=<config> and Hydra overrides (moe/position=..., ...)")
    parser.add_argument("--num-experts", type=int, default=8, help="experts in the table (no overrides)")
    parser.add_argument("--top-k", type=int, default=2, help="top-k in the table (no overrides)")
    args = parser.parse_args(argv)
    if args.overrides:
        from hydra.errors import HydraException

        try:
            print(describe(*count_composed(args.overrides)))
        except (ValueError, HydraException) as err:  # a bad override: Hydra's message on one line, exit status 2
            parser.error(" ".join(str(err).split()))
    else:
        print(format_table(table(num_experts=args.num_experts, top_k=args.top_k)))


if __name__ == "__main__":
    main()
