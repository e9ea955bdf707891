# `make demo` (python -m streammotp.demo [extra overrides]): overrides applied to conf/config.yaml.
overrides:
  - train=demo
  - detector=centerpoint
  - data.window_stride=2   # every other window start: half the steps per epoch, every frame still seen
  - model.dim=64
  - model.heads=4
  - model.num_layers=1
  - model.pred_layers=1
  - model.neighbours=8
  - logger.run_name=demo
synth_workers: 2       # processes simulating the default dataset when it is absent
