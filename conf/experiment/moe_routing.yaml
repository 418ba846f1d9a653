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
  # all seven ratios spelled out: a data config's train_tasks merges into seven_tasks', so unlisted tasks would stay in
  train_tasks: {scalevln: 0, r2r: 1, rxr_en: 0, cvdn: 0, reverie: 1, soon: 0, objnav: 1}
  val_tasks: [r2r, reverie, objnav]

hydra:
  sweep:
    dir: ${paths.log_dir}/${task_name}/multiruns/moe_routing/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      +experiment/rows/moe_routing: wo_moe,token,task,text,text_task,same,multi_task,same_wo_pretrain
