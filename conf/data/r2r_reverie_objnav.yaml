# The ablation mixture of Tables 2, 3, 6 and 7: R2R, REVERIE and ObjectNav, equal ratios. All seven ratios are
# spelled out: a mapping merges into seven_tasks' one, so an unlisted task would keep its ratio there.
defaults:
  - seven_tasks
train_tasks: {scalevln: 0, r2r: 1, rxr_en: 0, cvdn: 0, reverie: 1, soon: 0, objnav: 1}
val_tasks: [r2r, reverie, objnav]
