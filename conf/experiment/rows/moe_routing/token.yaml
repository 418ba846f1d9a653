# @package _global_
# Table 2 row 'token' (experiments/specs/moe_routing.yaml).
defaults:
  - override /moe/routing: token
