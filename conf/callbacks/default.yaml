# best.ckpt: highest mean normalised val-unseen SPL over tasks (samenav.train.results); last.ckpt: every
# `every_n_train_steps` steps (after the validation on a step that validates), on SIGTERM and at the end, for
# `ckpt_path=last` (samenav.train.callbacks.LastCheckpoint; docs/runs.md). `best` must stay before `last`.
best:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: best
  monitor: val_unseen/score
  mode: max
  save_top_k: 1
  save_last: false
  auto_insert_metric_name: false
  enable_version_counter: false
last:
  _target_: samenav.train.callbacks.LastCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  every_n_train_steps: 100
routing:
  _target_: samenav.train.callbacks.RoutingStatsLogger
  output_dir: ${paths.output_dir}
progress:   # sized by the budget (max_steps, or max_time with time left); writes progress.json (samenav.report.progress)
  _target_: samenav.report.progress.BudgetProgressBar
  refresh_rate: 1
  output_dir: ${paths.output_dir}
run_config:  # the whole composed config as every logger's hyperparameters (samenav.report.logs)
  _target_: samenav.report.logs.LogRunConfig
  output_dir: ${paths.output_dir}
compute:
  _target_: samenav.train.callbacks.ComputeSettings
  matmul_precision: ${matmul_precision}   # again on every DDP rank (spawned ranks inherit no torch settings)
