# The seven-task mixture with tasks mixed inside each batch (Table 6 "mix").
defaults:
  - seven_tasks
batching: mix
