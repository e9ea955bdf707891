# CenterPoint: the noise model is streammotp/world/detections.py; the values are calibrated against the real
# CenterPoint output of nuScenes-mini scene-0553 and scene-0796 (mini_train; docs/realism.md). A key left out keeps
# the default (streammotp/world/profile.py); the velocity noise is the default's (not calibrated: the real
# reference files carry no velocity).
defaults: [schema, _self_]   # the keys, their types, meanings and defaults: streammotp/world/profile.py
name: centerpoint
path: ${data.dataroot}/detections/centerpoint.json
profile:
  # detection probability = recall_max * class_recall * sigmoid((class range - range) / scale) * point term
  recall_max: 1.0
  recall_range_m: 60.0          # range at which the probability halves ...
  recall_range_scale_m: 10.0    # ... with this softness
  class_recall: {car: 1.0, truck: 1.0, bus: 1.0, trailer: 1.0, construction_vehicle: 0.6,
                 pedestrian: 1.0, motorcycle: 0.9, bicycle: 0.9, traffic_cone: 0.85, barrier: 0.8}
  min_points_half: 3.0          # point term: halves at this many lidar points (occlusion; synthetic data only)
  # centre error per axis: (pos_std_m + pos_std_per_m * range) * class scale, with moderate misplacements
  # (pos_tail_*) at any range and outliers from about 26 m on
  pos_std_m: 0.1
  pos_std_per_m: 0.002
  class_pos_std_scale: {pedestrian: 0.75}
  pos_tail_prob: 0.15
  pos_tail_std_m: 0.42
  pos_outlier_prob: -0.5        # outlier probability = this + per_m * range (a negative base: none up close)
  pos_outlier_prob_per_m: 0.019
  pos_outlier_std_m: 1.1
  size_std_frac: 0.115          # multiplicative size noise (log-normal)
  # heading: Gaussian noise growing with range (pedestrians: Laplace), flips by pi only at range, no outliers
  yaw_std_rad: 0.022
  yaw_std_per_m: 0.0025
  pedestrian_yaw_std_rad: 0.0
  pedestrian_yaw_laplace_rad: 0.13
  yaw_flip_prob: -0.12          # flip probability = (this + per_m * range) * class scale: from about 27 m on
  yaw_flip_prob_per_m: 0.0048
  class_yaw_flip_scale: {truck: 0.1, bus: 0.1, pedestrian: 0.0}
  class_yaw_uniform_prob: {pedestrian: 0.02}   # any heading (a standing person has none)
  class_confusion_prob: 0.0     # a TP relabelled as a similar class (real confusions are siblings, below)
  # TP score = sigmoid(logit_mean - logit_per_m * range + N(0, logit_std) + points term), per class
  score_logit_mean: 1.5         # classes not in class_score (barrier, traffic_cone, construction_vehicle)
  score_logit_std: 1.0
  class_score:
    car: {logit_mean: 1.85, logit_per_m: 0.045, logit_std: 0.5}
    truck: {logit_mean: 1.9, logit_per_m: 0.07, logit_std: 0.8}
    bus: {logit_mean: 2.1, logit_per_m: 0.06, logit_std: 1.1}
    trailer: {logit_mean: 2.09, logit_per_m: 0.0, logit_std: 0.2}
    motorcycle: {logit_mean: 1.2, logit_per_m: 0.03, logit_std: 0.8}
    bicycle: {logit_mean: 1.2, logit_per_m: 0.03, logit_std: 0.8}
    pedestrian: {logit_mean: 1.75, logit_per_m: 0.045, logit_std: 0.6}
  score_points_gain: 0.25       # points term = gain * log((1 + points) / (1 + ref)) ...
  score_points_ref: 30.0        # ... zero at about the median lidar points of a visible synthetic box
  # false positives on objects: boxes of another class (multi-head detectors) and of the same class
  siblings:
    rate: {car: {truck: 0.34, motorcycle: 0.065, bicycle: 0.017}, truck: {car: 0.78, bicycle: 0.04},
           bus: {car: 0.49, truck: 0.68}, motorcycle: {bicycle: 0.73, pedestrian: 0.61},
           bicycle: {car: 0.27, truck: 0.085, pedestrian: 1.07}, pedestrian: {bicycle: 0.27, motorcycle: 0.022}}
    offset_m: [0.0, 0.6]
    score_logit_mean: -1.8
    score_logit_std: 1.1
  duplicates:                   # real CenterPoint doubles many pedestrians
    rate: {pedestrian: {pedestrian: 1.85}, car: {car: 0.046}}
    offset_m: [0.4, 1.6]
    score_logit_mean: -2.4
    score_logit_std: 0.7
  # clutter: Poisson count per sample (before the score cut) in the square within fp_range_m of the ego
  # (100: the whole square), at least fp_clear_m from every GT box the detector sees
  fp_per_sample: 235.0
  fp_range_m: 100.0
  fp_clear_m: 2.0
  fp_duplicate_frac: 0.0        # share of the count placed around detected objects instead (near misses)
  fp_classes: {car: 8.0, truck: 2.4, bus: 0.55, trailer: 2.4, motorcycle: 3.6, bicycle: 9.2, pedestrian: 8.0,
               barrier: 10.0, traffic_cone: 9.0, construction_vehicle: 4.0}
  fp_score_logit_mean: -2.6     # clutter score = sigmoid(N(mean, std)) ...
  fp_score_high_frac: 0.018     # ... but this share is confident: sigmoid(N(high mean, high std))
  fp_score_high_logit_mean: 0.1
  fp_score_high_logit_std: 0.7
  score_min: 0.1                # boxes below are not written (the real reference files are cut at 0.1)
  points_unknown:               # only where the GT has no lidar point counts (motp-data detect points=unknown)
    # range bins of the default range_edges_m: below 20 m, 20 to 30 m, beyond
    visible_fraction: [0.985, 0.790, 0.938]   # fitted: python -m streammotp.world.realism ... --fit-visible
    hidden_frac: {car: 0.22}    # share of cars scored as partly hidden (the points term's low scores) ...
    hidden_logit_shift: -2.5    # ... by this much
