# TensorBoard + CSV. TensorBoard is optional: pip install -e ".[tensorboard]" (without it this logger is a config
# error that says so, before training starts).
defaults:
  - csv
tensorboard:
  _target_: lightning.pytorch.loggers.tensorboard.TensorBoardLogger
  save_dir: ${paths.output_dir}/tensorboard
  name: null
  version: ""
  default_hp_metric: false
