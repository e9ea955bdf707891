# The Kalman baseline as it was before the synth_tune split existed (tuned on the train scenes of another
# synthetic dataroot: synth.seed=1, 8 synth_train scenes, centerpoint; grid of gate scale {0.75,1,1.5} x max_age
# {2,4,6,8} x min_hits {1,2} x birth_score {0.2,0.4,0.5}; docs/tracking.md). The fields, their defaults and what
# each means: the schema streammotp.tracking.config.KalmanConfig; `motp-eval --cfg job` prints every value.
defaults:
  - schema
  - _self_

match_distance: {car: 2.0, truck: 2.5, bus: 3.0, trailer: 3.0, motorcycle: 2.0, bicycle: 1.5, pedestrian: 1.0}
min_hits: 2
max_age: 8
birth_score: 0.4
