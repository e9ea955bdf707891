# The Kalman baseline tuned on the 7 real nuScenes-mini train scenes with the real MEGVII detections (which
# have no velocities): python -m streammotp.tracking.tune --preset legacy --grid @conf/tune/kalman_real.yaml
# --no-predictions --dataroot ../shared/data/nuscenes-mini-keyframes --version v1.0-mini --split mini_train
# --detections ../shared/data/nuscenes-mini-keyframes/detections/megvii_mini_train.json
# (72 points; tuned and measured on the same scenes; results: docs/real_data.md).
defaults:
  - legacy
  - _self_
association: mahalanobis
mahalanobis_gate: 2.0
max_age: 12
min_hits: 1
birth_score: 0.2
report_coasted: true
track_score_hits: 3.0
