# CPU-sized world (the `quick` training profile): thousands of training instructions per task over 40 houses,
# ~150 validation episodes per task and split on 6 held-out houses (val_unseen) and 6 more (test), and the
# ScaleVLN-style augmentation in 60 houses of its own (as ScaleVLN's HM3D scans: more environments, not just more
# instructions, is what makes it help on unseen houses).
name: small
houses: {train: 40, val_unseen: 6, test: 6, scalevln: 60}
episodes:  # paths (R2R / REVERIE / SOON: x3 instructions), instructions (RxR, ScaleVLN), instances (CVDN, ObjectNav)
  r2r: {train: 1500, val_seen: 50, val_unseen: 50, test: 50}
  r2r_ce: {train: 300, val_seen: 50, val_unseen: 50, test: 50}
  reverie: {train: 800, val_seen: 50, val_unseen: 50, test: 50}
  soon: {train: 500, val_seen: 50, val_unseen: 50, test: 50}
  rxr_en: {train: 1500, val_seen: 160, val_unseen: 160, test: 160}
  cvdn: {train: 1500, val_seen: 150, val_unseen: 150, test: 150}
  objnav: {train: 1500, val_seen: 150, val_unseen: 150, test: 150}
  scalevln: {train: 8000}
