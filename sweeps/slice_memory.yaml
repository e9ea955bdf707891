# Table III: training slice length 3 / 5 / 10 x memory bank off / memory length 2, CenterPoint,
# Setting 2, 3 s TP metrics at recall 0.6 (the ablation's protocol: Table III's last row is Table II's).
#   make sweep SWEEP=slice_memory
#   make sweep SWEEP=slice_memory ARGS="sweep.scale=paper data.dataroot=/data/nuscenes"
name: slice_memory
table: "Table III: slice length x memory bank, CenterPoint, Setting 2, 3 s TP metrics at recall 0.6"
rows: [data.slice_len, model.memory_len]
metrics: [amota, mota, minade_k6_3s, minfde_k6_3s, mr_k6_3s]
grid:
  model.memory_len: [0, 2]
  data.slice_len: [3, 5, 10]
overrides: [detector=centerpoint, eval.setting=multi_step, eval.tp_recall=0.6]
scales:
  small:
    base: small            # sweeps/scales/small.yaml; this sweep changes nothing of it
    minutes_per_cell: 8    # wall per new cell, 2 cells at a time on 2 CPU cores (slices of 5: 7.5 and 7.2 min); cells equal to memory_length's or ablation's are reused
  paper:
    description: "real nuScenes trainval, paper model + schedule (train=paper, 180 epochs); needs data.dataroot, with the CenterPoint results at <dataroot>/detections/centerpoint.json; one GPU per cell"
    seeds: [0, 1, 2]
    overrides: [data=nuscenes, train=paper]
plot:
  x: data.slice_len
  y: [minade_k6_3s, minfde_k6_3s, amota]
  hue: model.memory_len
