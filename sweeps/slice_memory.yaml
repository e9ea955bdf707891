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
    description: "synthetic town (data=synth), tiny model (dim 32, 1 layer), 2 epochs of at most 25 steps (batch 4, capped at 3 min) per cell, memory always kept (2 epochs are too few for the paper's scheduled sampling, which starts at epoch 2 by default), whole-scene eval on the 8 val scenes"
    seeds: [0]
    overrides: [data=synth, train.epochs=2, train.steps_per_epoch=25, train.val_max_windows=32, train.max_minutes=3, train.online_eval=false, train.memory_sampling.enabled=false, model.dim=32, model.heads=4, model.num_layers=1]
  paper:
    description: "real nuScenes trainval, paper model + schedule (train=paper, 180 epochs); needs data.dataroot, with the CenterPoint results at <dataroot>/detections/centerpoint.json; one GPU per cell"
    seeds: [0, 1, 2]
    overrides: [data=nuscenes, train=paper]
plot:
  x: data.slice_len
  y: [minade_k6_3s, minfde_k6_3s, amota]
  hue: model.memory_len
