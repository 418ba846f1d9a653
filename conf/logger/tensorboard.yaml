# TensorBoard (needs the tensorboard package) + CSV.
defaults:
  - csv
tensorboard:
  _target_: lightning.pytorch.loggers.tensorboard.TensorBoardLogger
  save_dir: ${paths.output_dir}/tensorboard
  name: null
  version: ""
  default_hp_metric: false
