# @package _global_
# Table 4 (tab:discrete): SAME vs the multi-task DUET baseline (ScaleVLN-dagger: the same training without MoE) on
# the seven-task mixture ScaleVLN : R2R : RxR-EN : CVDN : REVERIE : SOON : ObjectNav = 10:1:1:1:1:1:2, one task per
# batch, DAgger, lambda = 0.8.
#   python -m samenav.train +experiment=main       # reference row: SAME
#   python -m samenav.train -m +experiment=main    # both rows (2 runs)
defaults:
  - override /data: seven_tasks
  - override /moe/routing: multi
  - override /moe/position: query
  - override /algo: dagger

moe:
  num_experts: 8
  top_k: 2
  balance_coef: 0.8
data:
  batching: sequential

hydra:
  sweep:
    dir: ${paths.log_dir}/${task_name}/multiruns/main/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      moe/routing: none,multi
