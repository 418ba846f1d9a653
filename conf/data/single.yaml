# One task: `data=single data.task=reverie` (val_tasks follow; scalevln has no validation splits).
defaults:
  - seven_tasks
task: r2r
train_tasks: ${data.task}
val_tasks: null            # null = the training tasks that have validation splits
