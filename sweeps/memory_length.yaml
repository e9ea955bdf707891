# Table IV: memory length 0 / 1 / 2 at slice length 3, CenterPoint, Setting 2, 3 s TP metrics at
# recall 0.6 (its rows 0 and 2 are Table III's slice-3 rows).
#   make sweep SWEEP=memory_length
name: memory_length
table: "Table IV: memory length at slice 3, CenterPoint, Setting 2, 3 s TP metrics at recall 0.6"
rows: [model.memory_len]
metrics: [amota, mota, minade_k6_3s, minfde_k6_3s, mr_k6_3s]
grid:
  model.memory_len: [0, 1, 2]
overrides: [detector=centerpoint, eval.setting=multi_step, eval.tp_recall=0.6, data.slice_len=3]
scales:
  small:
    base: small            # sweeps/scales/small.yaml; this sweep changes nothing of it
    minutes_per_cell: 6    # wall per cell, 2 cells at a time on 2 CPU cores (slices of 3: 3 cells in 9.3 min)
  paper:
    description: "real nuScenes trainval, paper model + schedule (train=paper, 180 epochs); needs data.dataroot, with the CenterPoint results at <dataroot>/detections/centerpoint.json; one GPU per cell"
    seeds: [0, 1, 2]
    overrides: [data=nuscenes, train=paper]
plot:
  x: model.memory_len
  y: [minade_k6_3s, minfde_k6_3s, mr_k6_3s]
