# @package _global_
# Table 1 row 'r2r' (experiments/specs/data_mixture.yaml): the tasks it does not train on get ratio 0.
data:
  train_tasks:
    reverie: 0
    objnav: 0
