# A longer CPU run with a fixed step budget (3 epochs of every training window: 684 optimizer steps on the
# default synthetic dataset's 24 train scenes), so results do not depend on the machine's speed. max_minutes is only a safety
# cap: a run that hits it ends `time_limit` and does not count as a cpu_long result.
defaults:
  - default
  - _self_
name: cpu_long
epochs: 3
batch_size: 4
lr: 1.0e-3
max_minutes: 75
val_every: 1
val_max_windows: 64
best_metric: val_loss    # the training objective (tracking and prediction) on data.tune_split: an AMOTA
best_mode: min           # choice kept the first epoch, whose predictor is the least trained
lr_schedule:
  name: cosine
  warmup_steps: 50
  min_ratio: 0.05
memory_sampling:
  enabled: true
  start_epoch: 0.5
  ramp_epochs: 1.5
  steepness: 10.0
  p_min: 0.0
log_every: 20
