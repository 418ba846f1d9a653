# Weights & Biases, offline unless you are logged in (WANDB_API_KEY, `wandb login`) or WANDB_MODE says otherwise;
# `wandb sync <run dir>/wandb/offline-run-*` uploads an offline run later. CSV is always written too.
defaults:
  - csv
wandb:
  _target_: lightning.pytorch.loggers.wandb.WandbLogger
  save_dir: ${paths.output_dir}
  offline: ${samenav.wandb_offline:}
  project: samenav
  name: ${task_name}
  group: ""
  tags: []
  log_model: false
  id: null
