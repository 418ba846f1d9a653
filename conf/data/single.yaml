# One task: `data=single data.train_tasks=reverie` (validated on the same task; scalevln has no validation splits).
defaults:
  - seven_tasks
train_tasks: r2r
val_tasks: null            # null = the training tasks that have validation splits
