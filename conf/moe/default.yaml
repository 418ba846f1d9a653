# @package moe
# SAME's default MoE (paper §3, Tables 3-4): state-adaptive `multi` routing, visual-query experts, 8 experts, top-2.
# Switch parts from the command line: moe/routing=token  moe/position=ffn  moe.num_experts=16  moe.balance_coef=0.5
# Each routing / position is a declaration: samenav.models.routing.ROUTINGS (what the router reads),
# samenav.models.moe.POSITIONS (which sub-modules become experts); docs/extending.md adds one.
defaults:
  - routing: multi
  - position: query
  - _self_

num_experts: 8
top_k: 2            # weights renormalised over the chosen k
balance_coef: 0.8   # lambda of L = L_DAgger + lambda * L_balance (read by the trainer)
# how routers and steps combine into L_balance (docs/model.md, "Balance loss"): mean (over the routers of a step:
# the same lambda means the same for every routing), release (the SAME release's pooled form, summed over steps /
# batch size: use the release's lambda values as they are), sum (over routers: samenav before the mean default)
balance_reduction: mean
