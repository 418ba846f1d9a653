# @package _global_
# Table 5 (tab:continuous) and the supplementary full-results table: the Table 4 SAME checkpoint, evaluated zero-shot
# in the continuous environment (R2R-CE, continuous ObjectNav) through a waypoint predictor. Training is Table 4's
# SAME row; its runs are reused by `make reproduce-tables`, nothing is trained twice there.
#   python -m samenav.train +experiment=continuous    # = +experiment=main (SAME)
# The seven-task data config evaluates r2r_ce and objnav_ce (samenav.sim.continuous) beside the discrete tasks, so
# every such run writes the continuous cells.
defaults:
  - main
  - _self_

hydra:
  sweep:
    dir: ${paths.log_dir}/${task_name}/multiruns/continuous/${now:%Y-%m-%d_%H-%M-%S}
  sweeper:
    params:
      moe/routing: multi
