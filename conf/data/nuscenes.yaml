# A real nuScenes download (v1.0-trainval tables; sensor files are not needed).
dataroot: ???              # data.dataroot=/path/to/nuscenes
version: v1.0-trainval
train_split: train
val_split: val
tune_split: null           # a split of your own for model selection and tracker tuning (null: val_split)
splits_file: null          # custom splits {name: [scene names]} from this file instead of <dataroot>/<version>/splits.json
sources: []               # train on several dataroots: [{dataroot, version, split, detections, splits_file, weight}, ...]
                          # (fields default to this config's; data/sources.py); validation stays on this dataroot
slice_len: 3
window_stride: 1
max_objects: null          # real detectors emit up to 500 boxes per sample: set it, or min_score
history_len: 4
future_len: 12
min_score: null
num_workers: 0             # see conf/data/synth.yaml
tracklets:                 # training tracklets (data/frames.py); extensions=full switches to `tracker`
  mode: previous           # previous: the matched detections of t-1 (paper) | tracker: what an online tracker holds
  max_age: 3               # tracker: instances last seen up to this many frames before t-1 are (lost) tracklets
  drop_prob: 0.1           # tracker: a matched detection is hidden from the tracks with this probability (extra misses)
  fp_prob: 1.0             # tracker: false positives of t-1 scoring >= fp_score become tracklets (labelled dustbin) ...
  fp_score: 0.3
  dup_prob: 0.1            # tracker: a track seen at t-1 keeps a stale twin at its previous box (labelled dustbin)
  seed: ${seed}
