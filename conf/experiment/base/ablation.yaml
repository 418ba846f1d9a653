# @package _global_
# The shared ablation setup of Tables 1, 2, 3, 6 and 7, which their experiment files extend (`defaults: [base/ablation]`):
# multi-task tuning on R2R, REVERIE and ObjectNav (data=r2r_reverie_objnav: its task ratios and evaluated tasks are
# written there, once), 8 experts top-2 on the visual query routed by the multimodal state (SAME), DAgger, one task
# per batch, lambda = 0.8. Not an experiment of its own: conf/experiment/<table>.yaml are.
defaults:
  - override /data: r2r_reverie_objnav
  - override /moe/routing: multi
  - override /moe/position: query
  - override /algo: dagger

moe:
  num_experts: 8
  top_k: 2
  balance_coef: 0.8
data:
  batching: sequential
