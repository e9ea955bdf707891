# A moderate lidar detector in the manner of CenterPoint: see streammotp/world/detections.py for the model.
name: centerpoint
path: ${data.dataroot}/detections/centerpoint.json
profile:
  perfect: false
  range_m: 54.0                 # half width of the square detection area around the ego (metres)
  recall_max: 0.95
  recall_range_m: 52.0          # detection probability halves at this range ...
  recall_range_scale_m: 7.0     # ... with this softness
  min_points_half: 3.0          # ... and halves again at this many lidar points (occlusion)
  class_recall: {car: 1.0, truck: 0.85, bus: 0.95, trailer: 0.7, construction_vehicle: 0.6,
                 pedestrian: 0.95, motorcycle: 0.85, bicycle: 0.75, traffic_cone: 0.85, barrier: 0.8}
  pos_std_m: 0.08               # centre noise per axis: base ...
  pos_std_per_m: 0.004          # ... plus this per metre of range
  pos_outlier_prob: 0.03
  pos_outlier_std_m: 0.6
  size_std_frac: 0.05
  yaw_std_rad: 0.05
  pedestrian_yaw_std_rad: 0.35
  yaw_flip_prob: 0.03
  vel_std: 0.25                 # m/s, absolute ...
  vel_std_frac: 0.1             # ... plus relative
  class_confusion_prob: 0.02
  score_logit_mean: 1.8         # TP score = sigmoid(mean - per_m * range + points_gain * log1p(points) + N(0, std))
  score_logit_per_m: 0.05
  score_points_gain: 0.25
  score_logit_std: 0.9
  fp_per_sample: 30.0           # false positives per sample (mostly low score)
  fp_duplicate_frac: 0.3
  fp_score_logit_mean: -2.6
  fp_score_logit_std: 0.9
  fp_classes: {car: 0.4, pedestrian: 0.3, barrier: 0.1, traffic_cone: 0.1, truck: 0.05, bicycle: 0.05}
  max_boxes: 500
