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
    description: "synthetic town (data=synth) with its synthetic megvii/centerpoint profiles, tiny model (dim 32, 1 layer), 2 epochs of at most 25 steps (batch 4, capped at 3 min) per cell, memory always kept (2 epochs are too few for the paper's scheduled sampling, which starts at epoch 2 by default), whole-scene eval on the 8 val scenes"
    seeds: [0]
    overrides: [data=synth, train.epochs=2, train.steps_per_epoch=25, train.val_max_windows=32, train.max_minutes=3, train.online_eval=false, train.memory_sampling.enabled=false, model.dim=32, model.heads=4, model.num_layers=1]
  paper:
    description: "real nuScenes trainval, paper model + schedule; needs data.dataroot with both results files at <dataroot>/detections/{megvii,centerpoint}.json (the detector configs' default paths); one GPU per cell"
    seeds: [0, 1, 2]
    overrides: [data=nuscenes, train=paper]
plot:
  x: detector
  y: [amota, minade_k6_3s]
