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
    base: small            # sweeps/scales/small.yaml; this sweep changes nothing of it
    minutes_per_cell: 20   # wall per cell, 2 cells at a time on 2 CPU cores that also ran other jobs (11-30 min measured)
  paper:
    description: "real nuScenes trainval, paper model + schedule (train=paper, 180 epochs), slices of 10; needs data.dataroot, with the CenterPoint results at <dataroot>/detections/centerpoint.json (the detector config's default path); one GPU per cell"
    seeds: [0, 1, 2]
    overrides: [data=nuscenes, train=paper]
