# Run folders: outputs/<task_name>/runs/<time> and, for -m, outputs/<task_name>/multiruns/<time>/<job number>.
run:
  dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S}
sweep:
  dir: ${paths.log_dir}/${task_name}/multiruns/${now:%Y-%m-%d_%H-%M-%S}
  subdir: ${hydra.job.num}
# .hydra/ (config.yaml, hydra.yaml, overrides.yaml) is written by samenav once the run may use its folder
# (samenav.train.run.write_hydra_files), not by Hydra before the checks: a refused relaunch leaves the folder as it was
output_subdir: null
job:
  chdir: false
job_logging:
  handlers:
    file:  # holds its records until the run claims the folder (samenav.train.lock.RunLogHandler)
      class: samenav.train.lock.RunLogHandler
      filename: ${hydra.runtime.output_dir}/${task_name}.log
help:  # `--help`: a usage line first, then Hydra's list of groups and the composed config
  app_name: python -m samenav.${task_name}
  header: "usage: ${hydra.help.app_name} [GROUP=OPTION ...] [KEY=VALUE ...] [-m] [--cfg job]\n"
