# An older, weaker lidar detector in the manner of Megvii (CBGS): worse than centerpoint on every term.
name: megvii
path: ${data.dataroot}/detections/megvii.json
profile:
  perfect: false
  range_m: 54.0
  recall_max: 0.9
  recall_range_m: 44.0
  recall_range_scale_m: 7.0
  min_points_half: 6.0
  class_recall: {car: 1.0, truck: 0.75, bus: 0.85, trailer: 0.55, construction_vehicle: 0.45,
                 pedestrian: 0.9, motorcycle: 0.75, bicycle: 0.6, traffic_cone: 0.75, barrier: 0.7}
  pos_std_m: 0.12
  pos_std_per_m: 0.007
  pos_outlier_prob: 0.06
  pos_outlier_std_m: 0.9
  size_std_frac: 0.08
  yaw_std_rad: 0.08
  pedestrian_yaw_std_rad: 0.5
  yaw_flip_prob: 0.06
  vel_std: 0.4
  vel_std_frac: 0.15
  class_confusion_prob: 0.04
  score_logit_mean: 1.3
  score_logit_per_m: 0.06
  score_points_gain: 0.2
  score_logit_std: 1.1
  fp_per_sample: 45.0
  fp_duplicate_frac: 0.3
  fp_score_logit_mean: -2.2
  fp_score_logit_std: 1.0
  fp_classes: {car: 0.4, pedestrian: 0.3, barrier: 0.1, traffic_cone: 0.1, truck: 0.05, bicycle: 0.05}
  max_boxes: 500
