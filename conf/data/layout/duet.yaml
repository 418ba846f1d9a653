# VLN-DUET's datasets/ folder (map_nav_src/*/parser.py and data_utils.py of cshizhe/VLN-DUET): ViT-B/16 ImageNet view
# and REVERIE object features, SOON's BUTD boxes; SOON's own split names (soon/main.py); RxR as VLN-HAMT reads it
# (finetune_src/r2r/data_utils.py: rxr_{split}_guide_enc_xlmr.jsonl). DUET names no ScaleVLN, CVDN, ObjectNav or
# R2R-CE file: those keep samenav's names.
name: duet
connectivity_dir: R2R/connectivity
view_features: R2R/features/pth_vit_base_patch16_224_imagenet.hdf5
r2r: R2R/annotations/R2R_{split}_enc.json
scalevln: ScaleVLN/annotations/scalevln_{split}_enc.jsonl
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
  # DUET validates SOON on val_unseen_instrs (seen houses, new instructions) and val_unseen_house
  soon: {train: train, val_seen: val_unseen_instrs, val_unseen: val_unseen_house, test: test}
files: {}
