# The embedded synthetic default: `motp-data synth out=${paths.data}/synth` writes it.
dataroot: ${paths.data}/synth
version: v1.0-trainval
train_split: synth_train   # custom splits from <dataroot>/<version>/splits.json
val_split: synth_val          # what motp-eval and the demo's table report
tune_split: synth_tune        # validation during training, model selection, tracker tuning (never synth_val)
splits_file: null          # custom splits {name: [scene names]} from this file instead of <dataroot>/<version>/splits.json
sources: []               # train on several dataroots: [{dataroot, version, split, detections, splits_file, weight}, ...]
                          # (fields default to this config's; data/sources.py); validation stays on this dataroot
slice_len: 3               # k: consecutive keyframes per training window
window_stride: 1           # frames between window starts (1 = sliding window, as the paper)
max_objects: null          # N detection slots per frame; null = derived (max kept count, rounded up to 8)
history_len: 4             # Th keyframes of tracklet history (2 s)
future_len: 12             # Tf keyframes (6 s); futures are stored with Tf + 1 steps
min_score: null            # drop detections below this score before padding (null = keep all)
num_workers: 0             # make_window_buffer(prefetch=...): batches sampled ahead in threads; 0 = none (with >0 the sampler state runs ahead of the consumed batches, so resume is exact only with 0)
tracklets:                 # training tracklets (data/frames.py); extensions=full switches to `tracker`
  mode: previous           # previous: the matched detections of t-1 (paper) | tracker: what an online tracker holds
  max_age: 3               # tracker: instances last seen up to this many frames before t-1 are (lost) tracklets
  drop_prob: 0.1           # tracker: a matched detection is hidden from the tracks with this probability (extra misses)
  fp_prob: 1.0             # tracker: false positives of t-1 scoring >= fp_score become tracklets (labelled dustbin) ...
  fp_score: 0.3
  dup_prob: 0.1            # tracker: a track seen at t-1 keeps a stale twin at its previous box (labelled dustbin)
  seed: ${seed}
