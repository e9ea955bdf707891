# The nine real nuScenes-mini keyframe scenes beside the project (../shared, read-only; NOTICE.md there).
# Detections: detector=json detector.path='${data.dataroot}/detections/megvii_mini_train.json' (real
# MEGVII, the 7 mini_train scenes) or .../centerpoint_mini_train_0553_0796.json (real CenterPoint, 2 of them).
# mini_val (scene-0103, scene-0916) is the kept-aside test: nothing is fitted, tuned or selected on it,
# so validation during training runs on the training scenes (tune_split) unless a splits file names
# another tuning split (data.splits_file=F data.train_split=A data.tune_split=B, F outside ../shared).
# The real files hold up to ~100 boxes per sample (data.max_objects: null = derived, rounded up to 8).
defaults:
  - schema
  - _self_
dataroot: ${paths.root}/../shared/data/nuscenes-mini-keyframes
version: v1.0-mini
train_split: mini_train    # 7 scenes here (scene-0061 of the devkit's list is absent)
val_split: mini_val        # what motp-eval reports
tune_split: mini_train     # validation during training, best.pt, tracker tuning: never mini_val
tracklets:
  seed: ${seed}
