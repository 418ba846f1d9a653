# Test-sized world: generates in a few seconds; every task and split has a handful of episodes.
name: tiny
houses: {train: 4, val_unseen: 1, test: 1}
episodes:  # paths (R2R / REVERIE / SOON: x3 instructions), instructions (RxR, ScaleVLN), instances (CVDN, ObjectNav)
  r2r: {train: 24, val_seen: 6, val_unseen: 6, test: 6}
  r2r_ce: {train: 12, val_seen: 6, val_unseen: 6, test: 6}  # R2R paths re-used in the continuous format
  reverie: {train: 16, val_seen: 4, val_unseen: 4, test: 4}
  soon: {train: 12, val_seen: 4, val_unseen: 4, test: 4}
  rxr_en: {train: 16, val_seen: 5, val_unseen: 5, test: 5}
  cvdn: {train: 16, val_seen: 6, val_unseen: 6, test: 6}
  objnav: {train: 16, val_seen: 4, val_unseen: 4, test: 4}
  scalevln: {train: 40}
