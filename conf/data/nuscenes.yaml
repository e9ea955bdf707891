# A real nuScenes download (v1.0-trainval tables; sensor files are not needed).
dataroot: ???              # data.dataroot=/path/to/nuscenes
version: v1.0-trainval
train_split: train
val_split: val
slice_len: 3
window_stride: 1
max_objects: null          # real detectors emit up to 500 boxes per sample: set it, or min_score
history_len: 4
future_len: 12
min_score: null
num_workers: 0             # see conf/data/synth.yaml
