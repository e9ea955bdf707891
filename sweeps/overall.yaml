# Table I: StreamMOTP vs the Kalman baseline, Setting 1 (one-step MOTP: GT past + GT detections,
# 3 s) and Setting 2 (multi-step MOTP: tracked histories, 6 s, vehicle classes), Megvii detections.
#   make sweep SWEEP=overall                          # small: CPU, minutes
#   make sweep SWEEP=overall ARGS="sweep.scale=paper data.dataroot=/data/nuscenes"
name: overall
table: "Table I: comparison, Megvii detections, Setting 1 and Setting 2"
# Setting 1 evaluates on GT detections (its AMOTA is not Table I's MOT column: read AMOTA/MOTA from the
# Setting 2 rows, which track Megvii detections). method: the run's streammotp.method tag (streammotp | kalman).
rows: [method, eval.setting, detector]
metrics: [amota, amotp, mota, minade_k6_3s, minfde_k6_3s, minade_k6_6s, minfde_k6_6s, mr_k6_6s]
cells: [overall/streammotp_setting1, overall/streammotp_setting2, overall/kalman_setting1, overall/kalman_setting2]
scales:
  small:
    base: small            # sweeps/scales/small.yaml; this sweep changes nothing of it
    minutes_per_cell: 7    # wall per learned cell, 2 cells at a time on 2 CPU cores (4.9 and 6.6 min); a Kalman cell takes under 1
  paper:
    description: "real nuScenes trainval, the paper's model and schedule (180 epochs, train=paper), slice 10; needs data.dataroot, with the Megvii results at <dataroot>/detections/megvii.json and GT boxes as detections at detections/gt.json (the detector configs' default paths); one GPU per cell"
    seeds: [0, 1, 2]
    overrides: [data=nuscenes, train=paper, data.slice_len=10]
plot:
  x: eval.setting
  y: [minade_k6_3s, minade_k6_6s]
  hue: method
