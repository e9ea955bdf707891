# tracking.tune grid (--grid @conf/tune/kalman_real.yaml, on top of --preset legacy) for the Kalman on real
# detections without velocities: each association metric with its own gate values, the two-stage matching,
# and the earlier knobs around the synth preset's values. A list of products: the grid is their union
# (72 points). streammotp.experiments.folds tunes its Kalman rows on it; conf/eval/kalman/nuscenes_mini.yaml
# is its best point on the 7 real mini_train scenes.
- association: [center]
  match_scale: [1.0, 2.0, 3.0]
  second_stage_score: [null, 0.2]
  max_age: [12]
  min_hits: [1, 2]
  birth_score: [0.2, 0.3]
  report_coasted: [true]
  track_score_hits: [3.0]
- association: [mahalanobis]
  mahalanobis_gate: [1.5, 2.0, 3.0]
  second_stage_score: [null, 0.2]
  max_age: [12]
  min_hits: [1, 2]
  birth_score: [0.2, 0.3]
  report_coasted: [true]
  track_score_hits: [3.0]
- association: [giou_bev]
  giou_min: [-0.7, -0.5, -0.3]
  second_stage_score: [null, 0.2]
  max_age: [12]
  min_hits: [1, 2]
  birth_score: [0.2, 0.3]
  report_coasted: [true]
  track_score_hits: [3.0]
