# @package _global_
# The paper's StreamMOTP as printed: every extension off (conf/extensions/full.yaml lists them).
model:
  motion_prior: none
  free_modes: 0
  vel_flag: false
  vel_dropout: 0.0
  geo_affinity: false
  mode_target_temp: null
train:
  own_assoc:
    enabled: false
data:
  tracklets:
    mode: previous
eval:
  assignment: greedy
  max_age: 3
  output_coasted: false
  gate_m: null
  min_hits: 1
  second_stage_score: null
  birth_suppress_scale: null
  coast_history: true
  coast_min_step_m: 0.0
  track_score_hits: 0.0
  top_mode: probability
