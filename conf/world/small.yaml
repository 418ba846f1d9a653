# CPU-sized world (the `quick` training profile): thousands of training instructions per task over 40 houses,
# >= 500 evaluation episodes per task on 12 held-out houses for val_unseen and 12 more for test (so that the
# evaluation's own noise is small beside the seed-to-seed spread; house-to-house variation is part of that noise),
# ~150 per task for val_seen (the training houses), and the ScaleVLN-style augmentation in 60 houses of its own (as
# ScaleVLN's HM3D scans: more environments, not just more instructions, is what makes it help on unseen houses).
# The selection validation during training reads a capped subset (data.val_max_episodes in conf/profile/quick.yaml).
name: small
houses: {train: 40, val_unseen: 12, test: 12, scalevln: 60}
episodes:  # paths (R2R / REVERIE / SOON: x3 instructions), instructions (RxR, ScaleVLN), instances (CVDN, ObjectNav)
  r2r: {train: 1500, val_seen: 50, val_unseen: 170, test: 170}
  r2r_ce: {train: 300, val_seen: 50, val_unseen: 170, test: 170}  # R2R paths re-used in continuous space
  reverie: {train: 800, val_seen: 50, val_unseen: 170, test: 170}
  soon: {train: 500, val_seen: 50, val_unseen: 170, test: 170}
  rxr_en: {train: 1500, val_seen: 160, val_unseen: 580, test: 580}  # ~10% are hi-IN records the reader drops
  cvdn: {train: 1500, val_seen: 150, val_unseen: 510, test: 510}
  objnav: {train: 1500, val_seen: 150, val_unseen: 510, test: 510}
  scalevln: {train: 8000}
