# @package _global_
# Table 2 row 'task' (experiments/specs/moe_routing.yaml).
defaults:
  - override /moe/routing: task
