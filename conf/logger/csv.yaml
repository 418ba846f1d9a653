csv:
  _target_: samenav.train.callbacks.CSVLogger   # appends across resumes (Lightning's deletes metrics.csv)
  save_dir: ${paths.output_dir}
  name: csv
  version: ""
