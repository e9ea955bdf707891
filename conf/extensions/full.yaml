# @package _global_
# Every extension beyond the paper on (each is also a switch of its own; extensions=paper turns all off):
# - model.vel_flag / vel_dropout: "velocity unknown" input, so one model serves detectors with and without velocities
# - model.motion_prior=cv: prediction modes (all but model.free_modes) as residuals over the constant-velocity path
# - model.geo_affinity: a learned pairwise term from the proposal's pose in the tracklet's predicted frame
# - model.mode_target_temp: soft mode-classification targets, so the most probable mode is one that is never far off
# - data.tracklets.mode=tracker: training tracklets as an online tracker holds them (lost, false-positive, duplicate)
# - train.own_assoc: later in training, rows whose tracklets and memory come from the model's own association
# - eval.top_mode=consensus: the K = 1 answer is the mode of least expected ADE to the predicted mixture
# - eval.*: track management around the plan (gates, dustbin-aware Hungarian, second stage, tentative tracks,
#   birth suppression, coasting that keeps the observed history); knobs tuned on data.tune_split
model:
  motion_prior: cv
  free_modes: 1            # all modes but one are residuals over CV; one stays free (a stop, a turn CV cannot reach)
  vel_flag: true
  vel_dropout: 0.2
  geo_affinity: true
  mode_target_temp: 2.0    # metres of ADE over the horizon: larger favours a mode with a low expected error
train:
  own_assoc:
    enabled: true
data:
  tracklets:
    mode: tracker
eval:
  assignment: greedy       # the tracker knobs here were chosen on synth_tune (docs/tracking.md)
  gate_m: {car: 3.0, truck: 3.5, bus: 4.0, trailer: 4.0, motorcycle: 3.0, bicycle: 2.5, pedestrian: 2.0}
  min_hits: 1
  max_age: 12
  second_stage_score: null
  birth_suppress_scale: null
  coast_history: false
  coast_min_step_m: 0.3
  output_coasted: false
  track_score_hits: 3.0
  top_mode: consensus
  unknown_velocity_speed: {car: 6.0, truck: 5.0, bus: 5.0, trailer: 4.0, motorcycle: 6.0, bicycle: 3.0, pedestrian: 1.0}
