# `make demo`: the small default trained on 2 CPU cores within a few minutes (time-capped).
defaults:
  - default
  - _self_
name: demo
epochs: 3
batch_size: 4
lr: 1.0e-3
max_minutes: 5           # training budget; then checkpoint + final validation (whole val scenes)
val_every: 100           # validate once, at the end (the online evaluation of whole scenes is the slow part)
val_max_windows: 32
lr_schedule:
  name: cosine
  warmup_steps: 20
  min_ratio: 0.05
memory_sampling:
  enabled: true
  start_epoch: 0.25
  ramp_epochs: 1
  steepness: 10.0
  p_min: 0.0
log_every: 20
