# motp-data info: what the reader sees in any nuScenes-format dataroot.
dataroot: ???
version: v1.0-trainval
detections: null   # optional detection-results JSON: adds detections kept / matched to GT per class
splits_file: null  # custom splits {name: [scene names]} from this file instead of <dataroot>/<version>/splits.json
format: text       # text (tables) or json (one line: {"scenes", "samples", "annotations"[, "detections"]})
