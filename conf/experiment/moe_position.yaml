# @package _global_
# Table 3 (tab:moe_position): where the experts sit. The ablation setup of Table 2 with SAME routing.
#   python -m samenav.train +experiment=moe_position       # reference row: visual-query experts (= Table 2's SAME)
#   python -m samenav.train -m +experiment=moe_position    # the whole table (3 runs)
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
    dir: ${paths.log_dir}/${task_name}/multiruns/moe_position/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      moe/position: ffn,query,kv
