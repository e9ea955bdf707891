# The paper's schedule (section IV 'Training'): 180 epochs, memory sampling rising from epoch 30.
defaults:
  - default
  - _self_
name: paper
epochs: 180
lr: 2.0e-4
lr_schedule:
  warmup_steps: 500
  min_ratio: 0.01
memory_sampling:
  start_epoch: 30
  ramp_epochs: 60
