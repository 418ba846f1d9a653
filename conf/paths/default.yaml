# Where things go. root_dir defaults to the current directory (override with SAMENAV_ROOT or paths.root_dir=...).
root_dir: ${oc.env:SAMENAV_ROOT,.}
data_dir: ${paths.root_dir}/data          # generated worlds are cached here: data/world-<preset>-seed<seed>
log_dir: ${paths.root_dir}/outputs         # run folders: outputs/<task_name>/runs/<time>
output_dir: ${hydra:runtime.output_dir}   # this run's folder: metrics.json, checkpoints/, submissions, logs
