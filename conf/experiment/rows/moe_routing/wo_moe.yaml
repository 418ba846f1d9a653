# @package _global_
# Table 2 row 'wo_moe' (experiments/specs/moe_routing.yaml).
defaults:
  - override /moe/routing: none
