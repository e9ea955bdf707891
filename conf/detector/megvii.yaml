# MEGVII (CBGS), the paper's Table I detector: the noise model is streammotp/world/detections.py; the values are
# calibrated against the real MEGVII output of the 7 nuScenes-mini mini_train scenes (docs/realism.md). A key left
# out keeps the default (streammotp/world/profile.py).
defaults: [schema, _self_]   # the keys, their types, meanings and defaults: streammotp/world/profile.py
name: megvii
path: ${data.dataroot}/detections/megvii.json
profile:
  # detection probability = recall_max * class_recall * sigmoid((class range - range) / scale) * point term
  recall_max: 1.0
  recall_range_m: 60.0          # range at which the probability halves ...
  recall_range_scale_m: 10.0    # ... with this softness
  class_recall_range_m: {truck: 38.0, bicycle: 40.0, bus: 50.0}   # per-class overrides of recall_range_m
  class_recall: {car: 0.95, truck: 1.0, bus: 1.0, trailer: 1.0, construction_vehicle: 0.45,
                 pedestrian: 1.0, motorcycle: 0.8, bicycle: 1.0, traffic_cone: 0.75, barrier: 0.7}
  min_points_half: 6.0          # point term: halves at this many lidar points (occlusion; synthetic data only)
  # centre error per axis: (pos_std_m + pos_std_per_m * range) * class scale, outliers more likely at range
  pos_std_m: 0.09
  pos_std_per_m: 0.005
  class_pos_std_scale: {pedestrian: 0.55}
  pos_outlier_prob: 0.0         # outlier probability = this + per_m * range (a negative base: none up close)
  pos_outlier_prob_per_m: 0.0065
  pos_outlier_std_m: 1.0
  size_std_frac: 0.105          # multiplicative size noise (log-normal)
  # heading: Gaussian noise growing with range (pedestrians: Laplace), outliers, flips by pi, lost headings
  yaw_std_rad: 0.02
  yaw_std_per_m: 0.0008
  pedestrian_yaw_std_rad: 0.0
  pedestrian_yaw_laplace_rad: 0.16
  yaw_outlier_prob_per_m: 0.0025  # non-pedestrians: this * range get N(0, yaw_outlier_std_rad) more
  yaw_outlier_std_rad: 0.45
  yaw_flip_prob: 0.085          # flip probability = (this + per_m * range) * class scale
  yaw_flip_prob_per_m: 0.0005
  class_yaw_flip_scale: {truck: 0.1, bus: 0.1, motorcycle: 0.7, bicycle: 1.0, pedestrian: 0.0}
  class_yaw_uniform_prob: {pedestrian: 0.06}   # any heading (a standing person has none)
  vel_std: 0.4                  # m/s, absolute ... (not calibrated: the real reference files carry no velocity)
  vel_std_frac: 0.15            # ... plus relative
  class_confusion_prob: 0.0     # a TP relabelled as a similar class (real confusions are siblings, below)
  # TP score = sigmoid(logit_mean - logit_per_m * range + N(0, logit_std) + points term), per class
  score_logit_mean: 0.0         # classes not in class_score (barrier, traffic_cone, construction_vehicle)
  score_logit_per_m: 0.025
  score_logit_std: 1.2
  class_score:
    car: {logit_mean: 2.9, logit_per_m: 0.08, logit_std: 1.1}
    truck: {logit_mean: 3.66, logit_per_m: 0.133, logit_std: 1.2}
    bus: {logit_mean: 3.9, logit_per_m: 0.05, logit_std: 1.3}
    trailer: {logit_mean: 2.94, logit_per_m: 0.0, logit_std: 0.3}
    motorcycle: {logit_mean: 0.5, logit_per_m: 0.035, logit_std: 1.2}
    bicycle: {logit_mean: -0.7, logit_per_m: 0.01, logit_std: 0.8}
    pedestrian: {logit_mean: -0.22, logit_per_m: 0.017, logit_std: 0.45}
  score_points_gain: 0.2        # points term = gain * log((1 + points) / (1 + ref)) ...
  score_points_ref: 30.0        # ... zero at about the median lidar points of a visible synthetic box
  # false positives on objects: boxes of another class (multi-head detectors) and of the same class
  siblings:
    rate: {car: {truck: 0.33, motorcycle: 0.028, bicycle: 0.018}, truck: {car: 0.78, bus: 0.23},
           bus: {car: 0.16, truck: 0.28, trailer: 0.045}, motorcycle: {car: 0.25, bicycle: 0.5, pedestrian: 0.28},
           bicycle: {car: 0.145, truck: 0.1, motorcycle: 0.05, pedestrian: 0.245},
           pedestrian: {bicycle: 0.1, motorcycle: 0.03}}
    offset_m: [0.0, 0.6]
    score_logit_std: 1.0
  duplicates:
    rate: {pedestrian: {pedestrian: 0.35}, car: {car: 0.09}}
    offset_m: [0.4, 1.6]
    score_logit_mean: -2.3
    score_logit_std: 0.7
  # clutter: Poisson count per sample (before the score cut) in the square within fp_range_m of the ego,
  # at least fp_clear_m from every GT box the detector sees
  fp_per_sample: 116.0
  fp_range_m: 56.0
  fp_clear_m: 2.0
  fp_duplicate_frac: 0.0        # share of the count placed around detected objects instead (near misses)
  fp_classes: {car: 12.0, truck: 4.6, bus: 1.9, trailer: 4.6, motorcycle: 3.4, bicycle: 3.9, pedestrian: 5.5}
  fp_score_logit_mean: -2.6     # clutter score = sigmoid(N(mean, std)) ...
  fp_score_logit_std: 0.75
  fp_score_high_frac: 0.035     # ... but this share is confident: sigmoid(N(high mean, high std))
  fp_score_high_logit_mean: 0.1
  fp_score_high_logit_std: 1.3
  score_min: 0.1                # boxes below are not written (the real reference files are cut at 0.1)
  points_unknown:               # only where the GT has no lidar point counts (motp-data detect points=unknown)
    # range bins of the default range_edges_m: below 20 m, 20 to 30 m, beyond
    visible_fraction: [0.929, 0.907, 0.956]   # fitted: python -m streammotp.world.realism ... --fit-visible
