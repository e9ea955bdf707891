# motp-eval: online tracking + prediction over whole scenes (streammotp.tracking).
defaults:
  - kalman: synth        # the Kalman baseline's preset (conf/eval/kalman/: legacy | synth)
  - _self_

setting: multi_step      # one_step (paper Setting 1: GT detections + GT past, 3 s) | multi_step (Setting 2: tracked histories, 6 s)
split: ${data.val_split} # which scenes are run and scored
out_dir: null            # where tracking_results.json / predictions.json go; null = the Hydra run folder
dt: 0.5                  # prediction step (s): the nuScenes keyframe spacing
horizon_s: null          # null = 3 (one_step) or 6 (multi_step)
score_min: 0.0           # pre-filter: detections below this score are never used
max_boxes: 500           # per sample in the submission (the devkit refuses more); highest tracking_score kept
tp_recall: null          # prediction metrics on TP detections at the score reaching this recall (paper ablation: 0.6)
score: true              # compute metrics with streammotp.evaluation after writing the files
export_devkit: true      # also write the devkit prediction-challenge file (predictions_devkit.json)
predictions: true        # false: tracking only (no futures written or scored)
top_mode: probability    # which mode the top probability marks (K = 1): probability (as predicted) | consensus
                         # (the mode of least expected ADE to the mixture, tracking/writers.py; extensions=full)
figures:                 # bird's-eye-view figures logged on the eval run (figures/); frames_per_scene 0 = off
  scenes: 1
  frames_per_scene: 3
  width: one             # one (paper column, 3.5 in) | two (columns, 7.16 in) | inches
  formats: [png]         # of png, pdf, svg (motp-viz writes all three)

# Online tracker around the model (streammotp.tracking.online)
knobs: auto              # tuned knobs: auto = tracker_knobs-<detector>.json beside the checkpoint (tracking.tune
                         # --ckpt writes it) when present | a path | null. Command-line eval.* win over them.
match_prob: 0.2          # a tracklet-proposal pair is matched when exp(log_plan) >= this (one-to-one, greedy)
birth_score: 0.3         # unmatched proposals at or above this score start a track
max_age: 3               # frames a lost track is kept (coasting on its tracklet-branch prediction); 0 = none
output_coasted: false    # also report lost tracks' predicted boxes in the submission
coast_score_decay: 0.5   # their tracking_score = last score * decay ** age
# Track management around the plan (extensions=full turns these on; see conf/extensions/)
assignment: greedy       # greedy: descending plan probability | hungarian: max log-likelihood, never against a dustbin
gate_m: null             # per-class gate (m) around each track's predicted position now; null = no gate
gate_growth: 0.5         # a track lost g frames gets gate * (1 + growth * (g - 1))
min_hits: 1              # a track is reported once matched this often (tentative before, as the Kalman's)
second_stage_score: null # leftover proposals at or above this score meet the unmatched tracks by distance; null = off
second_stage_gate_scale: 1.0   # ... inside gate_m * this
birth_suppress_scale: null     # no birth within gate_m * this of a track of its class; null = off
coast_history: true      # true: coasted boxes enter the track's history as observed | false: masked, real time gaps
coast_min_step_m: 0.0    # a coasted step shorter than this keeps the last yaw (a parked car keeps its heading)
track_score_hits: 0.0    # >0: tracking_score = detection score * (1 - exp(-hits / this))
unknown_velocity_speed: null   # m/s per class (needs gate_m): a track seen once, by a detector without velocities, gets gate + speed x gap
