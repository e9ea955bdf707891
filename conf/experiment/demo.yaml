# @package _global_
# `make demo` (python -m streammotp.demo [extra overrides]) trains and evaluates with experiment=demo;
# `motp-train experiment=demo` trains the same model alone. Command-line overrides win over these.
defaults:
  - override /train: demo
  - override /detector: centerpoint
data:
  window_stride: 2   # every other window start: half the steps per epoch, every frame still seen
model:
  dim: 64
  heads: 4
  num_layers: 1
  pred_layers: 1
  neighbours: 8
  prior_shrink_mps: 0.5   # chosen on synth_tune for this budget (docs/prediction.md, "The demo's motion prior")
logger:
  run_name: demo
demo:
  synth_workers: 2   # processes simulating the default dataset when it is absent (the demo only, not a run param)
  setting1_model: true  # Setting 1's table from a second model trained on its inputs (GT detections), in parallel
