# Perfect detections: every visible GT box (lidar or radar points > 0) inside the detection area,
# exact position / size / yaw, the devkit-style GT velocity, score 1.
defaults: [schema, _self_]   # the keys, their types, meanings and defaults: streammotp/world/profile.py
name: gt
path: ${data.dataroot}/detections/gt.json
profile:
  perfect: true
