# samenav's own layout: what the procedural world writes by default. DUET's folders and annotation names, its own
# names for the (CLIP ViT-B/16) feature files, RxR as the RxR release's raw guide files, the augmentation as JSON
# lines. Keys: samenav.data.layout.DataLayout; docs/data.md.
name: samenav
connectivity_dir: R2R/connectivity
view_features: R2R/features/clip_vit-b16_views.hdf5
r2r: R2R/annotations/R2R_{split}_enc.json
scalevln: ScaleVLN/annotations/scalevln_{split}_enc.jsonl
rxr_en: RxR/annotations/rxr_{split}_guide.jsonl
reverie: REVERIE/annotations/REVERIE_{split}_enc.json
reverie_bboxes: REVERIE/annotations/BBoxes.json
reverie_obj_features: REVERIE/features/obj.avg.top3.min80_clip_vit-b16.hdf5
soon: SOON/annotations/bert_enc/{split}_enc_pseudo_obj_label.jsonl
soon_obj_features: SOON/features/filtered_butd_bboxes.hdf5
cvdn: CVDN/annotations/{split}.json
objnav_dir: ObjectNav/annotations/{split}
r2r_ce: R2R_CE/{split}/{split}.json.gz
splits:
  scalevln: {train: train}
files: {}
