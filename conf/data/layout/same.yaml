# The SAME release's data/ folder (GengzeZhou/SAME: README.md "Data Preparation", src/configs/default.yaml
# `dataset`, `simulator`, `feature`). Split names as its configs map them (R2R train = train_mergesim, SOON
# val_seen / val_unseen = val_unseen_instrs / val_unseen_house, test = test_v2, CVDN test = test_cleaned, ObjectNav
# under MP3D/habitatweb and MP3D/v1). Object features are the release's LMDB folders (src/tasks/feature_db.py:
# msgpack-numpy records keyed {scan}_{viewpoint}; samenav.sim.lmdb_store); pointing the key at a DUET .hdf5 reads that.
# R2R-CE is not in the release.
name: same
connectivity_dir: simulator/connectivity
view_features: features/img_features/clip_vit-b16_mp3d_hm3d_gibson.hdf5
r2r: R2R/R2R_{split}_enc.json
scalevln: R2R/R2R_scalevln_aug_train_enc.json
rxr_en: RXR-EN/RXR-EN_{split}_enc.json
reverie: REVERIE/REVERIE_{split}_enc.json
reverie_bboxes: REVERIE/BBoxes.json
reverie_obj_features: features/obj_features/reverie_obj_feat
soon: SOON/{split}_enc_pseudo_obj_ade30k_label.jsonl
soon_obj_features: features/obj_features/soon_obj_feat
cvdn: CVDN/{split}.json
objnav_dir: MP3D/{split}
r2r_ce: R2R_CE/{split}/{split}.json.gz
splits:
  scalevln: {train: train}
  r2r: {train: train_mergesim, val_seen: val_seen, val_unseen: val_unseen, test: test}
  rxr_en: {train: train, val_seen: val_seen, val_unseen: val_unseen}
  soon: {train: train, val_seen: val_unseen_instrs, val_unseen: val_unseen_house, test: test_v2}
  cvdn: {train: train, val_seen: val_seen, val_unseen: val_unseen, test: test_cleaned}
  objnav: {train: habitatweb/train, val_seen: habitatweb/val_train_seen, val_unseen: v1/val}
files:
  soon: {test: SOON/test_v2_enc.jsonl}   # the test file has no pseudo labels, hence another name
