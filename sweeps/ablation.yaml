# Table II: ablation of memory bank x STPE x dual-stream predictor, its five rows (not a Cartesian
# product: five experiment= choices from conf/experiment/ablation/), Setting 2 (multi_step),
# CenterPoint detections, 3 s prediction metrics on true positives at recall 0.6 (eval.tp_recall=0.6).
#   make sweep SWEEP=ablation ARGS="sweep.seeds=[0,1,2]"
#   make sweep SWEEP=ablation ARGS="sweep.scale=paper data.dataroot=/data/nuscenes"
name: ablation
table: "Table II: ablation (memory bank, STPE, dual-stream), CenterPoint, Setting 2, 3 s TP metrics at recall 0.6"
rows: [model.memory_len, model.stpe, model.dual_stream]
metrics: [amota, amotp, mota, minade_k6_3s, minfde_k6_3s, mr_k6_3s, tc_3s]
cells: [ablation/none, ablation/no_memory, ablation/no_stpe, ablation/no_dual, ablation/full]
overrides: [detector=centerpoint, eval.setting=multi_step, eval.tp_recall=0.6, data.slice_len=10]
scales:
  small:
    description: "synthetic town (data=synth), tiny model (dim 32, 1 layer), slices of 10, 2 epochs of at most 25 steps (batch 4, capped at 3 min) per cell, memory always kept (2 epochs are too few for the paper's scheduled sampling, which starts at epoch 2 by default), whole-scene eval on the 8 val scenes"
    seeds: [0]
    overrides: [data=synth, train.epochs=2, train.steps_per_epoch=25, train.val_max_windows=32, train.max_minutes=3, train.online_eval=false, train.memory_sampling.enabled=false, model.dim=32, model.heads=4, model.num_layers=1]
  paper:
    description: "real nuScenes trainval, paper model + schedule (train=paper, 180 epochs), slices of 10; needs data.dataroot, with the CenterPoint results at <dataroot>/detections/centerpoint.json (the detector config's default path); one GPU per cell"
    seeds: [0, 1, 2]
    overrides: [data=nuscenes, train=paper]
