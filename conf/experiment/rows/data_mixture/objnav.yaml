# @package _global_
# Table 1 row 'objnav' (experiments/specs/data_mixture.yaml): the tasks it does not train on get ratio 0.
data:
  train_tasks:
    r2r: 0
    reverie: 0
