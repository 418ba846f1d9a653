# CSV: <run dir>/csv/metrics.csv (the report's curves) and csv/hparams.yaml, which holds the whole composed
# config, run_name / run_group / run_tags included (samenav.report.logs.LogRunConfig): grep it to find a run.
csv:
  _target_: samenav.train.callbacks.CSVLogger   # appends across resumes (Lightning's deletes metrics.csv)
  save_dir: ${paths.output_dir}
  name: csv
  version: ""
