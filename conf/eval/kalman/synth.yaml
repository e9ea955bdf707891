# The Kalman baseline tuned on the synthetic tuning split (python -m streammotp.tracking.tune --preset legacy
# --split synth_tune --detections <dataroot>/detections/centerpoint.json, grid: match_scale {1, 1.5} x max_age
# {8, 12, 16} x min_hits {1, 2} x birth_score {0.3, 0.4} x report_coasted x track_score_hits {0, 3}; docs/tracking.md).
defaults:
  - legacy
  - _self_
max_age: 12
min_hits: 1
birth_score: 0.3
report_coasted: true
track_score_hits: 3.0
