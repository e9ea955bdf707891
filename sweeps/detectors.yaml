# Table V: the full model with Megvii vs CenterPoint detections, Setting 2, 3 s TP metrics at recall
# 0.6 (the CenterPoint row is Table II's last).
#   make sweep SWEEP=detectors
#   make sweep SWEEP=detectors ARGS="sweep.scale=paper data.dataroot=/data/nuscenes"
name: detectors
table: "Table V: detectors, Setting 2, 3 s TP metrics at recall 0.6"
rows: [detector]
metrics: [amota, amotp, mota, minade_k6_3s, minfde_k6_3s, mr_k6_3s]
grid:
  detector: [megvii, centerpoint]
overrides: [eval.setting=multi_step, eval.tp_recall=0.6, data.slice_len=10]
scales:
  small:
    base: small            # sweeps/scales/small.yaml; this sweep changes nothing of it
    minutes_per_cell: 20   # wall per cell, 2 cells at a time on 2 CPU cores that also ran other jobs (megvii 18.5 min; centerpoint is ablation/full's cell)
  paper:
    description: "real nuScenes trainval, paper model + schedule; needs data.dataroot with both results files at <dataroot>/detections/{megvii,centerpoint}.json (the detector configs' default paths); one GPU per cell"
    seeds: [0, 1, 2]
    overrides: [data=nuscenes, train=paper]
plot:
  x: detector
  y: [amota, minade_k6_3s]
