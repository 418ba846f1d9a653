# GPU-sized world shaped like the real datasets: MP3D's 61 / 11 / 18 house split and the papers' episode counts
# (R2R 14k training instructions, REVERIE 10k, SOON 3k paths, RxR-EN ~26k, CVDN/NDH 4.7k, ObjectNav demos 58k on
# the train houses; ScaleVLN-style augmentation 200k).
name: paper
houses: {train: 61, val_unseen: 11, test: 18}
episodes:
  r2r: {train: 4675, val_seen: 340, val_unseen: 783, test: 1391}
  r2r_ce: {train: 3600, val_seen: 260, val_unseen: 610, test: 1000}
  reverie: {train: 3500, val_seen: 400, val_unseen: 1100, test: 2000}
  soon: {train: 1000, val_seen: 200, val_unseen: 400, test: 700}
  rxr_en: {train: 26000, val_seen: 2900, val_unseen: 4500, test: 4000}
  cvdn: {train: 4700, val_seen: 380, val_unseen: 900, test: 1400}
  objnav: {train: 58000, val_seen: 1000, val_unseen: 2200, test: 2200}
  scalevln: {train: 200000}
house:  # MP3D scans average ~117 panoramas: more two- and three-storey houses than the smaller presets
  floor_weights: [0.35, 0.45, 0.2]
