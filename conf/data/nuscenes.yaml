# A real nuScenes download (v1.0-trainval tables; sensor files are not needed): the group's schema
# streammotp.data.config.DataConfig holds this dataset's values as its defaults (and what each key means).
# data.dataroot=/path/to/nuscenes is required; data.tune_split names a split of your own for model selection
# and tracker tuning (null: val_split); real detectors emit up to 500 boxes per sample: set data.max_objects,
# or data.min_score.
defaults:
  - schema
  - _self_
tracklets:
  seed: ${seed}
