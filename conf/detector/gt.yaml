# Perfect detections: every visible GT box (lidar or radar points > 0) inside the detection area,
# exact position / size / yaw, the devkit-style GT velocity, score 1.
name: gt
path: ${data.dataroot}/detections/gt.json
profile:
  perfect: true
  range_m: 54.0
