# motp-data detect: apply a detector profile (conf/detector/<profile>.yaml, or a YAML path) to the GT of
# any nuScenes-format dataroot and write a detection-results JSON.
dataroot: ???
version: v1.0-trainval
profile: megvii
seed: 0
out: ???
points: auto       # auto | known | unknown: use the GT's lidar point counts (auto: unless they are one constant)
force: false       # overwrite an existing out file
