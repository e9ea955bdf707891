# The paper's schedule (section IV 'Training'): 180 epochs, memory sampling rising from epoch 30.
defaults:
  - default
  - _self_
name: paper
epochs: 180
lr: 2.0e-4
lr_schedule:
  name: cosine
  warmup_steps: 500
  min_ratio: 0.01
memory_sampling:
  enabled: true
  start_epoch: 30
  ramp_epochs: 60
  steepness: 10.0
  p_min: 0.0
