# The nine real nuScenes-mini keyframe scenes beside the project (../shared, read-only; NOTICE.md there).
# Detections: detector=json detector.path='${data.dataroot}/detections/megvii_mini_train.json' (real
# MEGVII, the 7 mini_train scenes) or .../centerpoint_mini_train_0553_0796.json (real CenterPoint, 2 of them).
# mini_val (scene-0103, scene-0916) is the kept-aside test: nothing is fitted, tuned or selected on it,
# so validation during training runs on the training scenes (tune_split) unless a splits file names
# another tuning split (data.splits_file=F data.train_split=A data.tune_split=B, F outside ../shared).
dataroot: ${paths.root}/../shared/data/nuscenes-mini-keyframes
version: v1.0-mini
train_split: mini_train    # 7 scenes here (scene-0061 of the devkit's list is absent)
val_split: mini_val        # what motp-eval reports
tune_split: mini_train     # validation during training, best.pt, tracker tuning: never mini_val
splits_file: null          # custom splits {name: [scene names]} from this file instead of <dataroot>/<version>/splits.json
sources: []               # train on several dataroots: [{dataroot, version, split, detections, splits_file, weight}, ...]
                          # (fields default to this config's; data/sources.py); validation stays on this dataroot
slice_len: 3
window_stride: 1
max_objects: null          # the real files: up to ~100 boxes per sample (null = derived, rounded up to 8)
history_len: 4
future_len: 12
min_score: null
num_workers: 0             # see conf/data/synth.yaml
tracklets:                 # training tracklets (data/frames.py); extensions=full switches to `tracker`
  mode: previous
  max_age: 3
  drop_prob: 0.1
  fp_prob: 1.0
  fp_score: 0.3
  dup_prob: 0.1
  seed: ${seed}
