# The Kalman baseline as it was before the synth_tune split existed (tuned on the train scenes of another
# synthetic dataroot: synth.seed=1, 8 synth_train scenes, centerpoint; grid of gate scale {0.75,1,1.5} x max_age
# {2,4,6,8} x min_hits {1,2} x birth_score {0.2,0.4,0.5}; docs/tracking.md). Fields of tracking.kalman.KalmanConfig.
match_distance: {car: 2.0, truck: 2.5, bus: 3.0, trailer: 3.0, motorcycle: 2.0, bicycle: 1.5, pedestrian: 1.0}
association: center      # center: centre distance < match_distance | giou_bev: BEV GIoU > giou_min | mahalanobis: < mahalanobis_gate
giou_min: -0.5           # one value or per class (giou_bev)
mahalanobis_gate: 3.0    # standard deviations of the predicted position, one value or per class (mahalanobis)
second_stage_score: null # detections below it meet only the tracks the others left unmatched; null = one stage
unknown_velocity_speed: null  # m/s per class (center): gate + speed x gap for a track whose velocity is not yet seen
min_hits: 2
max_age: 8
birth_score: 0.4
accel_std: 2.0
pos_std: 0.3
vel_std: 1.0
use_det_velocity: true
omega_smoothing: 0.5
omega_max: 1.0
heading_min_speed: 1.0
report_detection: true   # report the matched detection's centre (false: the KF posterior)
report_coasted: false    # also report lost confirmed tracks (up to max_age) at their KF prediction
coast_score_decay: 0.5   # ... their tracking_score = last score * decay ** misses
track_score_hits: 0.0    # > 0: tracking_score = detection score * (1 - exp(-hits / this))
modes:   # K = 6 futures: CTRV, CV, CTRV +/- 0.15 rad/s, slower, faster
  - {omega_scale: 1.0, omega_offset: 0.0, speed_scale: 1.0, prob: 0.30}
  - {omega_scale: 0.0, omega_offset: 0.0, speed_scale: 1.0, prob: 0.25}
  - {omega_scale: 1.0, omega_offset: 0.15, speed_scale: 1.0, prob: 0.10}
  - {omega_scale: 1.0, omega_offset: -0.15, speed_scale: 1.0, prob: 0.10}
  - {omega_scale: 1.0, omega_offset: 0.0, speed_scale: 0.6, prob: 0.15}
  - {omega_scale: 1.0, omega_offset: 0.0, speed_scale: 1.3, prob: 0.10}
