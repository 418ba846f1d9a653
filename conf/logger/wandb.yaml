# Weights & Biases, offline unless you are logged in (WANDB_API_KEY, `wandb login`) or WANDB_MODE says otherwise;
# `wandb sync <run dir>/wandb/offline-run-*` uploads an offline run later (docs/report.md). CSV is always written too.
# Runs are named <experiment>/<row>/s<seed> (plain runs train/s<seed>), grouped by table or experiment and tagged
# with the profile and task mixture (conf/train.yaml's run_name / run_group / run_tags, samenav.report.naming); the
# whole composed config is logged as the run's config (samenav.report.logs.LogRunConfig).
defaults:
  - csv
wandb:
  _target_: lightning.pytorch.loggers.wandb.WandbLogger
  save_dir: ${paths.output_dir}
  offline: ${samenav.wandb_offline:}
  project: samenav
  name: ${run_name}
  group: ${run_group}
  tags: ${run_tags}
  log_model: false
  id: null
