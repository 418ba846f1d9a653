# @package _global_
# Table 2 (tab:moe_type): what the MoE router reads. Also the shared ablation setup of Tables 2, 3, 6 and 7:
# multi-task tuning on R2R, REVERIE and ObjectNav, 8 experts top-2 on the visual query, DAgger, one task per batch,
# lambda = 0.8.
#   python -m samenav.train +experiment=moe_routing       # reference row: SAME (multimodal-state routing)
#   python -m samenav.train -m +experiment=moe_routing    # the whole table (8 runs)
# "SAME w/o pretrain" changes the initialisation, not the routing, so the rows are not one moe/routing axis: the
# sweep runs over conf/experiment/rows/moe_routing/ (one file per row, the same overrides as
# experiments/specs/moe_routing.yaml).
defaults:
  - base/ablation
  - _self_

hydra:
  sweep:
    dir: ${paths.log_dir}/${task_name}/multiruns/moe_routing/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      +experiment/rows/moe_routing: wo_moe,token,task,text,text_task,same,multi_task,same_wo_pretrain
