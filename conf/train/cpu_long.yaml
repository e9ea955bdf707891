# A longer CPU run with a fixed step budget (3 epochs of every training window: 684 optimizer steps on the
# default synthetic dataset's 24 train scenes), so results do not depend on the machine's speed. max_minutes is only a safety
# cap: a run that hits it ends `time_limit` and does not count as a cpu_long result. best.pt stays the default's:
# by val_loss, the training objective (tracking and prediction) on data.tune_split (an AMOTA choice kept the
# first epoch, whose predictor is the least trained).
defaults:
  - default
  - _self_
name: cpu_long
epochs: 3
lr: 1.0e-3
max_minutes: 75
val_max_windows: 64
lr_schedule:
  warmup_steps: 50
memory_sampling:
  start_epoch: 0.5
  ramp_epochs: 1.5
log_every: 20
