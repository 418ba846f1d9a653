# ScaleVLN's VLN-DUET folder (wz0919/ScaleVLN: VLN-DUET/map_nav_src/r2r/parser.py, scripts/r2r_b16_mix.sh): one
# connectivity folder for MP3D + HM3D + Gibson scans, CLIP ViT-B/16 view features of all three, the augmentation as
# an R2R-shaped file. Everything else as DUET.
name: scalevln
connectivity_dir: R2R/connectivity
view_features: R2R/features/clip_vit-b16_mp3d_hm3d_gibson.hdf5
r2r: R2R/annotations/R2R_{split}_enc.json
scalevln: R2R/annotations/R2R_scalevln_ft_aug_enc.json
rxr_en: RxR/annotations/rxr_{split}_guide_enc_xlmr.jsonl
reverie: REVERIE/annotations/REVERIE_{split}_enc.json
reverie_bboxes: REVERIE/annotations/BBoxes.json
reverie_obj_features: REVERIE/features/obj.avg.top3.min80_vit_base_patch16_224_imagenet.hdf5
soon: SOON/annotations/bert_enc/{split}_enc_pseudo_obj_label.jsonl
soon_obj_features: SOON/features/filtered_butd_bboxes.hdf5
cvdn: CVDN/annotations/{split}.json
objnav_dir: ObjectNav/annotations/{split}
r2r_ce: R2R_CE/{split}/{split}.json.gz
splits:
  scalevln: {train: train}
  soon: {train: train, val_seen: val_unseen_instrs, val_unseen: val_unseen_house, test: test}
files: {}
