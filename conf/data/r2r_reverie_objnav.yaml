# The ablation mixture of Tables 2, 3, 6 and 7: R2R, REVERIE and ObjectNav, equal ratios.
defaults:
  - seven_tasks
train_tasks:
  r2r: 1
  reverie: 1
  objnav: 1
val_tasks: [r2r, reverie, objnav]
